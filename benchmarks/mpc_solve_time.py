"""Solve time of the `rampnet` MPC on recorded glendale states: the QP in vehicles against the QP
with its queue states scaled (issue 24, item 4), with the plans compared.

Replays the recorded closed loops of the shipped SINDYc model's `rampnet` MPC (the folders'
``runs/sindyc-mpc*.json``: per step the measurement and the solver's record) through
:class:`rampnet.coordinator.mpc.planning.Planner`, the coordinator's own step: each variant has its
own planner (its own demand estimate and warm start), burn-in measurements go to ``observe`` as in
the loop, and every state with a recorded plan is planned by every variant in turn, the order
rotated from state to state (interleaved, so load changes hit all variants alike). Variants
(overrides of the ``rampnet`` preset):

``vehicles``
    The preset before item 4: queues in vehicles inside the QP, OSQP to 1e-5, no polishing, no
    wait rows. It replays the recorded runs exactly (checked: the largest difference from the
    recorded predictions is printed and kept).
``scaled``
    Queues in units of 50 veh inside the QP (``queue_scale``), OSQP as before.
``conditioned``
    Item 4's settings: scaled queues, OSQP to 1e-6 and polished (no wait rows).
``reference``, ``reference-scaled``
    OSQP to 1e-8 (converged QPs), in vehicles and scaled: what the plans converge to.
``rampnet``, ``reference-wait``
    The preset as it is now: item 4's settings plus the wait rows of issue 25 (a different
    problem: compared with ``vehicles`` for how the plans change, and with ``reference-wait``,
    the same problem to OSQP 1e-8).
``study``
    The `study` preset, for its time only (a different problem: no plan comparison).

Per solve: wall time (the MPC's own ``solve_time_s``), SQP and OSQP iterations, status, the study's
objective J of the plan, and the plan's first rates compared with the ``vehicles`` and the
``reference`` variants' on the same state (largest |Δu| over the meters, veh/h; J's relative
difference)::

    OPENBLAS_NUM_THREADS=1 python benchmarks/mpc_solve_time.py \
        --out benchmarks/results/mpc_solve_time
    python benchmarks/mpc_solve_time.py --table-from benchmarks/results/mpc_solve_time

writes ``solves.csv`` (one row per variant and state), ``meta.json`` (command, machine, load) and
``summary.md`` (the table, rebuilt from the two files with ``--table-from``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {
    "dark": ROOT / "benchmarks/results/learn_glendale_dark_mpc",
    "study": ROOT / "benchmarks/results/learn_glendale_study_warm",
}
MODEL = ROOT / "networks/models/glendale_sindyc.json"
_NO_WAIT = {"wait_limits_s": None}  # the problem of item 4: no wait rows (issue 25)
_BEFORE = {"osqp_eps_abs": 1e-5, "osqp_eps_rel": 1e-5, "osqp_polish": False, **_NO_WAIT}
_TIGHT = {"osqp_eps_abs": 1e-8, "osqp_eps_rel": 1e-8, "osqp_polish": False}
#: variant -> (preset, overrides, the variant solving the same problem to OSQP 1e-8)
VARIANTS: dict[str, tuple[str, dict[str, object] | None, str | None]] = {
    "vehicles": ("rampnet", {"queue_scale": 1.0, **_BEFORE}, "reference"),
    "scaled": ("rampnet", {"queue_scale": 50.0, **_BEFORE}, "reference"),
    "conditioned": ("rampnet", _NO_WAIT, "reference"),
    "reference": ("rampnet", {"queue_scale": 1.0, **_TIGHT, **_NO_WAIT}, "reference"),
    "reference-scaled": ("rampnet", {"queue_scale": 50.0, **_TIGHT, **_NO_WAIT}, "reference"),
    "rampnet": ("rampnet", None, "reference-wait"),
    "reference-wait": ("rampnet", {"queue_scale": 50.0, **_TIGHT}, "reference-wait"),
    "study": ("study", None, None),
}
#: plans agree when the first rates are within this (veh/h) and J within this (relative)
RATE_TOL_VEH_H, OBJ_TOL_REL = 1.0, 1e-4


def _load() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "n/a"


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "n/a"


def replay(folders: dict[str, Path], runs: int | None) -> tuple[pd.DataFrame, float]:
    """Every variant on every recorded state; the rows and the replay check (%, veh)."""
    from rampnet.coordinator.identification.model_io import load_model
    from rampnet.coordinator.mpc.planning import Planner, RampReadings
    from rampnet.coordinator.presets import mpc_config
    from rampnet.networks import load_scenario
    from rampnet.sim.measurement import IntervalMeasurement

    model = load_model(MODEL)
    names = list(VARIANTS)
    rows: list[dict[str, object]] = []
    replay_err = 0.0
    state_index = 0
    for label, folder in folders.items():
        scenario = load_scenario(json.loads((folder / "runs.json").read_text())["scenario"])
        configs = {
            v: mpc_config(preset, scenario, MODEL, overrides=ov)
            for v, (preset, ov, _) in VARIANTS.items()
        }
        files = sorted((folder / "runs").glob("sindyc-mpc*.json"))[:runs]
        for path in files:
            run = json.loads(path.read_text())
            planners = {v: Planner(model, configs[v], linear=False) for v in names}
            for record, recorded in zip(run["measurements"], run["solver"], strict=False):
                m = IntervalMeasurement.from_record(record)
                ramps = RampReadings(m.ramp_queue_veh, m.served_veh_h)
                if not recorded.get("status"):  # the burn-in under ALINEA: estimators only
                    for planner in planners.values():
                        planner.observe(m.occupancy_pct, m.rate_veh_h, ramps)
                    continue
                shift = state_index % len(names)
                state_index += 1
                outcomes = {}
                for v in names[shift:] + names[:shift]:
                    outcomes[v] = planners[v].plan(m.occupancy_pct, m.rate_veh_h, ramps)
                err = np.abs(
                    np.asarray(outcomes["vehicles"].solver["x_pred"])
                    - np.asarray(recorded["x_pred"])
                ).max()
                replay_err = max(replay_err, float(err))
                for v in names:
                    out = outcomes[v]
                    row: dict[str, object] = {
                        "start": label, "seed": run["seed"], "k": m.k, "variant": v,
                        "solve_ms": 1e3 * float(out.solver["solve_time_s"]),
                        "sqp_iterations": out.solver["iterations"],
                        "qp_iterations": out.solver["qp_iterations"],
                        "status": out.solver["status"],
                        "objective": out.solver["objective"],
                    }  # fmt: skip
                    reference = VARIANTS[v][2]
                    for column, other in (("vehicles", "vehicles"), ("reference", reference or "")):
                        du = dobj = np.nan
                        ref = outcomes[other] if reference is not None else None
                        if ref is not None and out.ok and ref.ok:
                            du = float(np.abs(out.rates_veh_h - ref.rates_veh_h).max())
                            j = float(out.solver["objective"])
                            j_ref = float(ref.solver["objective"])
                            dobj = (j - j_ref) / abs(j_ref)
                        row[f"du_vs_{column}"] = du
                        row[f"dobj_vs_{column}"] = dobj
                    rows.append(row)
    return pd.DataFrame(rows), replay_err


def table(df: pd.DataFrame, meta: dict[str, object]) -> str:
    """The summary (markdown) of the solves in ``df``."""
    lines = [
        "# Solve time of the `rampnet` MPC on recorded glendale states (issue 24, item 4)",
        "",
        f"Command: `{meta.get('command', 'n/a')}`  ",
        f"Machine: {meta.get('machine', 'n/a')}  ",
        f"Load (1/5/15 min) before: {meta.get('load_before', 'n/a')}, after: "
        f"{meta.get('load_after', 'n/a')}; wall {meta.get('wall_s', float('nan')):.0f} s  ",
        f"Replay check: `vehicles` against the recorded predictions, largest difference "
        f"{meta.get('replay_max_diff', float('nan')):.3g} (%, veh)",
        "",
        "Time: the MPC's wall time per plan (ms); `× vehicles`: median against the `vehicles` "
        "variant's on the same states. QP it.: OSQP iterations per plan (all QPs, median). "
        "`vs reference`: against the same problem solved to OSQP 1e-8 (`reference`; for "
        "`rampnet`, with its wait rows, `reference-wait`). "
        f"Agreement of the applied (first) rates and of J: share of states with |Δu| > "
        f"{RATE_TOL_VEH_H:g} veh/h, largest |Δu| (veh/h), largest |ΔJ| / J.",
        "",
        "| start | variant | plans | median | p90 | p99 | × vehicles | QP it. | SQP it. | "
        "vs vehicles: >1 veh/h, max Δu, max ΔJ | vs reference: >1 veh/h, max Δu, max ΔJ |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    groups = [("dark", df[df["start"] == "dark"]), ("study", df[df["start"] == "study"]),
              ("both", df)]  # fmt: skip
    for start, part in groups:
        if part.empty:
            continue
        base = part.loc[part["variant"] == "vehicles", "solve_ms"].median()
        for variant in VARIANTS:
            g = part[part["variant"] == variant]
            if g.empty:
                continue
            t = g["solve_ms"]
            cells = [start, f"`{variant}`", str(len(g)), f"{t.median():.2f}",
                     f"{t.quantile(0.9):.2f}", f"{t.quantile(0.99):.1f}",
                     f"{t.median() / base:.2f}", f"{g['qp_iterations'].median():.0f}",
                     f"{g['sqp_iterations'].mean():.2f}"]  # fmt: skip
            for other in ("vehicles", "reference"):
                du, dj = g[f"du_vs_{other}"], g[f"dobj_vs_{other}"].abs()
                if du.isna().all():
                    cells.append("—")
                else:
                    cells.append(f"{100 * (du > RATE_TOL_VEH_H).mean():.1f} %, {du.max():.3g}, "
                                 f"{dj.max():.2g}")  # fmt: skip
            lines.append("| " + " | ".join(cells) + " |")
    counts = []
    for variant in VARIANTS:
        seen = df.loc[df["variant"] == variant, "status"].value_counts()
        if not seen.empty:
            counts.append(f"`{variant}` " + ", ".join(f"{n} {s}" for s, n in seen.items()))
    lines += ["", "Statuses: " + "; ".join(counts) + "."]
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/mpc_solve_time")
    parser.add_argument("--runs", type=int, default=None, help="run files per folder (all)")
    parser.add_argument("--table-from", type=Path, default=None,
                        help="rebuild summary.md from solves.csv and meta.json there")  # fmt: skip
    args = parser.parse_args()
    if args.table_from is not None:
        df = pd.read_csv(args.table_from / "solves.csv")
        meta_path = args.table_from / "meta.json"
        meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
        text = table(df, meta)
        (args.table_from / "summary.md").write_text(text)
        print(text)
        return 0
    import osqp

    meta: dict[str, object] = {
        "command": " ".join(["python", *sys.argv]),
        "machine": f"{os.cpu_count()} cores ({_cpu()}), {platform.system()} "
        f"{platform.release()}, Python {platform.python_version()}, numpy {np.__version__}, "
        f"osqp {osqp.__version__}, OPENBLAS_NUM_THREADS="
        f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}",
        "load_before": _load(),
        "date": time.strftime("%Y-%m-%d %H:%M"),
    }
    started = time.perf_counter()
    df, replay_err = replay(FOLDERS, args.runs)
    meta.update(load_after=_load(), wall_s=time.perf_counter() - started,
                replay_max_diff=replay_err)  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    df.to_csv(args.out / "solves.csv", index=False, float_format="%.6g")
    (args.out / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    text = table(df, meta)
    (args.out / "summary.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
