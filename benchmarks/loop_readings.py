"""The world's loop readings against SUMO's own E1 output, and TraCI's interval values beside them.

Runs one scenario with every meter open (no red) through the world, with the stations' loops
writing SUMO's E1 file into ``--out``, and compares per loop and interval

* occupancy (%): the world's reading (:mod:`rampnet.sim.loop_reading`) and TraCI's
  ``getLastIntervalOccupancy`` (the reading rampnet used before) against the file's;
* vehicle count and mean speed: the world's against the file's ``nVehContrib`` and ``speed``.

Writes ``loop_readings.csv`` (one row per loop and interval) and the agreement to
``loop_readings.txt`` (and the terminal)::

    python benchmarks/loop_readings.py --scenario glendale --seed 1 --out results/loops_glendale
"""

from __future__ import annotations

import argparse
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="single:jam")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    from rampnet.networks import load_scenario
    from rampnet.sim.runfiles import STATION_E1_FILE
    from rampnet.sim.world import World

    scenario = load_scenario(args.scenario)
    loops = [d for s in scenario.stations for d in s.loops]
    rows = []
    started = time.perf_counter()
    with World(scenario, output_dir=args.out) as world:
        m = world.reset(seed=args.seed)
        loop_api = world._backend.api.inductionloop  # TraCI's own interval value, beside ours
        while True:
            r = world.last_loop_readings
            for j, loop in enumerate(loops):
                rows.append(
                    {
                        "loop": loop,
                        "t_end_s": m.t_end_s,
                        "occupancy_pct": r.occupancy_pct[j],
                        "traci_interval_occupancy_pct": loop_api.getLastIntervalOccupancy(loop),
                        "count_veh": r.count_veh[j],
                        "speed_m_s": r.speed_m_s[j],
                    }
                )
            if world.done:
                break
            m = world.step([scenario.control.r_max_veh_h] * world.n_meters)
    wall = time.perf_counter() - started
    file_rows = [
        {
            "loop": el.get("id"),
            "t_end_s": float(el.get("end")),
            "file_occupancy_pct": float(el.get("occupancy")),
            "file_count_veh": float(el.get("nVehContrib")),
            "file_speed_m_s": float(el.get("speed")),
        }
        for el in ET.parse(args.out / STATION_E1_FILE).getroot().iter("interval")
    ]
    table = pd.DataFrame(rows).merge(pd.DataFrame(file_rows), on=["loop", "t_end_s"])
    table.to_csv(args.out / "loop_readings.csv", index=False)
    ours = (table["occupancy_pct"] - table["file_occupancy_pct"]).abs()
    traci = (table["traci_interval_occupancy_pct"] - table["file_occupancy_pct"]).abs()
    congested = table["file_occupancy_pct"] > 25.0
    passed = table["file_count_veh"] > 0
    speed = (table["speed_m_s"] - table["file_speed_m_s"]).abs()[passed]
    counts_equal = 100 * (table["count_veh"] == table["file_count_veh"]).mean()
    lines = [
        f"{args.scenario} seed {args.seed}: {len(table)} loop-intervals, "
        f"{int(congested.sum())} with file occupancy > 25 %, wall {wall:.0f} s",
        f"occupancy, world vs file: max |d| {ours.max():.4f}, mean {ours.mean():.4f} points",
        f"occupancy, TraCI interval value vs file: max |d| {traci.max():.2f}, mean "
        f"{traci.mean():.2f}, mean where congested {traci[congested].mean():.2f}, share > 10 "
        f"points {100 * (traci > 10).mean():.1f} %",
        f"counts equal in {counts_equal:.1f} % of loop-intervals; speed max |d| "
        f"{speed.max():.4f} m/s",
    ]
    worst = table.loc[traci.idxmax()]
    lines.append(
        f"worst TraCI interval: {worst['loop']} ending {worst['t_end_s']:g} s: file "
        f"{worst['file_occupancy_pct']:.1f} %, TraCI {worst['traci_interval_occupancy_pct']:.1f} "
        f"%, world {worst['occupancy_pct']:.1f} %"
    )
    (args.out / "loop_readings.txt").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0 if ours.max() < 0.1 and np.all(table["count_veh"] == table["file_count_veh"]) else 1


if __name__ == "__main__":
    raise SystemExit(main())
