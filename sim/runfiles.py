"""Per-run SUMO input files the world writes beside a scenario's own.

* Every loop must aggregate over exactly one control interval, so that SUMO's own
  ``getLastInterval*`` values are the interval's (see :mod:`rampnet.sim.loop_reading`). A user's
  additional file whose loops use another period is copied with that period changed.
* SUMO's outputs never land in the user's network folder: in the copy of each additional file,
  every element with a ``file`` attribute writes into the run's output folder (``NUL`` when the
  run keeps no SUMO output), so parallel runs cannot overwrite each other.
* The stations' loops write into ``e1_stations.xml`` in the run's output folder (SUMO's own E1
  aggregates, to check the world's readings against), the meters' queue and passage loops
  into ``e1_queues.xml``.
* One stop-line loop per metered lane counts the vehicles each meter serves.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from rampnet.common.scenario import Scenario
from rampnet.networks.check import NetworkIndex

__all__ = ["QUEUE_E1_FILE", "STATION_E1_FILE", "meter_loop_ids", "write_run_files"]

#: File (in the run's output folder) of SUMO's E1 output for the stations' loops.
STATION_E1_FILE = "e1_stations.xml"
#: File (in the run's output folder) of SUMO's E1 output for the meters' queue and passage loops.
QUEUE_E1_FILE = "e1_queues.xml"


def meter_loop_ids(meter_index: int, lanes: tuple[str, ...]) -> list[str]:
    """Ids of the stop-line loops the world adds for meter number ``meter_index``."""
    return [f"rampnet.meter{meter_index}.{j}" for j in range(len(lanes))]


def write_run_files(
    scenario: Scenario, index: NetworkIndex, workdir: Path, output_dir: Path | None = None
) -> list[Path]:
    """Write the run's additional files into ``workdir``.

    Parameters
    ----------
    scenario : Scenario
    index : NetworkIndex
    workdir : Path
        Folder for the run's input files.
    output_dir : Path, optional
        Folder for SUMO's outputs (detector files); None writes none (``NUL``).

    Returns
    -------
    list of Path
        The additional files to pass to SUMO, in order (copies of the scenario's, then the
        rampnet loops).
    """
    interval = scenario.control.interval_s
    station_loops = {loop for station in scenario.stations for loop in station.loops}
    queue_loops = {loop for meter in scenario.meters for loop in meter.queue_loops or ()}
    files: list[Path] = []
    for i, path in enumerate(scenario.sumo.additional):
        tree = ET.parse(path)
        for el in tree.getroot().iter():
            if el.tag in ("inductionLoop", "e1Detector"):
                el.attrib.pop("freq", None)
                el.set("period", f"{interval:g}")
            if "file" not in el.attrib:
                continue
            if output_dir is None:
                el.set("file", "NUL")
            elif el.get("id") in station_loops and el.tag in ("inductionLoop", "e1Detector"):
                el.set("file", str(output_dir / STATION_E1_FILE))
            elif el.get("id") in queue_loops and el.tag in ("inductionLoop", "e1Detector"):
                el.set("file", str(output_dir / QUEUE_E1_FILE))
            else:
                name = Path(el.get("file", "")).name or "output.xml"
                el.set("file", str(output_dir / f"{i:02d}-{name}"))
        patched = workdir / f"{i:02d}-{path.name}"
        tree.write(patched, encoding="utf-8", xml_declaration=True)
        files.append(patched)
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
