"""Soak: one long distributed run, watched from outside; memory, latency and file sizes per
simulated hour, and proof that no step lost its applied rate.

The run is the command a user types, ``rampnet launch --scenario S --controller C --seed K
--out OUT/run``, as a subprocess. Every ``--every`` seconds of wall time the sampler reads each
rampnet process's resident memory from ``/proc`` (launcher, bridge with SUMO in it, coordinator,
every agent), the bridge's progress from its ``steps.jsonl`` (simulated time, vehicles on the
network and waiting to enter) and the sizes of the logs and data files, and appends a row per
process to ``soak_samples.csv`` (flushed, so a killed soak keeps what it saw). After the run:

- ``soak_memory.csv``: per process the largest RSS in each period and its growth after period 1;
- ``soak_latency.csv``: per period the plan latency p50/p99/max, the solve time p50/p99, sources;
- ``soak_sizes.csv``: per period the sizes of ``steps.jsonl``, the logs, the coordinator's data;
- ``soak_run.json`` (exit code, wall time, load at the start; ``--analyse-only`` redoes the
  rest from the files of a finished soak);
- ``soak.json`` (all of it, the accounting of every step, the targets and the machine),
  ``soak.md`` (tables) and ``soak.png`` (memory, vehicles and latency against simulated time).

The case study of issue 18 (about 45 min here)::

    python benchmarks/soak.py --scenario glendale:day \\
        --controller sindyc-mpc:networks/models/glendale_sindyc.json --out results/soak_day

Exit status 0 when the run completed, 2 when it did not; with ``--check`` also 1 when a target
is missed (:mod:`soak_analysis`).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402
from tqdm import tqdm  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from soak_analysis import (  # noqa: E402
    account_steps,
    latency_per_period,
    memory_per_period,
    rss_against_vehicles,
    sizes_per_period,
    targets,
)
from soak_sampler import BridgeProgress, folder_bytes, process_tree_memory  # noqa: E402

from rampnet.networks import load_scenario  # noqa: E402

#: Watched file groups: column -> (folder under the run, glob).
WATCHED = {
    "bytes_steps": ("bridge", "steps.jsonl"),
    "bytes_logs": ("logs", "*.log"),
    "bytes_coordinator_data": ("coordinator", "**/*"),
    "bytes_sumo_outputs": ("bridge/sumo", "**/*"),
}
SAMPLE_COLUMNS = ["wall_s", "sim_t_s", "records", "vehicles", "load_1min", "pid", "role",
                  "rss_mib", "hwm_mib", *WATCHED]  # fmt: skip


def _launch_command(args: argparse.Namespace, run: Path) -> list[str]:
    cmd = [sys.executable, "-m", "rampnet.cli", "launch", "--scenario", args.scenario,
           "--controller", args.controller, "--seed", str(args.seed), "--out", str(run),
           "--no-progress"]  # fmt: skip
    if args.duration is not None:
        cmd += ["--duration", repr(args.duration)]
    if args.burn_in is not None:
        cmd += ["--burn-in", repr(args.burn_in)]
    return cmd + list(args.launch_arg)


def watch(args: argparse.Namespace, out: Path, total_records: int) -> tuple[int, float]:
    """Run the launch and sample it until it exits; its exit code and wall time (s)."""
    run = out / "run"
    progress = BridgeProgress(run / "bridge" / "steps.jsonl")
    roles: dict[int, str] = {}
    t0 = time.perf_counter()
    with (
        (out / "launch.log").open("w") as log,
        (out / "soak_samples.csv").open("w", newline="") as fh,
    ):
        writer = csv.DictWriter(fh, fieldnames=SAMPLE_COLUMNS)
        writer.writeheader()
        proc = subprocess.Popen(_launch_command(args, run), stdout=log, stderr=subprocess.STDOUT)
        bar = tqdm(total=total_records, desc="bridge steps", unit="step", disable=args.quiet)
        while True:
            done = proc.poll() is not None
            progress.poll()
            bar.update(progress.records - bar.n)
            last = progress.last or {}
            common = {
                "wall_s": round(time.perf_counter() - t0, 3),
                "sim_t_s": last.get("t_end_s", 0.0),
                "records": progress.records,
                "vehicles": (last["running_veh"] + last["waiting_veh"]) if last else None,
                "load_1min": os.getloadavg()[0],
                **{c: folder_bytes(run / d, g) for c, (d, g) in WATCHED.items()},
            }
            for mem in process_tree_memory(proc.pid, roles):
                writer.writerow({**common, "pid": mem.pid, "role": mem.role,
                                 "rss_mib": round(mem.rss_mib, 2),
                                 "hwm_mib": round(mem.hwm_mib, 2)})  # fmt: skip
            fh.flush()
            if done:
                break
            time.sleep(args.every)
        bar.close()
    return proc.returncode, time.perf_counter() - t0


def _plot(samples: pd.DataFrame, latency: pd.DataFrame, period_s: float, path: Path) -> None:
    fig, (ax_mem, ax_veh, ax_lat) = plt.subplots(3, 1, figsize=(9, 10), sharex=True)
    hours = samples["sim_t_s"] / 3600.0
    for role, rows in samples.assign(h=hours).groupby("role"):
        style = "-" if role in ("bridge", "coordinator", "launcher") else ":"
        ax_mem.plot(rows["h"], rows["rss_mib"], style, label=role, lw=1)
    ax_mem.set_ylabel("resident memory (MiB)")
    ax_mem.legend(fontsize=7, ncol=2)
    ax_mem.set_yscale("log")
    one = samples.drop_duplicates("wall_s").assign(h=hours)
    ax_veh.plot(one["h"], one["vehicles"], color="k")
    ax_veh.set_ylabel("vehicles held by SUMO\n(running + waiting, veh)")
    mid = (latency.index.to_numpy() - 0.5) * period_s / 3600.0
    ax_lat.plot(mid, latency["latency_p50_s"] * 1000, "o-", label="p50")
    ax_lat.plot(mid, latency["latency_p99_s"] * 1000, "s-", label="p99")
    ax_lat.set_ylabel("plan latency per period (ms)")
    ax_lat.set_xlabel("simulated time (h)")
    ax_lat.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _markdown(doc: dict, memory: pd.DataFrame, latency: pd.DataFrame, sizes: pd.DataFrame) -> str:
    t = doc["targets"]
    lines = [
        f"# Soak: {doc['scenario']}, {doc['controller']}, seed {doc['seed']}",
        "",
        f"- run: exit {doc['exit_code']}, {doc['wall_s']:.0f} s wall, "
        f"{doc['accounting']['steps_recorded']}/{doc['accounting']['steps_planned']} steps, "
        f"load {doc['load_1min']['start']:.1f} at the start, "
        f"{doc['load_1min']['end']:.1f} at the end",
        f"- memory growth after the first period: worst {t['memory']['worst_role']} "
        f"{t['memory']['worst_growth_pct']:+.1f} % (limit {t['memory']['limit_pct']:.0f} %): "
        f"{'met' if t['memory']['met'] else 'missed: ' + ', '.join(t['memory']['over_limit'])}",
        f"- bridge RSS against vehicles held: {doc['bridge_vs_vehicles']['kib_per_vehicle']:.1f} "
        f"KiB/veh, r = {doc['bridge_vs_vehicles']['r']:.3f}; growth after the first period "
        f"that the line leaves: {doc['bridge_vs_vehicles']['residual_growth_pct']:+.1f} %",
        f"- p99 latency, largest over smallest period: {t['latency_p99']['ratio']:.2f} (limit "
        f"{t['latency_p99']['limit_ratio']:.0f}): {'met' if t['latency_p99']['met'] else 'missed'}",
        f"- nothing lost: {t['nothing_lost']['problems']} problems, "
        f"{t['nothing_lost']['steps_without_rate']} meter-steps without an applied rate: "
        f"{'met' if t['nothing_lost']['met'] else 'missed'}",
        "",
        "## Peak resident memory per period (MiB)",
        "",
        memory.round(2).to_markdown(),
        "",
        "## Latency per period",
        "",
        latency.round(4).to_markdown(),
        "",
        "## File sizes at the end of each period (MiB)",
        "",
        sizes.round(3).to_markdown(),
    ]
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", required=True)
    parser.add_argument("--controller", required=True)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--duration", type=float, help="analysis window (s)")
    parser.add_argument("--burn-in", type=float, help="burn-in (s)")
    parser.add_argument("--period", type=float, default=3600.0, help="reporting period (sim s)")
    parser.add_argument("--every", type=float, default=5.0, help="sampling interval (wall s)")
    parser.add_argument("--launch-arg", action="append", default=[],
                        help="an extra argument for rampnet launch (repeatable)")  # fmt: skip
    parser.add_argument("--analyse-only", action="store_true",
                        help="no run: analyse the soak already in --out")  # fmt: skip
    parser.add_argument("--check", action="store_true", help="exit 1 when a target is missed")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    changes = {k: v for k, v in (("duration_s", args.duration), ("burn_in_s", args.burn_in))
               if v is not None}  # fmt: skip
    if changes:
        scenario = scenario.with_control(**changes)
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.analyse_only:
        if (args.out / "run").exists():
            parser.error(f"{args.out / 'run'} exists (a soak is there): use --analyse-only or "
                         "another --out")  # fmt: skip
        load_start = os.getloadavg()[0]
        code, wall = watch(args, args.out, scenario.control.steps + 1)
        (args.out / "soak_run.json").write_text(json.dumps(
            {"exit_code": code, "wall_s": wall, "load_start": load_start,
             "load_end": os.getloadavg()[0]}) + "\n")  # fmt: skip
    before = json.loads((args.out / "soak_run.json").read_text())
    code, wall = before["exit_code"], before["wall_s"]
    run = args.out / "run"
    samples = pd.read_csv(args.out / "soak_samples.csv")
    memory = memory_per_period(samples, args.period)
    latency = latency_per_period(run, scenario, args.period)
    sizes = sizes_per_period(samples, args.period, list(WATCHED))
    accounting = account_steps(run, scenario)
    verdict = targets(memory, latency, accounting)
    doc = {
        "scenario": scenario.name, "controller": args.controller, "seed": args.seed,
        "period_s": args.period, "exit_code": code, "wall_s": wall,
        "load_1min": {"start": before["load_start"], "end": before.get("load_end", float("nan"))},
        "machine": {"platform": platform.platform(), "python": platform.python_version(),
                    "cpus": os.cpu_count()},
        "targets": verdict, "accounting": accounting,
        "bridge_vs_vehicles": rss_against_vehicles(samples, args.period),
        "final_sizes_mib": {d: folder_bytes(run / d) / 2**20
                            for d in ("bridge", "coordinator", "logs", "agents", "trajectories")},
    }  # fmt: skip
    memory.to_csv(args.out / "soak_memory.csv")
    latency.to_csv(args.out / "soak_latency.csv")
    sizes.to_csv(args.out / "soak_sizes.csv")
    (args.out / "soak.json").write_text(json.dumps(doc, indent=1, default=str) + "\n")
    (args.out / "soak.md").write_text(_markdown(doc, memory, latency, sizes))
    _plot(samples, latency, args.period, args.out / "soak.png")
    print((args.out / "soak.md").read_text())
    if code != 0:
        return 2
    met = all(v["met"] for v in verdict.values())
    return 1 if args.check and not met else 0


if __name__ == "__main__":
    raise SystemExit(main())
