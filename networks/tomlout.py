"""Write the ``scenario.toml`` file that :mod:`sim` parses (laid out by tomlkit)."""

from __future__ import annotations

from collections.abc import Iterable

import tomlkit
from tomlkit.items import AoT, Table

from .model import Design

__all__ = ["SCENARIO_FILE", "array_of_tables", "scenario_toml", "toml_table"]

#: File name of the scenario description inside a built network directory.
SCENARIO_FILE = "scenario.toml"


def toml_table(items: Iterable[tuple[str, object]]) -> Table:
    """A TOML table of ``(key, value)`` pairs, in order.

    Parameters
    ----------
    items : iterable of (str, object)
        Keys and values: str, bool, int, float or lists of those.

    Returns
    -------
    tomlkit.items.Table
        To add to a document (``doc.add(name, table)``) or to an :func:`array_of_tables`.
    """
    table = tomlkit.table()
    for key, value in items:
        table.add(key, value)
    return table


def array_of_tables(tables: Iterable[Table]) -> AoT:
    """An array of tables (``[[name]]`` sections) holding ``tables``."""
    array = tomlkit.aot()
    for table in tables:
        array.append(table)
    return array


def scenario_toml(design: Design) -> str:
    """The scenario file; every path in it is relative to the file itself."""
    stem, ctl = design.stem, design.control
    doc = tomlkit.document()
    doc.add("name", design.name)
    doc.add("description", design.description)
    doc.add(tomlkit.nl())
    doc.add("sumo", toml_table([
        ("net", f"{stem}.net.xml"),
        ("routes", [f"{stem}.rou.xml"]),
        ("additional", [f"{stem}.det.add.xml"]),
        ("step_length_s", 1.0),
        ("extra_args", list(design.extra_args)),
    ]))  # fmt: skip
    doc.add("control", toml_table([
        ("interval_s", ctl.interval_s),
        ("burn_in_s", ctl.burn_in_s),
        ("burn_in", ctl.burn_in),
        ("duration_s", ctl.duration_s),
        ("r_min_veh_h", ctl.r_min_veh_h),
        ("r_max_veh_h", ctl.r_max_veh_h),
        ("green_s", ctl.green_s),
        ("target_occupancy_pct", ctl.target_occupancy_pct),
        *([] if ctl.activation == "always" else [
            ("activation", ctl.activation),
            ("activation_on", ctl.activation_on),
            ("activation_off", ctl.activation_off),
        ]),
    ]))  # fmt: skip
    if design.stations:
        doc.add("stations", array_of_tables(
            toml_table([("id", s.id), ("loops", list(s.loops))]) for s in design.stations
        ))  # fmt: skip
    if design.meters:
        doc.add("meters", array_of_tables(
            toml_table([
                ("id", m.id),
                ("tls", m.tls),
                ("lanes", list(m.lanes)),
                ("queue_edges", list(m.queue_edges)),
                ("station", m.station),
                *([] if not m.activation_stations else [
                    ("activation_stations", list(m.activation_stations)),
                ]),
                ("queue_limit_veh", m.queue_limit_veh),
                *([] if m.queue_detector is None else [("queue_detector", m.queue_detector)]),
                *([] if m.passage_detector is None else [("passage_detector", m.passage_detector)]),
            ])
            for m in design.meters
        ))  # fmt: skip
    return tomlkit.dumps(doc)
