"""Run a built metro scenario in raw libsumo with its meters dark; print what crossed, as JSON.

Run as a script (in its own process: libsumo allows one simulation per process)::

    python metro_probe.py SCENARIO_TOML --end S [--seed N]

Every light is held green. Reported: the distinct vehicles seen on each connector edge
(``C_*``), the vehicles that arrived, those of them whose flow left one freeway for another
(flow ids ``<origin>__<destination edge>`` name both), the vehicles running and waiting to be
inserted at the end, the teleports, and each station's mean occupancy (%) over its last
complete interval.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from sumo_probe import start_sumo  # beside this script: its directory is on sys.path

_FREEWAY = re.compile(r"(?:R_|O_|C_)?([EWNS]B[0-9]+)")


def freeway_of(name: str) -> str:
    """The freeway an origin or destination id names (``R_EB1_3`` / ``O_SB2_4`` / ``EB1_17``)."""
    match = _FREEWAY.match(name)
    if match is None:
        raise ValueError(f"no freeway in {name!r}")
    return match.group(1)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("scenario", type=Path)
    parser.add_argument("--end", type=int, required=True, help="simulated seconds")
    parser.add_argument("--seed", type=int, default=42)
    opts = parser.parse_args(argv)

    import libsumo

    sc = start_sumo(opts.scenario, opts.seed)
    try:
        for tls in libsumo.trafficlight.getIDList():
            n = len(libsumo.trafficlight.getControlledLinks(tls))
            libsumo.trafficlight.setRedYellowGreenState(tls, "G" * n)
        connectors = [e for e in libsumo.edge.getIDList() if e.startswith("C_")]
        seen: dict[str, set[str]] = {c: set() for c in connectors}
        arrived = crossed = teleports = 0
        for _ in range(opts.end):
            libsumo.simulationStep()
            for c in connectors:
                seen[c].update(libsumo.edge.getLastStepVehicleIDs(c))
            teleports += libsumo.simulation.getStartingTeleportNumber()
            for vid in libsumo.simulation.getArrivedIDList():
                arrived += 1
                origin, _, dest = vid.rsplit(".", 1)[0].partition("__")
                crossed += freeway_of(origin) != freeway_of(dest)
        interval = sc["control"]["interval_s"]
        occupancy = {}
        if opts.end >= interval:
            for st in sc["stations"]:
                occ = [libsumo.inductionloop.getLastIntervalOccupancy(x) for x in st["loops"]]
                occupancy[st["id"]] = sum(occ) / len(occ)
        out = {
            "connector_vehicles": {c: len(s) for c, s in seen.items()},
            "arrived": arrived,
            "arrived_across": crossed,
            "vehicles": libsumo.vehicle.getIDCount(),
            "pending": len(libsumo.simulation.getPendingVehicles()),
            "teleports": teleports,
            "occupancy": occupancy,
        }
    finally:
        libsumo.close()
    json.dump(out, sys.stdout)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
