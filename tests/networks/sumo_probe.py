"""Run a built scenario in raw libsumo and print what its stations and meters saw, as JSON.

Run as a script (in its own process: libsumo allows one simulation per process)::

    python sumo_probe.py SCENARIO_TOML --mode dark|fixed [--rate VEH_H] [--seed N] [--end S]

``dark`` holds every signal green; ``fixed`` runs every meter at ``--rate`` veh/h (one green of
``green_s`` per cycle of 3600/rate s on the ramp links, all other links green).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tomllib
from pathlib import Path


def start_sumo(scenario: Path, seed: int) -> dict:
    """Start libsumo on a built scenario's files (no step log, no warnings); its parsed TOML."""
    import libsumo
    import sumo

    base = scenario.parent
    sc = tomllib.loads(scenario.read_text())
    files = sc["sumo"]
    libsumo.start(
        [
            os.path.join(sumo.SUMO_HOME, "bin", "sumo"),
            "-n",
            str(base / files["net"]),
            "-r",
            ",".join(str(base / f) for f in files["routes"]),
            "-a",
            ",".join(str(base / f) for f in files["additional"]),
            "--step-length",
            str(files["step_length_s"]),
            "--seed",
            str(seed),
            "--no-step-log",
            "true",
            "--no-warnings",
            "true",
            *files["extra_args"],
        ]
    )
    return sc


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("scenario", type=Path)
    parser.add_argument("--mode", choices=("dark", "fixed"), default="dark")
    parser.add_argument("--rate", type=float, default=600.0)
    parser.add_argument("--seed", type=int, default=42)
    parser.add_argument("--end", type=int, default=0, help="simulated seconds (0: whole run)")
    opts = parser.parse_args(argv)

    import libsumo

    sc = start_sumo(opts.scenario, opts.seed)
    ctl = sc["control"]
    end = opts.end or ctl["burn_in_s"] + ctl["duration_s"]
    try:
        ramp_links = {}
        for meter in sc["meters"]:
            links = libsumo.trafficlight.getControlledLinks(meter["tls"])
            idx = [i for i, group in enumerate(links) if group and group[0][0] in meter["lanes"]]
            ramp_links[meter["tls"]] = (len(links), idx)
            libsumo.trafficlight.setRedYellowGreenState(meter["tls"], "G" * len(links))
        cycle = 3600.0 / opts.rate
        inside = {m["id"]: set() for m in sc["meters"]}
        passed = {m["id"]: 0 for m in sc["meters"]}
        out = {
            "t": [],
            "vehicles": [],
            "occupancy": {s["id"]: [] for s in sc["stations"]},
            "flow": {s["id"]: [] for s in sc["stations"]},
            "departed": 0,
        }
        for step in range(end):
            if opts.mode == "fixed":
                green = (step % cycle) < ctl["green_s"]
                for tls, (n, idx) in ramp_links.items():
                    state = ["G"] * n
                    for i in idx:
                        state[i] = "G" if green else "r"
                    libsumo.trafficlight.setRedYellowGreenState(tls, "".join(state))
            libsumo.simulationStep()
            out["departed"] += libsumo.simulation.getDepartedNumber()
            arrived = set(libsumo.simulation.getArrivedIDList())
            for meter in sc["meters"]:
                now = set()
                for lane in meter["lanes"]:
                    now.update(libsumo.lane.getLastStepVehicleIDs(lane))
                if step >= ctl["burn_in_s"]:
                    passed[meter["id"]] += len(inside[meter["id"]] - now - arrived)
                inside[meter["id"]] = now
            if (step + 1) % ctl["interval_s"] == 0:
                out["t"].append(step + 1)
                out["vehicles"].append(libsumo.vehicle.getIDCount())
                for st in sc["stations"]:
                    occ = [libsumo.inductionloop.getLastIntervalOccupancy(x) for x in st["loops"]]
                    cnt = [
                        libsumo.inductionloop.getLastIntervalVehicleNumber(x) for x in st["loops"]
                    ]
                    out["occupancy"][st["id"]].append(sum(occ) / len(occ))
                    out["flow"][st["id"]].append(sum(cnt) * 3600.0 / ctl["interval_s"])
        span = max(end - ctl["burn_in_s"], 1)
        out["discharge_veh_h"] = {k: v * 3600.0 / span for k, v in passed.items()}
        out["backlog"] = libsumo.simulation.getMinExpectedNumber() - libsumo.vehicle.getIDCount()
    finally:
        libsumo.close()
    json.dump(out, sys.stdout)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
