"""Benchmark: the distributed runtime against the in-process runner, like for like.

For each controller, alternating, ``--repeat`` times, in the same session, both as the command a
user types, on the same scenario, window, burn-in and seed:

* ``in-process``: ``rampnet compare --controllers C --seeds SEED --jobs 1`` (the world and the
  law or the MPC in one worker process);
* ``distributed``: ``rampnet launch --controller C --seed SEED`` (the bridge, one agent process
  per meter, the coordinator for an MPC controller, on a loopback Zenoh bus, messages signed).

Both write the same result files (``summary.csv``, ``stations.csv``, ``meters.csv``,
``timeseries.parquet``, ``tables.md``, ``runs.json``, the plots and the run's trajectory; the
launch adds its own ``distributed.json`` and the children's folders), and the wall time of each
is the whole command's, from start to exit. The window is the scenario's (glendale: 3600 s
after a 1800 s burn-in) unless ``--duration`` / ``--burn-in`` say otherwise; the share of the
simulated time in the window is reported (the burn-in should not dominate).

Reported: median wall times and their ratio (target <= 1.15 on glendale), whether both applied
the same rates at every step (from the two ``timeseries.parquet``) and reached the same TTS, the
distributed run's measurement→applied latency p50/p99, plan share (MPC), the agents' peak memory
and the start-up time (all processes up), and the machine's load.

The two sides run one after the other: one SUMO process at a time. Usage::

    python benchmarks/distributed_overhead.py --scenario glendale --controllers alinea \\
        --repeat 1 --out results/bench_distributed
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

#: Result files both sides must write.
RESULT_FILES = ("summary.csv", "stations.csv", "meters.csv", "timeseries.parquet", "tables.md",
                "runs.json")  # fmt: skip


def _window(args: argparse.Namespace) -> list[str]:
    out = []
    if args.duration:
        out += ["--duration", repr(args.duration)]
    if args.burn_in is not None:
        out += ["--burn-in", repr(args.burn_in)]
    return out


def _timed(cmd: list[str], out: Path) -> float:
    """Run ``cmd`` to its end; its wall time (s). Its output goes to ``<out>.log``."""
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with (out.parent / f"{out.name}.log").open("w") as log:
        done = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT)
    wall = time.perf_counter() - t0
    if done.returncode:
        raise RuntimeError(f"{' '.join(cmd)} failed (rc {done.returncode}); see {out}.log")
    return wall


def _rates(out: Path) -> np.ndarray:
    """Applied rates per step and meter (k >= 0) from a run's ``timeseries.parquet``."""
    ts = pd.read_parquet(out / "timeseries.parquet")
    meters = ts[(ts["element"] == "meter") & (ts["k"] >= 0)]
    return meters.pivot_table(index="k", columns="id", values="rate_veh_h").to_numpy()


def one_pair(scenario: str, controller: str, seed: int, window: list[str], out: Path) -> dict:
    """In-process, then distributed, on the same run; both folders kept under ``out``."""
    cli = [sys.executable, "-m", "rampnet.cli"]
    inproc, dist = out / "in_process", out / "distributed"
    load0 = os.getloadavg()[0]
    wall_in = _timed([*cli, "compare", "--scenario", scenario, "--controllers", controller,
                      "--seeds", str(seed), "--jobs", "1", "--out", str(inproc),
                      "--no-progress", *window], inproc)  # fmt: skip
    wall_dist = _timed([*cli, "launch", "--scenario", scenario, "--controller", controller,
                        "--seed", str(seed), "--out", str(dist), "--no-progress", *window],
                       dist)  # fmt: skip
    missing = [f"{side.name}/{f}" for side in (inproc, dist) for f in RESULT_FILES
               if not (side / f).is_file()]  # fmt: skip
    if missing:
        raise RuntimeError(f"result files missing: {missing}")
    a, b = _rates(inproc), _rates(dist)
    tts = [float(pd.read_csv(side / "summary.csv")["tts_veh_h"].iloc[0]) for side in (inproc, dist)]
    d = json.loads((dist / "distributed.json").read_text())
    return {
        "in_process_wall_s": wall_in,
        "distributed_wall_s": wall_dist,
        "same_rates": bool(a.shape == b.shape and np.allclose(a, b, rtol=1e-6, atol=1e-3)),
        "tts_in_process_veh_h": tts[0],
        "tts_distributed_veh_h": tts[1],
        "latency_p50_ms": 1e3 * d["latency_s"]["p50"],
        "latency_p99_ms": 1e3 * d["latency_s"]["p99"],
        "plan_share": d["plan_share"],
        "agent_rss_mean_mib": d["agent_max_rss_mib"]["mean"],
        "agent_rss_max_mib": d["agent_max_rss_mib"]["max"],
        "startup_s": d["startup_s"],
        "misses": sum(d["misses"].values()),
        "load_1min_before": load0,
        "load_1min_after": os.getloadavg()[0],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", required=True)
    parser.add_argument("--controllers", default="alinea", help="comma-separated")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--duration", type=float, help="analysis window (s; default: scenario's)")
    parser.add_argument("--burn-in", type=float, help="burn-in (s; default: the scenario's)")
    parser.add_argument("--out", type=Path, default=Path("results/bench_distributed"))
    args = parser.parse_args()
    from rampnet.networks import load_scenario

    control = load_scenario(args.scenario).control
    window_s = args.duration or control.duration_s
    burn_in_s = control.burn_in_s if args.burn_in is None else args.burn_in
    args.out.mkdir(parents=True, exist_ok=True)
    machine = {"platform": platform.platform(), "python": platform.python_version(),
               "cpus": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M"),
               "command": " ".join(sys.argv)}  # fmt: skip
    (args.out / "machine.json").write_text(json.dumps(machine, indent=1) + "\n")
    rows = []
    for controller in args.controllers.split(","):
        pairs = []
        for index in range(args.repeat):
            where = args.out / f"{controller.replace(':', '_').replace('/', '_')}_{index}"
            pairs.append(one_pair(args.scenario, controller, args.seed, _window(args), where))
            print(json.dumps({"controller": controller, "repeat": index, **pairs[-1]}), flush=True)
        ip = statistics.median(p["in_process_wall_s"] for p in pairs)
        ds = statistics.median(p["distributed_wall_s"] for p in pairs)
        rows.append({
            "scenario": args.scenario, "controller": controller, "seed": args.seed,
            "repeat": args.repeat, "window_s": window_s, "burn_in_s": burn_in_s,
            "window_share_of_sim": window_s / (window_s + burn_in_s),
            "in_process_wall_s": ip, "distributed_wall_s": ds, "ratio": ds / ip,
            "same_rates": all(p["same_rates"] for p in pairs),
            "same_tts": all(p["tts_in_process_veh_h"] == p["tts_distributed_veh_h"]
                            for p in pairs),
            **{k: v for k, v in pairs[-1].items() if not k.endswith("wall_s")},
            "load_1min_range": "{:.2f}-{:.2f}".format(
                min(min(p["load_1min_before"], p["load_1min_after"]) for p in pairs),
                max(max(p["load_1min_before"], p["load_1min_after"]) for p in pairs)),
        })  # fmt: skip
        with (args.out / "summary.csv").open("w", newline="") as fh:
            writer = csv.DictWriter(fh, list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    print(f"wrote {args.out / 'summary.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
