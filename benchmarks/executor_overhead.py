"""Benchmark: what the executors themselves cost, without SUMO (no simulation slot needed).

Each side runs the same batch through :func:`rampnet.compare.executors.open_executor` with ``jobs``
calls at once: ``--calls`` calls of a task that imports what a run imports
(``rampnet.control.episode``, i.e. libsumo, the laws, the coordinator's model layer) and then sleeps
``--sleep`` seconds (standing in for the simulation without using the CPU, so the figure is
the executor's own cost even on a machine busy with other runs). Timed per side, alternating,
``--repeat`` times: the whole ``open_executor`` block (for Ray: start-up of a local Ray of
``jobs`` CPUs and its shutdown included) and the first call's latency.

The ideal wall time of a batch is ``ceil(calls / jobs) * sleep``; what a side takes beyond it
is its overhead: the pool spawns ``jobs`` workers once per batch and reuses them, Ray starts a
fresh worker process per call (``max_calls=1``), which imports everything again.

Written into ``--out``: ``executor_overhead.csv`` (one row per side and repeat),
``executor_overhead.json`` (medians, overhead per call, machine, load)::

    python benchmarks/executor_overhead.py --calls 12 --sleep 2 --jobs 2 --repeat 3 \\
        --out results/bench_executor_overhead
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

SIDES = ("local", "ray")


def imported_and_slept(seconds: float, started: float, folder: Path) -> tuple[float, float]:
    """Import what a run imports, sleep; (import time, time from ``started`` to this call's
    start) in s."""
    t0 = time.time()
    import rampnet.control.episode  # noqa: F401 - the import is the point

    imported = time.time() - t0
    time.sleep(seconds)
    return imported, t0 - started


def one_side(side: str, calls: int, sleep_s: float, jobs: int) -> dict:
    from rampnet.compare.executors import ExecutorSpec, Task, open_executor

    folder = Path(os.environ.get("TMPDIR", "/tmp")) / "rampnet-executor-overhead"
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    with open_executor(ExecutorSpec(side), jobs=jobs) as executor:
        ready = time.perf_counter() - t0
        started = time.time()
        tasks = [Task((sleep_s, started), folder / str(i)) for i in range(calls)]
        results = [f.value for f in executor.run(imported_and_slept, tasks)]
        batch = time.perf_counter() - t0 - ready
    wall = time.perf_counter() - t0
    ideal = math.ceil(calls / jobs) * sleep_s
    return {
        "side": side,
        "wall_s": wall,
        "ready_s": ready,
        "batch_s": batch,
        "ideal_batch_s": ideal,
        "overhead_per_call_s": (batch - ideal) / math.ceil(calls / jobs),
        "first_call_start_s": min(r[1] for r in results),
        "import_s_median": statistics.median(r[0] for r in results),
        "load_1min_before": load0,
        "load_1min_after": os.getloadavg()[0],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--calls", type=int, default=12)
    parser.add_argument("--sleep", type=float, default=2.0, help="each call's stand-in (s)")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path("results/bench_executor_overhead"))
    args = parser.parse_args()
    for name in ("calls", "jobs", "repeat"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    if not args.sleep >= 0:
        parser.error(f"--sleep must be >= 0 s, got {args.sleep}")
    os.environ.pop("RAY_ADDRESS", None)  # a local Ray, always
    import ray

    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    total = args.repeat * len(SIDES)
    for index in range(args.repeat):
        for side in SIDES if index % 2 == 0 else tuple(reversed(SIDES)):
            rows.append({"repeat": index, **one_side(side, args.calls, args.sleep, args.jobs)})
            print(f"[{len(rows)}/{total}] {json.dumps(rows[-1])}", flush=True)
    with (args.out / "executor_overhead.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)

    def median(side: str, key: str) -> float:
        return statistics.median(r[key] for r in rows if r["side"] == side)

    keys = ("wall_s", "ready_s", "batch_s", "overhead_per_call_s", "first_call_start_s",
            "import_s_median")  # fmt: skip
    summary = {
        "median": {s: {k: median(s, k) for k in keys} for s in SIDES},
        "ratio_wall_ray_over_local": median("ray", "wall_s") / median("local", "wall_s"),
        "calls": args.calls, "sleep_s": args.sleep, "jobs": args.jobs,
        "load_1min": [min(r["load_1min_before"] for r in rows),
                      max(r["load_1min_after"] for r in rows)],
        "platform": platform.platform(), "python": platform.python_version(),
        "cpus": os.cpu_count(), "ray": ray.__version__, "date": time.strftime("%Y-%m-%d %H:%M"),
        "command": " ".join(sys.argv),
    }  # fmt: skip
    (args.out / "executor_overhead.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
