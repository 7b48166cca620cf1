"""Write the ``scenario.toml`` file that :mod:`sim` parses."""

from __future__ import annotations

import json
from collections.abc import Sequence

from .model import Design

#: File name of the scenario description inside a built network directory.
SCENARIO_FILE = "scenario.toml"


def toml_value(value: object) -> str:
    """A TOML literal for a str, bool, int, float or sequence of those."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        # A JSON string of ASCII characters is a valid TOML basic string.
        return json.dumps(value, ensure_ascii=True)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, Sequence):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {value!r}")


def _table(header: str, items: Sequence[tuple[str, object]]) -> list[str]:
    return [header, *(f"{key} = {toml_value(val)}" for key, val in items), ""]


def scenario_toml(design: Design) -> str:
    """The scenario file; every path in it is relative to the file itself."""
    stem, ctl = design.stem, design.control
    lines = [
        f"name = {toml_value(design.name)}",
        f"description = {toml_value(design.description)}",
        "",
    ]
    lines += _table(
        "[sumo]",
        [
            ("net", f"{stem}.net.xml"),
            ("routes", [f"{stem}.rou.xml"]),
            ("additional", [f"{stem}.det.add.xml"]),
            ("step_length_s", 1.0),
            ("extra_args", list(design.extra_args)),
        ],
    )
    lines += _table(
        "[control]",
        [
            ("interval_s", ctl.interval_s),
            ("burn_in_s", ctl.burn_in_s),
            ("duration_s", ctl.duration_s),
            ("r_min_veh_h", ctl.r_min_veh_h),
            ("r_max_veh_h", ctl.r_max_veh_h),
            ("green_s", ctl.green_s),
            ("target_occupancy_pct", ctl.target_occupancy_pct),
        ],
    )
    for station in design.stations:
        lines += _table("[[stations]]", [("id", station.id), ("loops", list(station.loops))])
    for meter in design.meters:
        lines += _table(
            "[[meters]]",
            [
                ("id", meter.id),
                ("tls", meter.tls),
                ("lanes", list(meter.lanes)),
                ("queue_edges", list(meter.queue_edges)),
                ("station", meter.station),
                ("queue_limit_veh", meter.queue_limit_veh),
            ],
        )
    return "\n".join(lines).rstrip("\n") + "\n"
