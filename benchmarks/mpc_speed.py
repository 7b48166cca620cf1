"""Benchmark: MPC solve time per control step, SQP-over-OSQP against CasADi/IPOPT, same problems.

For each case (a synthetic model, see :mod:`rampnet.coordinator.mpc.synthetic`), a receding-horizon
closed loop of ``--steps`` control steps runs with the model itself as the plant plus an AR(1)
occupancy disturbance (so every step poses a fresh problem). At every step the same (x0, u_prev)
is solved, in the same process and interleaved, by:

* ``sqp``: :class:`rampnet.coordinator.mpc.SQPMPC` (warm-started from its shifted previous plan; its
  first move is the one applied to the plant), once per ``--formulations`` entry;
* ``ipopt``: :class:`rampnet.coordinator.mpc.reference.IpoptMPC` (the same NLP, exact Hessian; warm
  started from its own shifted previous primal solution);
* ``dmd``: :class:`~rampnet.coordinator.mpc.LinearMPC` on the model linearised at the first state
  (the DMD-MPC baseline's cost: one QP a step).

Cases: ``glendale`` (8 stations, 6 meters, dense 120-term quadratic model like an
under-determined SINDYc fit) at N = 4, 5, 7; ``corridor:25/50/100`` (n = m, local structure) at
N = 4. Times are wall-clock (``perf_counter``) and process CPU time (``process_time``, robust to
other load on the machine); the first step (OSQP setup, cold start) is reported separately and
left out of the median / p99. Usage::

    python benchmarks/mpc_speed.py --out results/mpc_speed --steps 60
    python benchmarks/mpc_speed.py --cases glendale:4 --sqp-option osqp_scaling=0 --out ...
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from mpc_bench_output import machine_info, write_results

_CASES = "glendale:4,glendale:5,glendale:7,corridor:25:4,corridor:50:4,corridor:100:4"


@dataclass(frozen=True)
class Case:
    """One benchmark problem."""

    name: str
    n_stations: int
    horizon: int


def _parse_cases(spec: str) -> list[Case]:
    cases = []
    for item in filter(None, spec.split(",")):
        parts = item.split(":")
        if parts[0] == "glendale":
            cases.append(Case("glendale", 8, int(parts[1]) if len(parts) > 1 else 4))
        elif parts[0] == "corridor":
            cases.append(Case(f"corridor:{parts[1]}", int(parts[1]),
                              int(parts[2]) if len(parts) > 2 else 4))  # fmt: skip
        else:
            raise SystemExit(f"unknown case {item!r}")
    return cases


def _model(case: Case, seed: int):  # noqa: ANN202
    from rampnet.coordinator.mpc.synthetic import corridor_model, glendale_like_model

    if case.name == "glendale":
        return glendale_like_model(seed=seed)
    return corridor_model(case.n_stations, seed=seed)


def _linearised(model, x: np.ndarray, u: np.ndarray):  # noqa: ANN001, ANN202
    from rampnet.coordinator.mpc.synthetic import AffineModel

    a, b = model.jacobians(x, u)
    c = model.predict(x, u) - a @ x - b @ u
    return AffineModel(a, b, c, station_ids=model.station_ids, meter_ids=model.meter_ids)


def _timed(solver, x0: np.ndarray, u_prev: np.ndarray):  # noqa: ANN001, ANN202
    c0, w0 = time.process_time(), time.perf_counter()
    res = solver.solve(x0, u_prev)
    return res, time.perf_counter() - w0, time.process_time() - c0


def run_case(case: Case, steps: int, formulations: list[str], seed: int, bar,  # noqa: ANN001
             sqp_options: dict | None = None) -> list[dict]:  # fmt: skip
    """Closed loop on one case; returns per-step records."""
    from rampnet.coordinator.mpc import SQPMPC, LinearMPC, MPCConfig
    from rampnet.coordinator.mpc.reference import IpoptMPC

    model = _model(case, seed)
    n, m = len(model.station_ids), len(model.meter_ids)
    config = MPCConfig(horizon=case.horizon)
    rng = np.random.default_rng(seed + 1000)
    x = rng.uniform(15.0, 45.0, n)
    u_prev = np.full(m, 1000.0)
    sqp_config = replace(config, **(sqp_options or {}))
    solvers = {f"sqp-{f}": SQPMPC(model, replace(sqp_config, formulation=f)) for f in formulations}
    solvers["ipopt"] = IpoptMPC.from_model(model, config)
    solvers["dmd"] = LinearMPC(_linearised(model, x, u_prev), config)
    driver = f"sqp-{formulations[0]}"
    noise = np.zeros(n)
    records = []
    for step in range(steps):
        results = {}
        for name, solver in solvers.items():
            res, wall, cpu = _timed(solver, x, u_prev)
            results[name] = res
            records.append({"case": case.name, "n": n, "m": m, "N": case.horizon, "step": step,
                            "solver": name, "wall_s": wall, "cpu_s": cpu,
                            "iterations": res.iterations, "status": res.status.value,
                            "merit": res.merit, "objective": res.objective})  # fmt: skip
        u_prev = np.asarray(results[driver].rates)
        noise = 0.7 * noise + rng.normal(0.0, 1.0, n)
        x = np.clip(model.predict(x, u_prev) + noise, 0.0, 100.0)
        bar.update(1)
    return records


def summarise(records: list[dict]) -> list[dict]:
    """Median / p99 per (case, N, solver), steps >= 1; merit ratios against IPOPT."""
    out = []
    keys = sorted({(r["case"], r["N"], r["solver"]) for r in records},
                  key=lambda k: (k[0] != "glendale", len(k[0]), k[0], k[1], k[2]))  # fmt: skip
    ipopt = {(r["case"], r["N"], r["step"]): r["merit"] for r in records if r["solver"] == "ipopt"}
    for case, n_h, solver in keys:
        rows = [r for r in records if (r["case"], r["N"], r["solver"]) == (case, n_h, solver)]
        rows.sort(key=lambda r: r["step"])
        rest = rows[1:] or rows
        wall = np.array([r["wall_s"] for r in rest]) * 1e3
        cpu = np.array([r["cpu_s"] for r in rest]) * 1e3
        ratios = [r["merit"] / ipopt[(case, n_h, r["step"])] for r in rows
                  if ipopt.get((case, n_h, r["step"]), 0) > 0]  # fmt: skip
        out.append({
            "case": case, "n": rows[0]["n"], "m": rows[0]["m"], "N": n_h, "solver": solver,
            "steps": len(rows), "first_ms": rows[0]["wall_s"] * 1e3,
            "median_ms": float(np.median(wall)), "p99_ms": float(np.percentile(wall, 99)),
            "max_ms": float(wall.max()), "cpu_median_ms": float(np.median(cpu)),
            "cpu_p99_ms": float(np.percentile(cpu, 99)),
            "mean_iterations": statistics.fmean(r["iterations"] for r in rows),
            "statuses": " ".join(f"{k}:{v}" for k, v in Counter(r["status"] for r in rows).items()),
            "merit_vs_ipopt_median": float(np.median(ratios)) if ratios else float("nan"),
            "merit_vs_ipopt_max": float(np.max(ratios)) if ratios else float("nan"),
        })  # fmt: skip
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default=_CASES, help=f"comma list (default {_CASES})")
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--formulations", default="sparse,condensed")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results/mpc_speed"))
    parser.add_argument(
        "--sqp-option",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="MPCConfig override for the SQP only (JSON value), e.g. osqp_scaling=0",
    )
    args = parser.parse_args()
    sqp_options = {}
    for item in args.sqp_option:
        key, _, value = item.partition("=")
        sqp_options[key] = json.loads(value)
    from tqdm import tqdm

    cases = _parse_cases(args.cases)
    formulations = [f for f in args.formulations.split(",") if f]
    machine = machine_info()
    machine["sqp_options"] = json.dumps(sqp_options)
    print("machine:", ", ".join(f"{k}={v}" for k, v in machine.items()))
    records: list[dict] = []
    with tqdm(total=len(cases) * args.steps, unit="step") as bar:
        for case in cases:
            bar.set_description(f"{case.name} N={case.horizon}")
            records += run_case(case, args.steps, formulations, args.seed, bar, sqp_options)
    summary = summarise(records)
    write_results(args.out, {"mpc_speed.csv": summary, "mpc_speed_steps.csv": records}, machine)
    ipopt = {(s["case"], s["N"]): s for s in summary if s["solver"] == "ipopt"}
    header = (f"{'case':13s} {'N':>2s} {'solver':16s} {'median ms':>9s} {'p99 ms':>8s} "
              f"{'cpu med':>8s} {'first ms':>8s} {'iters':>5s} {'x IPOPT':>8s} "
              f"{'merit/IPOPT max':>15s}  statuses")  # fmt: skip
    print(header)
    for s in summary:
        ref = ipopt.get((s["case"], s["N"]))
        speedup = ref["median_ms"] / s["median_ms"] if ref else float("nan")
        print(f"{s['case']:13s} {s['N']:2d} {s['solver']:16s} {s['median_ms']:9.3f} "
              f"{s['p99_ms']:8.3f} {s['cpu_median_ms']:8.3f} {s['first_ms']:8.2f} "
              f"{s['mean_iterations']:5.2f} {speedup:8.1f} {s['merit_vs_ipopt_max']:15.7f}  "
              f"{s['statuses']}")  # fmt: skip
    print(f"wrote {args.out / 'mpc_speed.csv'} and {args.out / 'mpc_speed_steps.csv'}")


if __name__ == "__main__":
    main()
