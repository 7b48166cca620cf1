"""Benchmark: rampnet's MPC solver against IPOPT and CasADi's sqpmethod, like for like.

Like for like means, on every recorded state of every case:

* **the same problem**: the NLP of the case's MPC preset (``coordinator/presets.py``) as the
  product builds it. With ``study`` the model of the station occupancies alone; with
  ``rampnet`` the model augmented by the ramp queues (``RampQueueModel``), the queue storage as
  soft bounds where reachable, the wait rows where reachable, the ramp demand estimated from the
  counts. The per-state parts (demand, which queue bounds and wait rows apply) come from
  replaying the recorded run through the product's own :class:`Planner` (``observe``), and are
  set into every solver before it solves: rampnet's MPC (the one the product runs: ``SQPMPC``
  for a SINDYc model, the one-QP ``LinearMPC`` for DMDc, both from ``make_mpc``), IPOPT and
  CasADi's ``sqpmethod`` (``coordinator/mpc/reference.py``: the same NLP in CasADi, demand as a
  parameter, bounds read at each solve).
* **the same starting plan**: rampnet's primary start (u_prev held; with ramp queues each rate
  lowered to what its queue can serve) is the initial guess of IPOPT and sqpmethod too (their
  states: its rollout, clipped into [0, 100] %). rampnet's SQP has its own multi-start on top:
  when the primary run has not converged within 5 iterations it screens 7 other plans (r_min,
  mid, r_max, 4 seeded random plans) and continues the best 3; IPOPT and sqpmethod have none.
* **the same accuracy**: a tightly converged reference per state (the lowest merit of every
  solver at its tightest setting, ``TIGHT``), then each solver's tolerance chosen from its
  ladder (``LADDERS``) as the loosest setting that matches the reference within ``--rel-tol``
  (1e-4 relative) on as many states as its best setting does ("calibration"). The objective
  compared is the merit (the minimised function: tracking + rate regularisation + slack
  penalties), evaluated by one numpy function on each plan's own rollout.
* **timing interleaved**: three passes over the states; on each state every solver solves in an
  order rotated by state and pass; a state's time is the median of its three solves. (Passes,
  not three solves in a row: OSQP keeps its last iterate, so a repeat of the same state right
  after itself would start at the answer.) The accuracy columns count the states where all three
  timed solves match.

Every figure is written per state to ``--out`` (``states.csv``, ``calibration.csv``,
``reference.csv``, ``run.json``) and the markdown table is built from those files only;
``--table-from DIR`` rebuilds it without solving.

Cases (``--cases``): ``glendale_{sindyc,dmdc}_{study,rampnet}`` on the shipped glendale models,
``corridor100_sindyc_{study,rampnet}`` on the bundled corridor:100 model; see ``CASES``.

Usage::

    OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 python benchmarks/mpc_like_for_like.py \\
        --out benchmarks/results/mpc_like_for_like
    python benchmarks/mpc_like_for_like.py --table-from benchmarks/results/mpc_like_for_like
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

DATA = Path(__file__).resolve().parent / "data"
MODELS = Path(__file__).resolve().parents[1] / "networks" / "models"


@dataclass(frozen=True)
class Case:
    """One benchmark case: a model on recorded states under one MPC preset."""

    states: str  # file in benchmarks/data
    model: Path
    kind: str  # "sindyc" or "dmdc"
    preset: str  # "study" or "rampnet"
    # sqpmethod's QP solvers. With OSQP only on the study's problem: on the queue-augmented NLP
    # (queues in vehicles, unscaled in CasADi) its subproblems at 1e-9 do not converge within
    # 100 000 ADMM iterations, and one solve at the tight setting took over 40 s.
    anchors: tuple[str, ...] = ("qrqp", "osqp")
    max_states: int = 0  # the first N states only (0: all)


CASES: dict[str, Case] = {  # the goal cases first (a run cut short keeps them)
    "glendale_sindyc_rampnet": Case("glendale_ramp_states.npz", MODELS / "glendale_sindyc.json",
                                    "sindyc", "rampnet", ("qrqp",)),
    "glendale_sindyc_study": Case("glendale_states.npz", MODELS / "glendale_sindyc.json",
                                  "sindyc", "study"),
    # IPOPT takes 1-3 s a solve here and sqpmethod + qrqp 3-15 s (failing): 10 states, no anchor
    "corridor100_sindyc_rampnet": Case("corridor100_states.npz",
                                       DATA / "corridor100_sindyc.json", "sindyc", "rampnet",
                                       (), 10),
    "corridor100_sindyc_study": Case("corridor100_states.npz", DATA / "corridor100_sindyc.json",
                                     "sindyc", "study", ("qrqp",)),
    "glendale_dmdc_rampnet": Case("glendale_ramp_states.npz", MODELS / "glendale_dmdc.json",
                                  "dmdc", "rampnet", ("qrqp",)),
    "glendale_dmdc_study": Case("glendale_states.npz", MODELS / "glendale_dmdc.json", "dmdc",
                                "study"),
}  # fmt: skip


def _ipopt(tol: float | None) -> dict[str, Any]:
    if tol is None:
        return {}
    return {"tol": tol, "constr_viol_tol": tol, "compl_inf_tol": tol, "dual_inf_tol": tol}


def _sqp(tol_model: float, tol_decrease: float, tol_step: float, eps: float | None,
         **more: Any) -> dict[str, Any]:  # fmt: skip
    out: dict[str, Any] = {"tol_model": tol_model, "tol_decrease": tol_decrease,
                           "tol_step": tol_step, **more}  # fmt: skip
    if eps is not None:
        out.update(osqp_eps_abs=eps, osqp_eps_rel=eps, osqp_polish=True)
    return out


#: Each solver's settings, loosest first; the last is its tightest (the reference's).
#: ``product`` is the preset's own setting. rampnet's SQP: MPCConfig overrides; its one-QP
#: linear MPC: OSQP's; IPOPT: ``tol`` = ``constr_viol_tol`` = ``compl_inf_tol`` =
#: ``dual_inf_tol`` (``default``: IPOPT's own, 1e-8 / 1e-4 / 1e-4 / 1); sqpmethod: ``tol_pr`` =
#: ``tol_du`` (CasADi's default 1e-6).
LADDERS: dict[str, list[tuple[str, dict[str, Any]]]] = {
    "rampnet_sqp": [
        ("loose: tol_model=1e-2, OSQP 1e-4", {"tol_model": 1e-2, "osqp_eps_abs": 1e-4,
                                              "osqp_eps_rel": 1e-4}),
        ("product", {}),
        ("tol_model=1e-4", _sqp(1e-4, 1e-7, 0.5, None)),
        ("tol_model=1e-5", _sqp(1e-5, 1e-9, 0.5, None)),
        ("tol_model=1e-6, OSQP 1e-7", _sqp(1e-6, 1e-10, 0.05, 1e-7)),
        ("tight", _sqp(1e-9, 1e-13, 1e-3, 1e-9, tol_defect=1e-8, osqp_max_iter=50_000,
                       max_iter=200)),
    ],
    "rampnet_linear": [
        ("product", {}),
        ("OSQP 1e-3, polished", {"osqp_eps_abs": 1e-3, "osqp_eps_rel": 1e-3, "osqp_polish": True}),
        ("OSQP 1e-4, polished", {"osqp_eps_abs": 1e-4, "osqp_eps_rel": 1e-4, "osqp_polish": True}),
        ("OSQP 1e-6, polished", {"osqp_eps_abs": 1e-6, "osqp_eps_rel": 1e-6, "osqp_polish": True}),
        ("tight", {"osqp_eps_abs": 1e-10, "osqp_eps_rel": 1e-10, "osqp_polish": True,
                   "osqp_max_iter": 100_000}),
    ],
    "ipopt": [
        ("tol=1e-2", _ipopt(1e-2)),
        ("tol=1e-3", _ipopt(1e-3)),
        ("tol=1e-4", _ipopt(1e-4)),
        ("tol=1e-6", _ipopt(1e-6)),
        ("default", _ipopt(None)),
        ("tight", {**_ipopt(1e-10), "max_iter": 3000}),
    ],
    "casadi_sqp": [
        ("tol=1e-2", {"tol_pr": 1e-2, "tol_du": 1e-2}),
        ("tol=1e-3", {"tol_pr": 1e-3, "tol_du": 1e-3}),
        ("tol=1e-4", {"tol_pr": 1e-4, "tol_du": 1e-4}),
        ("default", {}),
        # (1e-9: its OSQP subproblems are solved to 1e-9, a tighter SQP tolerance is never met)
        ("tight", {"tol_pr": 1e-9, "tol_du": 1e-9, "max_iter": 200}),
    ],
}  # fmt: skip


# -- states and problems -----------------------------------------------------------------------
@dataclass(frozen=True)
class State:
    """One recorded state with the per-state parts of its problem (from the Planner's replay)."""

    seed: int
    k: int
    x0: np.ndarray  # the MPC's state: occupancies (%), then queues (veh) with ramp queues
    u_prev: np.ndarray  # veh/h
    demand: np.ndarray | None  # veh/h
    x_hi: np.ndarray
    wait_on: np.ndarray | None


def load_states(path: Path) -> dict[str, Any]:
    """A bundled state file (``bundle_states.py``) as a dict of arrays plus ``meta``."""
    with np.load(path, allow_pickle=False) as d:
        out = {key: d[key] for key in d.files}
    out["meta"] = json.loads(str(out["meta"]))
    return out


def replay(data: dict[str, Any], scenario: Any, model_path: Path, preset: str, linear: bool,
           limit: int) -> tuple[Any, list[State]]:  # fmt: skip
    """The preset's MPCConfig and the states to solve, each with the demand, bounds and wait
    rows the product's Planner would have set at it (its estimators fed every recorded row of
    the run in order, ``Planner.observe``)."""
    from rampnet.coordinator.identification.model_io import load_model
    from rampnet.coordinator.mpc.planning import Planner, RampReadings
    from rampnet.coordinator.presets import mpc_config

    config = mpc_config(preset, scenario, model_path)
    if config.offset_free:
        raise SystemExit("offset-free presets are not covered by the reference solvers here")
    model = load_model(model_path)
    lo, hi = config.r_min, config.r_max
    solve = data.get("solve", np.ones(len(data["seed"]), dtype=bool))
    has_ramps = "queue_veh" in data
    if config.ramp_queues and not has_ramps:
        raise SystemExit(f"{preset!r} needs ramp queues; the state file has none")
    states: list[State] = []
    planner = None
    last_seed = None
    for i, seed in enumerate(data["seed"]):
        if seed != last_seed:
            planner, last_seed = Planner(model, config, linear=linear), seed
        assert planner is not None
        occ = data["x0"][i].astype(float)
        u_prev = np.clip(data["u_prev"][i].astype(float), lo, hi)
        ramps = (
            RampReadings(data["queue_veh"][i].astype(float), data["served_veh_h"][i].astype(float))
            if has_ramps
            else None
        )
        planner.observe(occ, u_prev, ramps)
        if not solve[i]:
            continue
        pr = planner.mpc.problem
        x0 = occ if not config.ramp_queues else np.concatenate([occ, ramps.queue_veh])
        states.append(
            State(
                int(seed),
                int(data["k"][i]),
                x0,
                u_prev,
                planner.demand_veh_h,
                pr.x_hi.copy(),
                None if pr.wait_on is None else pr.wait_on.copy(),
            )
        )
    if limit:
        states = states[:limit]
    return config, states


class Solvers:
    """Every solver of one case built on one shared (augmented) model."""

    def __init__(self, case: Case, config: Any, settings: dict[str, str] | None = None) -> None:
        from rampnet.coordinator.identification.model_io import load_model
        from rampnet.coordinator.mpc.augment import RampQueueModel
        from rampnet.coordinator.mpc.planning import make_mpc
        from rampnet.coordinator.mpc.problem import Problem
        from rampnet.coordinator.mpc.reference import CasadiSQPMPC, IpoptMPC

        self.linear = case.kind == "dmdc"
        base = load_model(case.model)
        self.model: Any = base
        if config.ramp_queues:
            self.model = RampQueueModel(base, config.interval_s,
                                        cap=config.queue_cap and not self.linear)  # fmt: skip
        self.config = config
        self.eval = Problem.for_model(config, self.model)
        self.rampnet_ladder = "rampnet_linear" if self.linear else "rampnet_sqp"
        self.ladders = {"rampnet": self.rampnet_ladder, "ipopt": "ipopt",
                        **{f"casadi_{q}": "casadi_sqp" for q in case.anchors}}  # fmt: skip
        wanted = settings or {}
        self.built: dict[tuple[str, str], Any] = {}
        for solver, ladder in self.ladders.items():
            for name, options in LADDERS[ladder]:
                if wanted and wanted.get(solver) != name:
                    continue
                if solver == "rampnet":
                    obj = make_mpc(self.model, replace(config, **options), linear=self.linear)
                elif solver == "ipopt":
                    obj = IpoptMPC.from_model(self.model, config, ipopt_options=options)
                else:
                    obj = CasadiSQPMPC.from_model(self.model, config, qpsol=solver[7:],
                                                  sqp_options=options)  # fmt: skip
                self.built[(solver, name)] = obj

    def settings(self, solver: str) -> list[str]:
        return [name for (s, name) in self.built if s == solver]

    def set_state(self, state: State) -> None:
        """The state's demand, queue bounds and wait rows into the model and every problem."""
        if state.demand is not None:
            self.model.set_demand(state.demand)
        for obj in [self.eval, *self.built.values()]:
            pr = obj if hasattr(obj, "x_hi") else obj.problem
            pr.x_hi[:] = state.x_hi
            if state.wait_on is not None:
                pr.wait_on[:] = state.wait_on
            if hasattr(obj, "update_state_bounds"):
                obj.update_state_bounds()

    def start_plan(self, state: State) -> np.ndarray:
        """rampnet's primary start: u_prev held (lowered to what each queue serves, SQP)."""
        mpc = self.built[next(k for k in self.built if k[0] == "rampnet")]
        if self.linear:
            return np.tile(state.u_prev, (self.config.horizon, 1))
        return mpc._primary_plan(state.x0, state.u_prev, False)[1]

    def solve(self, solver: str, setting: str, state: State,
              start: np.ndarray) -> tuple[float, float, float, str, int, int]:  # fmt: skip
        """(wall ms, merit, objective, status, iterations, QP iterations) of one cold solve:
        SQP iterations (QPs) and OSQP's ADMM iterations for rampnet's, the NLP solver's
        iterations and 0 for the others."""
        from rampnet.coordinator.mpc.problem import rollout

        obj = self.built[(solver, setting)]
        t0 = time.perf_counter()
        if solver == "rampnet":
            res = obj.solve(state.x0, state.u_prev, warm=False)
        else:
            res = obj.solve(state.x0, state.u_prev, warm=False, u_init=start)
        ms = 1e3 * (time.perf_counter() - t0)
        u = np.asarray(res.u_plan, dtype=float)
        with np.errstate(all="ignore"):
            costs = self.eval.costs(rollout(self.model, state.x0, u), u, state.u_prev)
        merit = float(costs.merit) if np.isfinite(costs.merit) else float("inf")
        return (ms, merit, float(costs.objective), res.status.value, int(res.iterations),
                int(res.qp_iterations))  # fmt: skip


# -- the measurement -------------------------------------------------------------------------
def rel_gap(merit: float, reference: float) -> float:
    """(merit − reference) / |reference| (a tiny floor for a zero reference)."""
    return (merit - reference) / max(abs(reference), 1e-12)


def run_case(name: str, case: Case, rel_tol: float, limit: int,
             log: Callable[[str], None]) -> dict[str, list[dict]]:  # fmt: skip
    """Reference, calibration and interleaved timing of one case; its CSV rows."""
    from rampnet import networks

    data = load_states(DATA / case.states)
    scenario = networks.load_scenario(data["meta"]["scenario"])
    limit = min(x for x in (limit, case.max_states) if x) if (limit or case.max_states) else 0
    config, states = replay(data, scenario, case.model, case.preset, case.kind == "dmdc", limit)
    solvers = Solvers(case, config)
    names = list(solvers.ladders)
    starts = []
    # 1. every setting of every solver on every state: the reference (tightest settings) and
    #    the calibration
    merits: dict[tuple[str, str], list[float]] = {}
    statuses: dict[tuple[str, str], list[str]] = {}
    times: dict[tuple[str, str], list[float]] = {}
    for state in states:
        solvers.set_state(state)
        start = solvers.start_plan(state)
        starts.append(start)
        for key in solvers.built:
            ms, merit, _, status, _, _ = solvers.solve(*key, state, start)
            merits.setdefault(key, []).append(merit)
            statuses.setdefault(key, []).append(status)
            times.setdefault(key, []).append(ms)
    ok = {"optimal"}
    reference, ref_rows = [], []
    for i, state in enumerate(states):
        tight = {s: merits[(s, "tight")][i] for s in names}
        good = {s: v for s, v in tight.items() if statuses[(s, "tight")][i] in ok
                and np.isfinite(v)}  # fmt: skip
        pool = good or {s: v for s, v in tight.items() if np.isfinite(v)}
        best = min(pool, key=lambda s: pool[s]) if pool else None
        reference.append(pool[best] if best else float("nan"))
        ref_rows.append(
            {
                "case": name,
                "state": i,
                "seed": state.seed,
                "k": state.k,
                "reference_merit": reference[-1],
                "from": best or "",
                **{f"{s}_tight_merit": tight[s] for s in names},
                **{f"{s}_tight_status": statuses[(s, "tight")][i] for s in names},
            }
        )
    cal_rows, chosen = [], {}
    for solver in names:
        counts = []
        for setting in solvers.settings(solver):
            key = (solver, setting)
            gaps = [rel_gap(m, r) for m, r in zip(merits[key], reference, strict=True)]
            match = [g <= rel_tol for g in gaps]
            counts.append((setting, int(sum(match))))
            cal_rows.append(
                {
                    "case": name,
                    "solver": solver,
                    "setting": setting,
                    "options": json.dumps(dict(LADDERS[solvers.ladders[solver]])[setting]),
                    "matched": int(sum(match)),
                    "states": len(states),
                    "median_ms": statistics.median(times[key]),
                    "median_gap": float(np.median(gaps)),
                    "max_gap": float(np.max(gaps)),
                    "statuses": " ".join(
                        f"{s}:{statuses[key].count(s)}" for s in sorted(set(statuses[key]))
                    ),
                }
            )
        top = max(c for _, c in counts)
        chosen[solver] = next(s for s, c in counts if c == top)  # loosest, ladders go loose first
        for row in cal_rows:
            if row["solver"] == solver:
                row["chosen"] = row["setting"] == chosen[solver]
        log(f"{name}: {solver} -> {chosen[solver]} ({top}/{len(states)})")
    # 2. timing at the chosen settings: three interleaved passes, rotating order
    timed = Solvers(case, config, chosen)
    runs: dict[tuple[str, int], list[tuple[float, float, float, str, int, int]]] = {}
    for rep in range(3):
        for i, state in enumerate(states):
            timed.set_state(state)
            shift = (i + rep) % len(names)
            for solver in names[shift:] + names[:shift]:
                runs.setdefault((solver, i), []).append(
                    timed.solve(solver, chosen[solver], state, starts[i])
                )
    rows = []
    for solver in names:
        for i, state in enumerate(states):
            trio = runs[(solver, i)]
            gaps = [rel_gap(t[1], reference[i]) for t in trio]
            median = int(np.argsort([t[0] for t in trio])[1])
            rows.append({"case": name, "solver": solver, "setting": chosen[solver], "state": i,
                         "seed": state.seed, "k": state.k, "merit": trio[median][1],
                         "objective": trio[median][2], "reference_merit": reference[i],
                         "rel_gap": max(gaps), "matched": all(g <= rel_tol for g in gaps),
                         "status": trio[median][3], "iterations": trio[median][4],
                         "qp_iterations": trio[median][5],
                         "t1_ms": trio[0][0], "t2_ms": trio[1][0], "t3_ms": trio[2][0],
                         "median_ms": trio[median][0],
                         "merits": " ".join(repr(t[1]) for t in trio)})  # fmt: skip
    info = {"states": len(states), "state_size": int(solvers.eval.n), "meters": int(solvers.eval.m),
            "preset": case.preset, "model": case.model.name, "states_file": case.states,
            "states_file_bytes": (DATA / case.states).stat().st_size,
            "rampnet_solver": type(solvers.built[(names[0], chosen[names[0]])]).__name__,
            "ramp_queues": bool(config.ramp_queues),
            "wait_rows": config.wait_limits_s is not None,
            "queue_limits": None if config.queue_limits is None else list(config.queue_limits)[:1],
            "chosen": chosen}  # fmt: skip
    return {"states": rows, "calibration": cal_rows, "reference": ref_rows, "info": info}


# -- files and the table ------------------------------------------------------------------------
def _write_csv(path: Path, rows: list[dict]) -> None:
    fields: list[str] = []
    for row in rows:
        fields += [k for k in row if k not in fields]
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)


def _read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _cases_in(rows: list[dict[str, str]]) -> Iterator[str]:
    yield from dict.fromkeys(r["case"] for r in rows)


def table_from(folder: Path, rel_tol: float | None = None) -> str:
    """The markdown tables from a results folder's CSV files alone.

    The accuracy match is recomputed from each timed solve's merit and the stored reference
    (``merits`` and ``reference_merit`` columns) at ``rel_tol`` (default: the run's).
    """
    run = json.loads((folder / "run.json").read_text(encoding="utf-8"))
    tol = float(run["rel_tol"]) if rel_tol is None else rel_tol
    states = _read_csv(folder / "states.csv")
    cal = _read_csv(folder / "calibration.csv")
    lines = [
        f"Accuracy: merit within {tol:g} relative of the reference (lowest merit of every "
        "solver at its tightest setting) in all three timed solves.",
        "",
        "| case | states | solver | setting (calibrated) | states matched | median ms | "
        "p90 ms | IPOPT / solver, ratio of medians | median of per-state ratios | "
        "iterations, median | OSQP iterations, median |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for case in _cases_in(states):
        rows = [r for r in states if r["case"] == case]
        solvers = list(dict.fromkeys(r["solver"] for r in rows))
        per: dict[str, dict[int, dict[str, str]]] = {
            s: {int(r["state"]): r for r in rows if r["solver"] == s} for s in solvers
        }
        ipopt_ms = {i: float(r["median_ms"]) for i, r in per["ipopt"].items()}
        ipopt_med = statistics.median(ipopt_ms.values())
        for s in solvers:
            recs = per[s]
            ms = [float(r["median_ms"]) for r in recs.values()]
            matched = 0
            for r in recs.values():
                ref = float(r["reference_merit"])
                merits = [float(v) for v in r["merits"].split()]
                matched += all(rel_gap(m, ref) <= tol for m in merits)
            ratios = [ipopt_ms[i] / float(r["median_ms"]) for i, r in recs.items()]
            its = statistics.median(int(r["iterations"]) for r in recs.values())
            qp_its = statistics.median(int(r.get("qp_iterations") or 0) for r in recs.values())
            lines.append(
                f"| {case} | {len(recs)} | {s} | {recs[0]['setting']} | {matched} / {len(recs)} "
                f"| {statistics.median(ms):.3g} | {np.percentile(ms, 90):.3g} | "
                f"{ipopt_med / statistics.median(ms):.2f}× | {statistics.median(ratios):.2f}× | "
                f"{its:g} | {qp_its:g} |"
            )
    lines += ["", "Calibration (every setting on every state, one cold solve each; the chosen "
              "one is the loosest matching on as many states as the solver's best):", "",
              "| case | solver | setting | options | states matched | gap to the reference, "
              "median / max | median ms | statuses |",
              "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in cal:
        mark = "**" if r["chosen"] == "True" else ""
        lines.append(f"| {r['case']} | {r['solver']} | {mark}{r['setting']}{mark} | "
                     f"`{r['options']}` | {r['matched']} / {r['states']} | "
                     f"{float(r['median_gap']):.1e} / {float(r['max_gap']):.1e} | "
                     f"{float(r['median_ms']):.3g} | {r['statuses']} |")  # fmt: skip
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default=",".join(CASES), help="comma-separated CASES keys")
    parser.add_argument("--limit", type=int, default=0, help="first N states of each case")
    parser.add_argument("--rel-tol", type=float, default=1e-4, help="accuracy match (relative)")
    parser.add_argument("--out", type=Path, default=Path("results/mpc_like_for_like"))
    parser.add_argument("--table-from", type=Path, default=None,
                        help="rebuild the table from this results folder, no solving")  # fmt: skip
    args = parser.parse_args()
    if args.table_from is not None:
        text = table_from(args.table_from)
        (args.table_from / "table.md").write_text(text + "\n", encoding="utf-8")
        print(text)
        return
    from mpc_bench_output import machine_info

    cases = [c for c in args.cases.split(",") if c]
    unknown = sorted(set(cases) - set(CASES))
    if unknown:
        raise SystemExit(f"unknown case(s) {unknown}; choose from {list(CASES)}")
    args.out.mkdir(parents=True, exist_ok=True)
    run: dict[str, Any] = {**machine_info(), "cases": cases, "limit": args.limit,
                           "rel_tol": args.rel_tol, "uptime_before": _uptime(),
                           "threads": {k: os.environ.get(k, "") for k in
                                       ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}}  # fmt: skip
    t0 = time.perf_counter()
    tables: dict[str, list[dict]] = {"states": [], "calibration": [], "reference": []}
    run["case_wall_s"] = {}
    for name in cases:
        t1 = time.perf_counter()
        out = run_case(name, CASES[name], args.rel_tol, args.limit, print)
        run["case_wall_s"][name] = round(time.perf_counter() - t1, 1)
        run.setdefault("case_info", {})[name] = out.pop("info")
        for key, rows in out.items():
            tables[key] += rows
        for key, rows in tables.items():  # keep what is done if a later case fails
            _write_csv(args.out / f"{key}.csv", rows)
        run["wall_s"] = round(time.perf_counter() - t0, 1)
        run["uptime_after"] = _uptime()
        (args.out / "run.json").write_text(json.dumps(run, indent=1) + "\n", encoding="utf-8")
    text = table_from(args.out)
    (args.out / "table.md").write_text(text + "\n", encoding="utf-8")
    print(text)


def _uptime() -> str:
    load = os.getloadavg()
    now = time.strftime("%H:%M:%S", time.gmtime())
    return f"{now} UTC, load {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}"


if __name__ == "__main__":
    main()
