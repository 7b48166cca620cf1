"""Per-run SUMO input files the world writes beside a scenario's own.

* Station loops must aggregate over exactly one control interval, so that SUMO's own
  ``getLastInterval*`` values are the interval means. A user's additional file whose station
  loops use another period is copied with that period changed (ids and all else unchanged).
* One stop-line loop per metered lane counts the vehicles each meter serves.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from sim.network_check import NetworkIndex
from sim.scenario import Scenario

__all__ = ["meter_loop_ids", "write_run_files"]


def meter_loop_ids(meter_index: int, lanes: tuple[str, ...]) -> list[str]:
    """Ids of the stop-line loops the world adds for meter number ``meter_index``."""
    return [f"rampnet.meter{meter_index}.{j}" for j in range(len(lanes))]


def write_run_files(scenario: Scenario, index: NetworkIndex, workdir: Path) -> list[Path]:
    """Write the run's additional files into ``workdir``.

    Returns
    -------
    list of Path
        The additional files to pass to SUMO, in order (the scenario's, possibly patched, then
        the meter loops).
    """
    interval = scenario.control.interval_s
    wrong_period = {
        lid
        for lid, loop in index.loops.items()
        if loop.period_s is None or loop.period_s != interval
    }
    files: list[Path] = []
    for i, path in enumerate(scenario.sumo.additional):
        tree = ET.parse(path)
        changed = False
        for tag in ("inductionLoop", "e1Detector"):
            for el in tree.getroot().iter(tag):
                if el.get("id") in wrong_period:
                    el.attrib.pop("freq", None)
                    el.set("period", f"{interval:g}")
                    el.set("file", el.get("file", "NUL"))
                    changed = True
        if changed:
            patched = workdir / f"{i:02d}-{path.name}"
            tree.write(patched, encoding="utf-8", xml_declaration=True)
            files.append(patched)
        else:
            files.append(path)
    root = ET.Element("additional")
    for m, links in enumerate(index.meters):
        for lid, lane in zip(meter_loop_ids(m, links.ramp_lanes), links.ramp_lanes, strict=True):
            pos = max(index.lane_lengths_m[lane] - 0.5, 0.0)
            ET.SubElement(
                root,
                "inductionLoop",
                id=lid,
                lane=lane,
                pos=f"{pos:.2f}",
                period=f"{interval:g}",
                file="NUL",
            )
    meter_file = workdir / "rampnet.meters.add.xml"
    ET.ElementTree(root).write(meter_file, encoding="utf-8", xml_declaration=True)
    files.append(meter_file)
    return files
