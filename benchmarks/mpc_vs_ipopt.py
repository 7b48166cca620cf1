"""Benchmark: rampnet's SQP against CasADi/IPOPT and CasADi's own SQP on recorded glendale states.

For every recorded state (x(k), u(k-1)) and every model, the same MPC problem (same model,
horizon, bounds, soft state bounds, weights: the study's formulation, ``MPCConfig()``) is solved
by

* ``sqp``: :class:`rampnet.coordinator.mpc.SQPMPC` (plus any ``--sqp-option`` overrides, e.g.
  ``qp_solver="clarabel"``);
* ``ipopt``: :class:`~rampnet.coordinator.mpc.reference.IpoptMPC` (multiple shooting, exact Hessian)
  from
  its default initial guess (u_prev held and its rollout);
* ``casadi_<qpsol>`` for each ``--anchors`` entry: :class:`CasadiSQPMPC`,
  CasADi's ``sqpmethod`` on the same NLP as IPOPT with ``<qpsol>`` (``osqp`` and CasADi's
  active-set ``qrqp`` by default) solving its QPs: a maintained SQP as a second anchor;

all cold (``warm=False``: no plan carried from one state to the next), interleaved in one
process. Compared: the minimised function (``merit`` = J + rate regularisation + slack penalty,
the same numpy evaluation on the model's rollout for every solver) and the study's J.

IPOPT is the reference only where it succeeded: a state where IPOPT did not report success is
counted as an IPOPT failure and left out of the ratios (never an SQP win). Rate bounds are
checked on the solvers' own output before any clipping: the SQP's last QP solution
(``SQPMPC.last_qp_rates``), the NLP solutions (``IpoptMPC.last_rates``); states: the soft
bounds' violation of each plan's rollout (reported).

States: ``benchmarks/data/glendale_states.npz`` (bundled, see ``bundle_states.py``), or
trajectory files (``--trajectories``). Models: the shipped glendale SINDYc and DMDc models
(``networks/models``), or ``--models``. Everything is found relative to the repository, so the
script runs from a clean checkout.

Optional diagnostics (off by default, they multiply IPOPT's work):

* ``--ipopt-starts``: IPOPT also from each of the SQP's alternative initial plans (constant and
  random plans, see ``MPCConfig.starts``), keeping its best;
* ``--polish``: IPOPT started at the SQP's plan (with a small barrier, so it stays near it):
  whether the SQP's plan is a local optimum (no improvement) or not converged.

Usage::

    OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 python benchmarks/mpc_vs_ipopt.py \\
        --out results/mpc_vs_ipopt
"""

from __future__ import annotations

import argparse
import glob
import json
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from mpc_bench_output import machine_info, write_results
from tabulate import tabulate

STATES = Path(__file__).resolve().parent / "data" / "glendale_states.npz"

#: IPOPT options that make it a local polish of a given point (small barrier, little push).
POLISH_OPTIONS = {
    "mu_init": 1e-6,
    "bound_push": 1e-8,
    "bound_frac": 1e-8,
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-8,
    "warm_start_mult_bound_push": 1e-8,
}


def bundled_states(path: Path) -> list[tuple[str, int, np.ndarray, np.ndarray]]:
    """(label, k, x(k) %, u(k-1) veh/h) of a bundled state file (``bundle_states.py``)."""
    with np.load(path, allow_pickle=False) as d:
        scenario = json.loads(str(d["meta"]))["scenario"]
        rows = zip(d["seed"], d["k"], d["x0"], d["u_prev"], strict=True)
        return [(f"{scenario}/seed{int(s)}", int(k), x.astype(float), u.astype(float))
                for s, k, x, u in rows]  # fmt: skip


def recorded_states(paths: list[str]) -> list[tuple[str, int, np.ndarray, np.ndarray]]:
    """(trajectory label, k, x(k) %, u(k-1) veh/h) for k >= 1 of each trajectory file."""
    from rampnet.coordinator.identification.dataset import load_trajectory

    states = []
    for path in paths:
        traj = load_trajectory(path)
        label = f"{traj.scenario}/{traj.controller}/seed{traj.seed}"
        states += [(label, k, traj.x[k], traj.u[k - 1]) for k in range(1, traj.x.shape[0])]
    return states


def rate_violation(u: np.ndarray | None, r_min: float, r_max: float) -> float:
    """Largest excursion of rates ``u`` (veh/h) outside [r_min, r_max]; NaN without rates."""
    if u is None or not np.all(np.isfinite(u)):
        return float("nan")
    return float(np.maximum(0.0, np.maximum(r_min - u, u - r_max)).max())


def _ratio(a: float, b: float, reference_ok: bool) -> float:
    return a / b if reference_ok and b > 0 else float("nan")


def run_model(path: str, states: list, horizon: int, target: str, sqp_options: dict,
              anchors: list[str], ipopt_starts: bool, polish: bool,
              bar) -> list[dict]:  # noqa: ANN001  # fmt: skip
    """Solve every state with every solver on one model; per-state records."""
    from rampnet.coordinator.identification.model_io import load_model, read_model_file
    from rampnet.coordinator.mpc import SQPMPC, MPCConfig, MPCStatus
    from rampnet.coordinator.mpc.reference import CasadiSQPMPC, IpoptMPC

    model = load_model(path)
    if target == "auto":
        saved = read_model_file(path)
        tgt = [t.target_pct for t in saved.targets] if saved.targets else 15.0
    else:
        tgt = float(target)
    config = MPCConfig(horizon=horizon, target=tgt)
    sqp = SQPMPC(model, replace(config, **sqp_options))
    ipopt = IpoptMPC.from_model(model, config)
    casadi = {q: CasadiSQPMPC.from_model(model, config, qpsol=q) for q in anchors}
    ipopt_polish = IpoptMPC.from_model(model, config, ipopt_options=POLISH_OPTIONS) if polish \
        else None  # fmt: skip
    name = Path(path).stem
    lo, hi = config.r_min, config.r_max
    records = []
    for index, (label, k, x0, u_prev) in enumerate(states):
        a = sqp.solve(x0, u_prev, warm=False)
        a_rates = sqp.last_qp_rates
        b = ipopt.solve(x0, u_prev, warm=False)
        ok = b.status is MPCStatus.OPTIMAL
        rec = {
            "model": name, "state": index, "trajectory": label, "k": k,
            "ipopt_ok": ok,
            "sqp_merit": a.merit, "ipopt_merit": b.merit,
            "merit_ratio": _ratio(a.merit, b.merit, ok),
            "sqp_objective": a.objective, "ipopt_objective": b.objective,
            "objective_ratio": _ratio(a.objective, b.objective, ok),
            "sqp_status": a.status.value, "ipopt_status": b.status.value,
            "ipopt_message": b.message,
            "sqp_s": a.solve_time, "ipopt_s": b.solve_time,
            "sqp_iterations": a.iterations, "ipopt_iterations": b.iterations,
            "sqp_rate_violation": rate_violation(a_rates, lo, hi),
            "ipopt_rate_violation": rate_violation(ipopt.last_rates, lo, hi),
            "sqp_state_violation": a.max_violation, "ipopt_state_violation": b.max_violation,
            "sqp_message": a.message,
        }  # fmt: skip
        for qpsol, solver in casadi.items():
            c = solver.solve(x0, u_prev, warm=False)
            key = f"casadi_{qpsol}"
            rec.update({
                f"{key}_merit": c.merit, f"{key}_status": c.status.value,
                f"{key}_ok": c.status is MPCStatus.OPTIMAL, f"{key}_message": c.message,
                f"{key}_merit_ratio": _ratio(c.merit, b.merit, ok),
                f"{key}_s": c.solve_time, f"{key}_iterations": c.iterations,
                f"{key}_rate_violation": rate_violation(solver.last_rates, lo, hi),
                f"{key}_state_violation": c.max_violation,
            })  # fmt: skip
        if ipopt_starts:
            plans = [p for _, p in sqp._alternative_plans(np.asarray(u_prev, float), [])]
            t0 = time.perf_counter()
            tries = [b] + [ipopt.solve(x0, u_prev, u_init=p) for p in plans]
            merits = [t.merit for t in tries if t.status is MPCStatus.OPTIMAL]
            best = min(merits) if merits else float("nan")
            rec["ipopt_multistart_merit"] = best
            rec["ipopt_multistart_s"] = b.solve_time + time.perf_counter() - t0
            rec["merit_ratio_vs_multistart"] = _ratio(a.merit, best, bool(merits))
        if ipopt_polish is not None:
            c = ipopt_polish.solve(x0, u_prev, u_init=a.u_plan)
            good = c.status is MPCStatus.OPTIMAL and a.merit > 0
            rec["polished_merit"] = c.merit
            rec["polish_gain"] = 1.0 - c.merit / a.merit if good else float("nan")
        records.append(rec)
        bar.update(1)
    return records


def _times(rows: list[dict], key: str) -> dict[str, float]:
    t = np.array([r[key] for r in rows]) * 1e3
    return {"median_ms": float(np.median(t)), "p99_ms": float(np.percentile(t, 99))}


def summarise(records: list[dict], anchors: list[str]) -> list[dict]:
    """Per model: IPOPT failures, share within 1 % of IPOPT, worst ratio, violations, times."""
    out = []
    for name in dict.fromkeys(r["model"] for r in records):
        rows = [r for r in records if r["model"] == name]
        ratio = np.array([r["merit_ratio"] for r in rows])
        compared = np.isfinite(ratio)
        oratio = np.array([r["objective_ratio"] for r in rows])[compared]
        summary = {
            "model": name, "states": len(rows),
            "ipopt_failed": int(np.sum(~compared)),
            "compared": int(np.sum(compared)),
            "within_1pct": int(np.sum(ratio[compared] <= 1.01)),
            "sqp_lower": int(np.sum(ratio[compared] < 0.999)),
            "worst_ratio": float(np.max(ratio[compared])) if compared.any() else float("nan"),
            "median_ratio": float(np.median(ratio[compared])) if compared.any() else float("nan"),
            "objective_within_1pct": int(np.sum(oratio <= 1.01)),
            "sqp_rate_violation_max": float(np.nanmax([r["sqp_rate_violation"] for r in rows])),
            "sqp_rate_unchecked": int(np.sum(np.isnan([r["sqp_rate_violation"] for r in rows]))),
            "ipopt_rate_violation_max": float(np.nanmax([r["ipopt_rate_violation"]
                                                         for r in rows])),
            "sqp_state_violation_max": max(r["sqp_state_violation"] for r in rows),
            "ipopt_state_violation_max": max(r["ipopt_state_violation"] for r in rows),
            **{f"sqp_{k}": v for k, v in _times(rows, "sqp_s").items()},
            **{f"ipopt_{k}": v for k, v in _times(rows, "ipopt_s").items()},
            "sqp_mean_iterations": float(np.mean([r["sqp_iterations"] for r in rows])),
            "sqp_statuses": " ".join(f"{k}:{v}" for k, v in
                                     Counter(r["sqp_status"] for r in rows).items()),
            "ipopt_statuses": " ".join(f"{k}:{v}" for k, v in
                                       Counter(r["ipopt_status"] for r in rows).items()),
        }  # fmt: skip
        for qpsol in anchors:
            key = f"casadi_{qpsol}"
            ok = np.array([r[f"{key}_ok"] for r in rows])
            cr = np.array([r[f"{key}_merit_ratio"] for r in rows])
            both = np.isfinite(cr) & ok
            summary.update({
                f"{key}_failed": int(np.sum(~ok)),
                f"{key}_compared": int(np.sum(both)),
                f"{key}_within_1pct": int(np.sum(cr[both] <= 1.01)),
                f"{key}_worst_ratio": float(np.max(cr[both])) if both.any() else float("nan"),
                f"{key}_best_ratio": float(np.min(cr[both])) if both.any() else float("nan"),
                # over its successful solves (a failed solve's point means nothing)
                f"{key}_rate_violation_max": float(np.nanmax(
                    [r[f"{key}_rate_violation"] for r in rows if r[f"{key}_ok"]]
                )) if ok.any() else float("nan"),
                **{f"{key}_{k}": v for k, v in _times(rows, f"{key}_s").items()},
                f"{key}_statuses": " ".join(f"{k}:{v}" for k, v in
                                            Counter(r[f"{key}_status"] for r in rows).items()),
            })  # fmt: skip
            # rampnet's SQP against this anchor where both it and IPOPT succeeded
            sr = np.array([r["sqp_merit"] / r[f"{key}_merit"] if r[f"{key}_merit"] > 0
                           else np.nan for r in rows])[both]  # fmt: skip
            summary[f"sqp_vs_{key}_worst_ratio"] = float(np.max(sr)) if sr.size else float("nan")
        if "merit_ratio_vs_multistart" in rows[0]:
            ms = np.array([r["merit_ratio_vs_multistart"] for r in rows])
            best = np.array([r["ipopt_multistart_merit"] for r in rows])
            default = np.array([r["ipopt_merit"] for r in rows]) / best
            keep = compared & np.isfinite(default)
            summary["within_1pct_of_ipopt_multistart"] = int(np.sum(ms[np.isfinite(ms)] <= 1.01))
            summary["ipopt_default_within_1pct_of_its_multistart"] = int(
                np.sum(default[keep] <= 1.01)
            )
            summary["ipopt_multistart_median_ms"] = float(
                np.median([r["ipopt_multistart_s"] for r in rows]) * 1e3
            )
        if "polish_gain" in rows[0]:
            gain = np.array([r["polish_gain"] for r in rows])
            summary["polish_failed"] = int(np.sum(np.isnan(gain)))
            summary["polish_gain_over_1pct"] = int(np.sum(gain[np.isfinite(gain)] > 0.01))
            summary["polish_gain_max"] = float(np.nanmax(gain)) if np.isfinite(gain).any() \
                else float("nan")  # fmt: skip
        out.append(summary)
    return out


def _table(rows: list[list[Any]], head: list[str]) -> str:
    return tabulate([[str(c) for c in row] for row in rows], head, tablefmt="github",
                    disable_numparse=True)  # fmt: skip


def markdown(summary: list[dict], anchors: list[str]) -> str:
    """The summary as markdown tables: correctness, then time."""
    head = ["model", "states", "IPOPT failed", "SQP within 1 % of IPOPT or lower",
            "SQP lower by > 0.1 %", "worst SQP / IPOPT",
            "unclipped rate-bound violation SQP / IPOPT (veh/h)",
            "max state-bound violation SQP / IPOPT (%)", "SQP statuses"]  # fmt: skip
    rows = [
        [s["model"], s["states"], s["ipopt_failed"], f"{s['within_1pct']} of {s['compared']}",
         s["sqp_lower"], f"{s['worst_ratio']:.5g}",
         f"{s['sqp_rate_violation_max']:.2g} / {s['ipopt_rate_violation_max']:.2g}",
         f"{s['sqp_state_violation_max']:.3g} / {s['ipopt_state_violation_max']:.3g}",
         s["sqp_statuses"]]
        for s in summary
    ]  # fmt: skip
    lines = [_table(rows, head)]
    if anchors:
        head = ["model", "anchor", "failed", "within 1 % of IPOPT or lower",
                "anchor / IPOPT best – worst", "worst rampnet SQP / anchor",
                "unclipped rate-bound violation, successful solves (veh/h)",
                "statuses"]  # fmt: skip
        rows = []
        for s in summary:
            for q in anchors:
                key = f"casadi_{q}"
                rows.append([s["model"], f"CasADi sqpmethod + {q}", s[f"{key}_failed"],
                             f"{s[f'{key}_within_1pct']} of {s[f'{key}_compared']}",
                             f"{s[f'{key}_best_ratio']:.5g} – {s[f'{key}_worst_ratio']:.5g}",
                             f"{s[f'sqp_vs_{key}_worst_ratio']:.5g}",
                             f"{s[f'{key}_rate_violation_max']:.2g}",
                             s[f"{key}_statuses"]])  # fmt: skip
        lines += ["", _table(rows, head)]
    head = ["model", "rampnet SQP median / p99 (ms)", "IPOPT median / p99 (ms)", "IPOPT / SQP",
            *(f"CasADi SQP + {q} median / p99 (ms)" for q in anchors)]  # fmt: skip
    rows = [
        [s["model"], f"{s['sqp_median_ms']:.2f} / {s['sqp_p99_ms']:.1f}",
         f"{s['ipopt_median_ms']:.1f} / {s['ipopt_p99_ms']:.1f}",
         f"{s['ipopt_median_ms'] / s['sqp_median_ms']:.1f}×",
         *(f"{s[f'casadi_{q}_median_ms']:.1f} / {s[f'casadi_{q}_p99_ms']:.1f}" for q in anchors)]
        for s in summary
    ]  # fmt: skip
    lines += ["", _table(rows, head)]
    extra = [s for s in summary if "within_1pct_of_ipopt_multistart" in s or "polish_gain_max"
             in s]  # fmt: skip
    if extra:
        head = ["model", "SQP within 1 % of IPOPT's best of its multi-start",
                "IPOPT default within 1 % of its own multi-start", "IPOPT multi-start median (ms)",
                "IPOPT polish from the SQP's plan gains > 1 %", "largest polish gain"]  # fmt: skip
        rows = [
            [s["model"], s.get("within_1pct_of_ipopt_multistart", "-"),
             s.get("ipopt_default_within_1pct_of_its_multistart", "-"),
             f"{s.get('ipopt_multistart_median_ms', float('nan')):.0f}",
             s.get("polish_gain_over_1pct", "-"), f"{s.get('polish_gain_max', float('nan')):.1%}"]
            for s in extra
        ]  # fmt: skip
        lines += ["", _table(rows, head)]
    return "\n".join(lines)


def main() -> None:
    from rampnet import networks

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=Path, default=STATES, help="bundled state file")
    parser.add_argument("--trajectories", help="glob of trajectory npz (instead of --states)")
    parser.add_argument(
        "--models",
        nargs="*",
        default=None,
        help="model files (default: the shipped glendale SINDYc and DMDc)",
    )
    parser.add_argument("--anchors", default="osqp,qrqp",
                        help="QP solvers of CasADi's sqpmethod anchors, comma-separated "
                             "('' for none)")  # fmt: skip
    parser.add_argument("--horizon", type=int, default=4)
    parser.add_argument("--target", default="15", help='ô in %%, or "auto" (model\'s targets)')
    parser.add_argument(
        "--sqp-option",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="MPCConfig override for rampnet's SQP only (JSON value)",
    )
    parser.add_argument(
        "--ipopt-starts",
        action="store_true",
        help="also IPOPT from the SQP's alternative plans (best kept)",
    )
    parser.add_argument(
        "--polish",
        action="store_true",
        help="also IPOPT started at the SQP's plan (local-optimality check)",
    )
    parser.add_argument("--limit", type=int, default=0, help="use the first N states only")
    parser.add_argument("--out", type=Path, default=Path("results/mpc_vs_ipopt"))
    args = parser.parse_args()
    sqp_options = {}
    for item in args.sqp_option:
        key, _, value = item.partition("=")
        val = json.loads(value)
        sqp_options[key] = tuple(val) if isinstance(val, list) else val
    anchors = [a for a in args.anchors.split(",") if a]
    models = args.models
    if models is None:
        models = [str(networks.bundled_model("glendale", kind)) for kind in ("sindyc", "dmdc")]
    if args.trajectories:
        paths = sorted(glob.glob(args.trajectories))
        if not paths:
            raise SystemExit(f"no trajectories match {args.trajectories!r}")
        states, source = recorded_states(paths), f"{len(paths)} trajectories"
    else:
        states, source = bundled_states(args.states), str(args.states)
    if args.limit:
        states = states[: args.limit]
    from tqdm import tqdm

    machine = machine_info()
    machine["sqp_options"] = json.dumps({k: list(v) if isinstance(v, tuple) else v
                                         for k, v in sqp_options.items()})  # fmt: skip
    machine["states"] = f"{len(states)} from {source}"
    machine["models"] = " ".join(models)
    print("machine:", ", ".join(f"{k}={v}" for k, v in machine.items()))
    t0 = time.perf_counter()
    records: list[dict] = []
    with tqdm(total=len(models) * len(states), unit="state") as bar:
        for path in models:
            bar.set_description(Path(path).stem)
            records += run_model(path, states, args.horizon, args.target, sqp_options, anchors,
                                 args.ipopt_starts, args.polish, bar)  # fmt: skip
    machine["wall_s"] = f"{time.perf_counter() - t0:.1f}"
    summary = summarise(records, anchors)
    write_results(args.out, {"mpc_vs_ipopt.csv": summary, "mpc_vs_ipopt_states.csv": records},
                  machine)  # fmt: skip
    table = markdown(summary, anchors)
    (args.out / "mpc_vs_ipopt.md").write_text(table + "\n", encoding="utf-8")
    print(table)
    print(f"wrote {args.out / 'mpc_vs_ipopt.csv'}, {args.out / 'mpc_vs_ipopt_states.csv'}")


if __name__ == "__main__":
    main()
