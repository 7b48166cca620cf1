"""Solve time of each MPC preset's planner along a recorded closed loop (no SUMO).

Replays the states of one recorded run (a ``rampnet compare`` folder's ``timeseries.parquet``):
each step the planner of every preset plans from the recorded occupancies, applied rates and ramp
queues, as the coordinator would, and its solve time, SQP iterations and status are recorded.
The presets solve the same states one after the other, so their times are measured in the same
conditions (ratios, not absolute times, carry over between machines)::

    OPENBLAS_NUM_THREADS=1 python benchmarks/preset_solve_time.py results/eval/glendale \
        --controller alinea --seed 1 --out results/preset_solve_time.csv

A preset may carry MPC settings after a colon, ``rampnet:osqp_adaptive_rho_interval=25`` (several
joined by ``;``, values as for ``launch --mpc``). With ``--repeat R`` each planner replays the run R
times from a fresh solver; the summary's ``max_rate_diff_veh_h`` is the largest difference between
the repeats' planned rates (0: the planner is bit-reproducible on these states).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np
import pandas as pd


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folder", type=Path, help="rampnet compare results folder")
    parser.add_argument("--controller", default="alinea", help="the recorded run's controller")
    parser.add_argument("--seed", type=int, default=1, help="the recorded run's seed")
    parser.add_argument("--model", type=Path, default=None,
                        help="SINDYc model file (default: the scenario's shipped one)")  # fmt: skip
    parser.add_argument("--presets", default="study,rampnet",
                        help="comma-separated PRESET[:NAME=VALUE;...]")  # fmt: skip
    parser.add_argument("--repeat", type=int, default=1, help="replays per preset")
    parser.add_argument("--out", type=Path, required=True, help="CSV of every solve")
    args = parser.parse_args()
    from rampnet import networks
    from rampnet.cli.processes import mpc_overrides
    from rampnet.coordinator.identification.model_io import load_model
    from rampnet.coordinator.mpc.planning import Planner, RampReadings
    from rampnet.coordinator.presets import mpc_config

    spec = json.loads((args.folder / "runs.json").read_text())["scenario_file"]
    scenario = networks.load_scenario(spec)
    model_path = args.model or networks.bundled_model(scenario.name, "sindyc")
    if model_path is None:
        parser.error(f"no shipped SINDYc model for {scenario.name!r}: give --model")
    model = load_model(model_path)
    ts = pd.read_parquet(args.folder / "timeseries.parquet")
    run = ts[(ts["controller"] == args.controller) & (ts["seed"] == args.seed) & (ts["k"] >= -1)]
    if run.empty:
        parser.error(f"no run of {args.controller!r} on seed {args.seed} in {args.folder}")

    def pivot(element: str, column: str, ids: tuple[str, ...]) -> pd.DataFrame:
        rows = run[run["element"] == element]
        return rows.pivot(index="k", columns="id", values=column)[list(ids)]

    occ = pivot("station", "occupancy_pct", scenario.station_ids)
    rate = pivot("meter", "rate_veh_h", scenario.meter_ids)
    queue = pivot("meter", "queue_veh", scenario.meter_ids) + pivot(
        "meter", "backlog_veh", scenario.meter_ids
    )
    served = (
        pivot("meter", "discharged_veh", scenario.meter_ids)
        * 3600.0
        / (scenario.control.interval_s)
    )
    bounds = (scenario.control.r_min_veh_h, scenario.control.r_max_veh_h)
    rows = []
    for label in args.presets.split(","):
        preset, _, changes = label.partition(":")
        overrides = mpc_overrides([c for c in changes.split(";") if c]) or None
        config = mpc_config(preset, scenario, model_path, overrides=overrides)
        for repeat in range(args.repeat):
            planner = Planner(model, config, linear=False)
            for k in occ.index:
                ramps = RampReadings(queue.loc[k].to_numpy(), served.loc[k].to_numpy())
                outcome = planner.plan(
                    occ.loc[k].to_numpy(), np.clip(rate.loc[k].to_numpy(), *bounds), ramps
                )
                rows.append({"preset": label, "repeat": repeat, "k": int(k),
                             "solve_ms": 1e3 * float(outcome.solver["solve_time_s"]),
                             "iterations": outcome.solver["iterations"],
                             "status": outcome.solver["status"],
                             "rates": np.full(len(scenario.meter_ids), np.nan)
                             if outcome.rates_veh_h is None else outcome.rates_veh_h})  # fmt: skip
    table = pd.DataFrame(rows)
    spread = table.groupby(["preset", "k"], sort=False)["rates"].agg(
        lambda plans: float(np.max(np.ptp(np.stack(list(plans)), axis=0)))
    )
    table["rates"] = table["rates"].map(lambda r: " ".join(f"{v:.6f}" for v in r))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out, index=False)
    solves = table[table["k"] > -1]  # the first solve builds the solver
    summary = solves.groupby("preset", sort=False).agg(
        median_ms=("solve_ms", "median"),
        p90_ms=("solve_ms", lambda s: s.quantile(0.9)),
        max_ms=("solve_ms", "max"),
        median_iterations=("iterations", "median"),
        optimal=("status", lambda s: int((s == "optimal").sum())),
        steps=("status", "size"),
    )
    summary["max_rate_diff_veh_h"] = spread.groupby(level="preset", sort=False).max()
    text = summary.round(2).to_string()
    load = os.getloadavg()
    text += f"\nload average {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f}\n"
    args.out.with_suffix(".txt").write_text(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
