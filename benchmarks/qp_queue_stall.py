"""Diagnosis: OSQP on the ramp-aware MPC's QPs, with and without their ramp-queue variables.

The ``rampnet`` preset's QPs on corridor:100 stop at OSQP's iteration cap on every solve
(``benchmarks/mpc_like_for_like.py``), where the ``study`` preset's converge in tens to hundreds
of iterations. This script asks which part of the QP does it. On the bundled corridor:100 model
and states (``benchmarks/data``), the Planner plans each state with each configuration; the last
QP its SQP solved (the final linearisation) is taken and solved afresh by OSQP with the product's
settings and a larger cap (``--max-iter``):

``rampnet``
    The preset as shipped.
``decoupled``
    The preset with the queues fed back nowhere: no served-flow cap (the model sees the rates),
    no storage bounds, no wait rows. Its queue states then enter no occupancy row; only their
    own dynamics w+ = w + T (d - u) and the soft bound w >= 0 (at ``queue_penalty``).
``decoupled, queues removed``
    The same QP with the queue states, their slacks and every row that holds them deleted: the
    study's tracking QP on the same linearisation.
``study``
    The study preset's own QP at the same state.

Per QP: OSQP iterations, status, solve time (ms), primal and dual residual; and for the
decoupled pair the largest difference of their rates (veh/h)::

    python benchmarks/qp_queue_stall.py --states 5 --out benchmarks/results/qp_queue_stall
    python benchmarks/qp_queue_stall.py --table-from benchmarks/results/qp_queue_stall

Writes ``qps.csv`` (one row per state and QP), ``run.json`` and ``table.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import osqp
import pandas as pd
import scipy.sparse as sp

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "benchmarks" / "data"
DECOUPLED = {"queue_cap": False, "queue_limits": None, "wait_limits_s": None}


def _last_qp(planner: Any) -> tuple[Any, Any, np.ndarray]:
    """The QP data the planner's SQP solved last, its settings and each variable's kind."""
    qp = planner.mpc._qp  # the diagnosis reads the solver's own last QP
    data = qp._snapshot()
    problem = qp.problem
    n, m, horizon = problem.n, problem.m, problem.horizon
    is_queue = np.asarray(problem.state_scale) != 1.0
    n_var = data.shape[1]
    queue_var = np.zeros(n_var, dtype=bool)
    queue_var[: horizon * n] = np.tile(is_queue, horizon)  # x_1..x_N
    slacks = slice(horizon * (n + m), horizon * (2 * n + m))
    queue_var[slacks] = np.tile(is_queue, horizon)  # s_1..s_N
    queue_var[horizon * (2 * n + m) :] = True  # wait-row slacks, if any
    return data, qp._settings, queue_var


def _solve(data: Any, settings: dict, max_iter: int, keep: np.ndarray | None = None) -> dict:
    p_mat = sp.csc_matrix((data.p_data, data.p_indices, data.p_indptr), (data.shape[1],) * 2)
    a_mat = sp.csc_matrix((data.a_data, data.a_indices, data.a_indptr), data.shape)
    q, lo, hi = data.q, data.lo, data.hi
    if keep is not None:
        rows = np.asarray(abs(a_mat[:, ~keep]).sum(axis=1)).ravel() == 0
        p_mat, a_mat = p_mat[keep][:, keep].tocsc(), a_mat[rows][:, keep].tocsc()
        q, lo, hi = q[keep], lo[rows], hi[rows]
    solver = osqp.OSQP()
    solver.setup(p_mat, q, a_mat, lo, hi, **{**settings, "max_iter": max_iter, "verbose": False})
    started = time.perf_counter()
    res = solver.solve(raise_error=False)
    return {
        "iterations": int(res.info.iter),
        "status": str(res.info.status),
        "solve_ms": 1e3 * (time.perf_counter() - started),
        "prim_res": float(res.info.prim_res),
        "dual_res": float(res.info.dual_res),
        "variables": p_mat.shape[0],
        "rows": a_mat.shape[0],
        "x": res.x,
    }


def run(states: int, max_iter: int) -> list[dict]:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from mpc_like_for_like import load_states

    from rampnet import networks
    from rampnet.coordinator.identification.model_io import load_model
    from rampnet.coordinator.mpc.planning import Planner, RampReadings
    from rampnet.coordinator.presets import mpc_config

    data = load_states(DATA / "corridor100_states.npz")
    scenario = networks.load_scenario(str(networks.resolve("corridor:100")))
    model_path = DATA / "corridor100_sindyc.json"
    model = load_model(model_path)
    rampnet = mpc_config("rampnet", scenario, model_path)
    configs = {
        "rampnet": rampnet,
        "decoupled": dataclasses.replace(rampnet, **DECOUPLED),
        "study": mpc_config("study", scenario, model_path),
    }
    planners = {name: Planner(model, cfg, linear=False) for name, cfg in configs.items()}
    solve = data.get("solve", np.ones(len(data["seed"]), dtype=bool))
    rows: list[dict] = []
    done = 0
    for i in range(len(data["seed"])):
        occ = data["x0"][i].astype(float)
        applied = np.clip(data["u_prev"][i].astype(float), rampnet.r_min, rampnet.r_max)
        ramps = RampReadings(data["queue_veh"][i].astype(float),
                             data["served_veh_h"][i].astype(float))  # fmt: skip
        if not solve[i]:
            for planner in planners.values():
                planner.observe(occ, applied, ramps)
            continue
        solutions = {}
        for name, planner in planners.items():
            planner.plan(occ, applied, ramps)
            qp, settings, queue_var = _last_qp(planner)
            solutions[name] = _solve(qp, settings, max_iter)
            if name == "decoupled":
                kept = _solve(qp, settings, max_iter, keep=~queue_var)
                v_all = solutions[name]["x"][~queue_var][_rate_slice(planner)]
                v_kept = kept["x"][_rate_slice(planner)]
                kept["max_rate_diff_veh_h"] = float(
                    np.max(np.abs(v_all - v_kept)) * configs[name].rate_scale
                )
                solutions["decoupled, queues removed"] = kept
        for name, sol in solutions.items():
            sol.pop("x")
            rows.append({"state": done, "seed": int(data["seed"][i]), "k": int(data["k"][i]),
                         "qp": name, **sol})  # fmt: skip
            print(f"state {done} {name}: {sol['iterations']} iterations, {sol['status']}")
        done += 1
        if done >= states:
            break
    return rows


def _rate_slice(planner: Any) -> slice:
    """The rates' place among the variables once the queue variables are removed."""
    problem = planner.mpc._qp.problem
    n_occ = int(np.sum(np.asarray(problem.state_scale) == 1.0))
    start = problem.horizon * n_occ
    return slice(start, start + problem.horizon * problem.m)


def table(folder: Path) -> str:
    qps = pd.read_csv(folder / "qps.csv")
    lines = [
        "| QP | variables / rows | states | OSQP iterations, median (max) | solved | "
        "solve ms, median | dual residual, median | rates vs decoupled, max veh/h |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, rows in qps.groupby("qp", sort=False):
        solved = int((rows["status"] == "solved").sum())
        diff = rows.get("max_rate_diff_veh_h")
        diff_text = "" if diff is None or diff.isna().all() else f"{diff.max():.0f}"
        lines.append(
            f"| {name} | {rows['variables'].iloc[0]} / {rows['rows'].iloc[0]} | {len(rows)} | "
            f"{rows['iterations'].median():.0f} ({rows['iterations'].max()}) | "
            f"{solved} / {len(rows)} | {rows['solve_ms'].median():.0f} | "
            f"{rows['dual_res'].median():.2g} | {diff_text} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--states", type=int, default=5, help="states of the bundled run")
    parser.add_argument("--max-iter", type=int, default=20000, help="OSQP's cap here")
    parser.add_argument("--out", type=Path, help="results folder")
    parser.add_argument("--table-from", type=Path, help="rebuild table.md of a results folder")
    opts = parser.parse_args(argv)
    folder = opts.table_from or opts.out
    if folder is None:
        parser.error("--out or --table-from is required")
    if opts.table_from is None:
        folder.mkdir(parents=True, exist_ok=True)
        load = os.getloadavg()
        started = time.perf_counter()
        rows = run(opts.states, opts.max_iter)
        pd.DataFrame(rows).to_csv(folder / "qps.csv", index=False)
        meta = {"argv": sys.argv, "wall_s": time.perf_counter() - started,
                "load_average_before": list(load), "load_average_after": list(os.getloadavg()),
                "machine": {"platform": platform.platform(), "cpus": os.cpu_count()}}  # fmt: skip
        (folder / "run.json").write_text(json.dumps(meta, indent=2) + "\n")
    text = table(folder)
    (folder / "table.md").write_text(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
