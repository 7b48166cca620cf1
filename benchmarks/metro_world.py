"""Benchmark: raw SUMO on the metropolitan network: wall time per simulated minute and memory.

Builds (or finds in the cache) a ``metro`` scenario, then runs it in raw libsumo in a child
process (libsumo holds one simulation per process), every meter dark (each light's links held
green), advanced one simulated minute at a time by ``simulationStep(t)`` (no per-step Python
calls). After every minute the child records the wall time the minute took, the vehicles
running and waiting to be inserted, the child's resident memory (psutil RSS, which holds SUMO's
network, routes and vehicles: libsumo runs inside the process) and its CPU time, and the load
average. At the end SUMO's own ``--statistic-output`` gives the vehicles loaded and inserted
and the teleports.

The estimate of an hour (``s_per_sim_hour``) is the wall time of the last ``--tail`` simulated
minutes scaled to 60 minutes: the network fills in its first minutes, and each minute costs more
than the one before until it has. ``cpu_share`` (child CPU time over wall time) says how much
of a core the run had on a shared machine.

Writes ``<out>/metro_world.csv`` (one row per simulated minute) and ``<out>/metro_world.json``
(the summary). Usage::

    python benchmarks/metro_world.py --scenario metro --minutes 10 --out results/metro_world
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
import xml.etree.ElementTree as ET
from pathlib import Path

FIELDS = (
    "minute",
    "wall_s",
    "vehicles",
    "pending",
    "rss_mib",
    "cpu_s",
    "load_1min",
)


def _child(scenario: Path, minutes: int, seed: int, stats_file: Path) -> int:
    """Run the scenario in raw libsumo; print one JSON line per simulated minute."""
    import libsumo
    import psutil
    import sumo

    from rampnet.networks import load_scenario

    proc = psutil.Process()
    scn = load_scenario(str(scenario))
    rss0 = proc.memory_info().rss
    t0 = time.perf_counter()
    libsumo.start(
        [
            os.path.join(sumo.SUMO_HOME, "bin", "sumo"),
            "-n",
            str(scn.sumo.net),
            "-r",
            ",".join(map(str, scn.sumo.routes)),
            "-a",
            ",".join(map(str, scn.sumo.additional)),
            "--step-length",
            f"{scn.sumo.step_length_s:g}",
            "--seed",
            str(seed),
            "--no-step-log",
            "true",
            "--no-warnings",
            "true",
            "--statistic-output",
            str(stats_file),
            "--duration-log.statistics",
            "true",
            *scn.sumo.extra_args,
        ]
    )
    for tls in {m.tls for m in scn.meters}:
        n = len(libsumo.trafficlight.getControlledLinks(tls))
        libsumo.trafficlight.setRedYellowGreenState(tls, "G" * n)
    start_s = time.perf_counter() - t0
    print(
        json.dumps(
            {
                "start_s": start_s,
                "rss_before_start_mib": rss0 / 2**20,
                "rss_after_start_mib": proc.memory_info().rss / 2**20,
                "meters": len(scn.meters),
                "stations": len(scn.stations),
            }
        ),
        flush=True,
    )
    for minute in range(1, minutes + 1):
        t = time.perf_counter()
        cpu = proc.cpu_times()
        libsumo.simulationStep(60.0 * minute)
        wall = time.perf_counter() - t
        cpu_after = proc.cpu_times()
        rss = proc.memory_info().rss
        row = {
            "minute": minute,
            "wall_s": round(wall, 3),
            "vehicles": libsumo.vehicle.getIDCount(),
            "pending": len(libsumo.simulation.getPendingVehicles()),
            "rss_mib": round(rss / 2**20, 1),
            "cpu_s": round((cpu_after.user + cpu_after.system) - (cpu.user + cpu.system), 3),
            "load_1min": round(os.getloadavg()[0], 2),
        }
        print(json.dumps(row), flush=True)
    libsumo.close()
    return 0


def _statistics(path: Path) -> dict[str, object]:
    """Vehicles loaded / inserted / running / waiting and teleports from SUMO's statistics."""
    if not path.is_file():
        return {}
    root = ET.parse(path).getroot()
    out: dict[str, object] = {}
    for tag in ("vehicles", "teleports", "vehicleTripStatistics"):
        el = root.find(tag)
        if el is not None:
            out[tag] = dict(el.attrib)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="metro", help="a metro spec (default: metro)")
    parser.add_argument("--minutes", type=int, default=10, help="simulated minutes (default 10)")
    parser.add_argument("--tail", type=int, default=5, help="minutes the hour is scaled from")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, required=True, help="folder for the CSV and JSON")
    parser.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--stats", type=Path, help=argparse.SUPPRESS)
    opts = parser.parse_args(argv)
    if opts.child is not None:
        return _child(opts.child, opts.minutes, opts.seed, opts.stats)
    if opts.minutes < 1 or not 1 <= opts.tail <= opts.minutes:
        parser.error("--minutes must be >= 1 and --tail between 1 and --minutes")

    from rampnet import networks

    opts.out.mkdir(parents=True, exist_ok=True)
    load_before = os.getloadavg()
    t = time.perf_counter()
    scenario = networks.resolve(opts.scenario)
    build_s = time.perf_counter() - t
    stats_file = opts.out / "metro_world_statistics.xml"
    t = time.perf_counter()
    lines: list[dict] = []
    with (
        subprocess.Popen(
            [
                sys.executable,
                __file__,
                "--child",
                str(scenario),
                "--minutes",
                str(opts.minutes),
                "--seed",
                str(opts.seed),
                "--out",
                str(opts.out),
                "--stats",
                str(stats_file),
            ],
            stdout=subprocess.PIPE,
            text=True,
        ) as child,
        (opts.out / "metro_world.csv").open("w", newline="") as fh,
    ):
        # Rows are written as the minutes come, so a run cut short keeps what it measured.
        writer = csv.DictWriter(fh, fieldnames=FIELDS)
        writer.writeheader()
        for line in child.stdout or ():
            if not line.startswith("{"):
                continue
            lines.append(json.loads(line))
            if "minute" in lines[-1]:
                writer.writerow({k: lines[-1].get(k) for k in FIELDS})
                fh.flush()
                print(f"minute {lines[-1]['minute']}: {lines[-1]['wall_s']} s", flush=True)
    total_s = time.perf_counter() - t
    if child.returncode != 0 or len(lines) < 2:
        print(f"the SUMO child exited with {child.returncode}", file=sys.stderr)
        return child.returncode or 1
    head, rows = lines[0], lines[1:]
    tail = rows[-opts.tail :]
    wall = sum(r["wall_s"] for r in rows)
    cpu = sum(r["cpu_s"] for r in rows)
    summary = {
        "scenario": opts.scenario,
        "scenario_file": str(scenario),
        "meters": head["meters"],
        "stations": head["stations"],
        "seed": opts.seed,
        "simulated_minutes": opts.minutes,
        "build_or_cache_s": round(build_s, 2),
        "sumo_start_s": round(head["start_s"], 2),
        "stepping_wall_s": round(wall, 2),
        "child_wall_s": round(total_s, 2),
        "stepping_cpu_s": round(cpu, 2),
        "cpu_share": round(cpu / wall, 3) if wall else None,
        "tail_minutes": opts.tail,
        "s_per_sim_hour": round(60.0 * sum(r["wall_s"] for r in tail) / len(tail), 1),
        "cpu_s_per_sim_hour": round(60.0 * sum(r["cpu_s"] for r in tail) / len(tail), 1),
        "vehicles_at_end": rows[-1]["vehicles"],
        "pending_at_end": rows[-1]["pending"],
        "rss_before_start_mib": round(head["rss_before_start_mib"], 1),
        "rss_after_start_mib": round(head["rss_after_start_mib"], 1),
        "peak_rss_mib": max(r["rss_mib"] for r in rows),
        "load_average_before": [round(x, 2) for x in load_before],
        "load_average_after": [round(x, 2) for x in os.getloadavg()],
        "sumo_statistics": _statistics(stats_file),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
    }
    (opts.out / "metro_world.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
