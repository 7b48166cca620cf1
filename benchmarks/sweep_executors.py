"""Benchmark: one sweep on the local process pool (``--jobs 2``) and on Ray (``--executor ray
--jobs 2``, a local Ray of 2 CPUs started and stopped by the command), like for like
(``--jobs N`` for another N on both sides).

Both sides are the command a user types, ``rampnet compare --scenario S --controllers C
--seeds K --jobs 2 [--executor ray]``, timed from start to exit (Ray's start-up and shutdown
included), alternating, ``--repeat`` times, in one session. Each side's folder is kept; the
script checks that both wrote the same files and the same ``summary.csv`` / ``timeseries.parquet``.

Written into ``--out``: ``sweep_executors.csv`` (one row per side and repeat: wall time, the sum
of the runs' own wall times from ``runs.json``, the machine's 1-min load before and after),
``sweep_executors.png`` (wall time per side and repeat), ``machine.json`` and a printed
summary (median wall per side, ratio ray / local). With ``--jobs 2`` it needs both SUMO slots
(two runs at once)::

    /work/bin/slot -n 2 python benchmarks/sweep_executors.py --scenario bottleneck \\
        --controllers none,alinea --seeds 1,2,3 --repeat 2 --out results/bench_sweep_executors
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

import pandas as pd

SIDES = {"local": [], "ray": ["--executor", "ray"]}


def _files(folder: Path) -> set[Path]:
    return {p.relative_to(folder) for p in folder.rglob("*") if p.is_file()}


def one_side(side: str, args: argparse.Namespace, out: Path) -> dict:
    """Run the sweep on ``side`` into ``out``; its wall time and the runs' own."""
    cmd = [sys.executable, "-m", "rampnet.cli", "compare", "--scenario", args.scenario,
           "--controllers", args.controllers, "--seeds", args.seeds, "--jobs", str(args.jobs),
           *SIDES[side], "--out", str(out), "--no-progress"]  # fmt: skip
    if args.duration:
        cmd += ["--duration", repr(args.duration)]
    if args.burn_in is not None:
        cmd += ["--burn-in", repr(args.burn_in)]
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}  # a local Ray, always
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    with (out.parent / f"{out.name}.log").open("w") as log:
        done = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
    wall = time.perf_counter() - t0
    if done.returncode:
        raise RuntimeError(f"{' '.join(cmd)} failed (rc {done.returncode}); see {out}.log")
    runs = json.loads((out / "runs.json").read_text())
    return {
        "side": side,
        "wall_s": wall,
        "runs_wall_sum_s": sum(r["wall_s"] for r in runs["runs"]),
        "runs": len(runs["runs"]),
        "load_1min_before": load0,
        "load_1min_after": os.getloadavg()[0],
    }


def same_results(a: Path, b: Path) -> bool:
    """Both folders hold the same files, summary and time series."""
    if _files(a) != _files(b):
        return False
    summary = pd.read_csv(a / "summary.csv").equals(pd.read_csv(b / "summary.csv"))
    ts = pd.read_parquet(a / "timeseries.parquet").equals(pd.read_parquet(b / "timeseries.parquet"))
    return bool(summary and ts)


def _figure(rows: list[dict], path: Path, title: str, jobs: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    sides = list(SIDES)
    for i, side in enumerate(sides):
        walls = [r["wall_s"] for r in rows if r["side"] == side]
        ax.scatter([i] * len(walls), walls, color=f"C{i}", zorder=3)
        ax.bar(i, statistics.median(walls), color=f"C{i}", alpha=0.4, width=0.5)
    ax.set_xticks(range(len(sides)), [f"--jobs {jobs} (process pool)",
                                      f"--executor ray --jobs {jobs}"])  # fmt: skip
    ax.set_ylabel("sweep wall time (s)")
    ax.set_title(title, fontsize=9)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="bottleneck")
    parser.add_argument("--controllers", default="none,alinea")
    parser.add_argument("--seeds", default="1,2,3")
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--jobs", type=int, default=2, help="runs at once on both sides")
    parser.add_argument("--duration", type=float, help="analysis window (s; default: scenario's)")
    parser.add_argument("--burn-in", type=float, help="burn-in (s; default: the scenario's)")
    parser.add_argument("--out", type=Path, default=Path("results/bench_sweep_executors"))
    args = parser.parse_args()
    if args.repeat < 1:
        parser.error(f"--repeat must be >= 1, got {args.repeat}")
    if args.jobs < 1:
        parser.error(f"--jobs must be >= 1, got {args.jobs}")
    args.out.mkdir(parents=True, exist_ok=True)
    machine = {"platform": platform.platform(), "python": platform.python_version(),
               "cpus": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M"),
               "command": " ".join(sys.argv)}  # fmt: skip
    try:
        import ray

        machine["ray"] = ray.__version__
    except ImportError:
        raise SystemExit("Ray is missing: pip install -e '.[scale]'") from None
    (args.out / "machine.json").write_text(json.dumps(machine, indent=1) + "\n")
    rows: list[dict] = []
    identical = True
    total = args.repeat * len(SIDES)
    for index in range(args.repeat):
        order = list(SIDES) if index % 2 == 0 else list(reversed(SIDES))
        folders = {}
        for side in order:
            folders[side] = args.out / f"{side}_{index}"
            rows.append({"repeat": index, **one_side(side, args, folders[side])})
            print(f"[{len(rows)}/{total}] {json.dumps(rows[-1])}", flush=True)
        same = same_results(folders["local"], folders["ray"])
        identical &= same
        print(f"repeat {index}: same result files and values: {same}", flush=True)
    with (args.out / "sweep_executors.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    median = {s: statistics.median(r["wall_s"] for r in rows if r["side"] == s) for s in SIDES}
    runs_sum = {s: statistics.median(r["runs_wall_sum_s"] for r in rows if r["side"] == s)
                for s in SIDES}  # fmt: skip
    n_runs = rows[0]["runs"]
    title = (f"{args.scenario}: {args.controllers} x seeds {args.seeds} ({n_runs} runs), "
             f"median ray / local = {median['ray'] / median['local']:.3f}")  # fmt: skip
    _figure(rows, args.out / "sweep_executors.png", title, args.jobs)
    summary = {
        "median_wall_s": median,
        "median_runs_wall_sum_s": runs_sum,
        "ratio_ray_over_local": median["ray"] / median["local"],
        "jobs": args.jobs,
        "same_results": identical,
        "load_1min": [
            min(r["load_1min_before"] for r in rows),
            max(r["load_1min_after"] for r in rows),
        ],  # fmt: skip
        **machine,
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(json.dumps(summary, indent=1))
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
