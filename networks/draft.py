"""An inspected network as text, and as a draft scenario file for the user to edit."""

from __future__ import annotations

from common.scenario import ControlSettings

from .inspect import DraftSumo, NetworkInspection
from .tomlout import toml_value

__all__ = ["draft_scenario", "format_inspection"]


def format_inspection(found: NetworkInspection) -> str:
    """A plain-text listing of an inspection."""
    lines = [f"network: {found.net}"]
    if found.additional:
        lines.append(f"additional files: {', '.join(str(p) for p in found.additional)}")
    lines += [
        "",
        f"traffic lights ({len(found.lights)}): link index, incoming lane -> outgoing lane",
    ]
    for light in found.lights:
        lines.append(f"  {light.id}")
        lines += [f"    {k.index:3d}  {k.from_lane} -> {k.to_lane}" for k in light.links]
    lines += ["", f"ramp candidates ({len(found.ramps)}): a narrower road joining a wider one"]
    for r in found.ramps:
        lines.append(
            f"  {r.edge} ({r.lanes} lane{'s' if r.lanes != 1 else ''}) joins {r.joins} into "
            f"{r.into} at node {r.node}"
        )
        meter_light = f"{r.tls} on {', '.join(r.meter_lanes)}" if r.tls else "none"
        lines.append(f"    meter light: {meter_light}")
        lines.append(f"    queue edges: {', '.join(r.queue_edges)}")
        lines.append(f"    station downstream: {r.station or 'none found'}")
    lines += ["", f"induction loop groups by prefix and edge ({len(found.loop_groups)}): "
              f"station candidates"]  # fmt: skip
    for g in found.loop_groups:
        lines.append(f"  {g.id}: {', '.join(g.loops)} on edge {g.edge} at {g.pos_m:.1f} m")
    if not found.additional:
        lines.append("  (no additional files: pass a .sumocfg or --additional to see loops)")
    if found.stray_loops:
        lines.append(f"  loops on lanes the network lacks: {', '.join(found.stray_loops)}")
    return "\n".join(lines) + "\n"


def _table(header: str, items: list[tuple[str, object]]) -> list[str]:
    return [header, *(f"{k} = {toml_value(v)}" for k, v in items), ""]


def draft_scenario(found: NetworkInspection, source: DraftSumo, name: str) -> str:
    """A draft scenario TOML from an inspection: every loop group a station, every ramp
    candidate with a light a meter; paths relative to ``source.base``."""
    c = ControlSettings()
    lines = [
        "# Draft scenario written by `rampnet inspect --toml`. Paths are relative to",
        f"# {source.base}: save it there, check every id and number, then run",
        "# `rampnet check FILE`.",
        f"name = {toml_value(name)}",
        "",
    ]
    lines += _table("[sumo]", [(k, v) for k, v in source.sumo.items() if v != []])
    lines += _table("[control]", [
        ("interval_s", c.interval_s), ("burn_in_s", c.burn_in_s), ("burn_in", c.burn_in),
        ("duration_s", c.duration_s), ("r_min_veh_h", c.r_min_veh_h),
        ("r_max_veh_h", c.r_max_veh_h), ("green_s", c.green_s),
        ("target_occupancy_pct", c.target_occupancy_pct),
    ])  # fmt: skip
    for g in found.loop_groups:
        lines += _table("[[stations]]", [("id", g.id), ("loops", list(g.loops))])
    metered = [(r, r.tls) for r in found.ramps if r.tls is not None]
    per_light = {tls: sum(t == tls for _, t in metered) for _, tls in metered}
    for r, tls in metered:
        items: list[tuple[str, object]] = [
            ("id", tls if per_light[tls] == 1 else f"{tls}:{r.edge}"),
            ("tls", tls),
            ("lanes", list(r.meter_lanes)),
            ("queue_edges", list(r.queue_edges)),
        ]
        if r.station is not None:
            items.append(("station", r.station))
        lines += _table("[[meters]]", items)
        if r.station is None:
            lines.insert(-1, "# station = ...  (no loop group found downstream)")
    unmetered = [r for r in found.ramps if r.tls is None]
    if unmetered:
        lines.append("# Ramp candidates without a traffic light (give one a light to meter it):")
        lines += [f"#   {r.edge} joins {r.joins} into {r.into}" for r in unmetered]
    if not found.loop_groups:
        lines.append("# No induction loops found: add stations' loops in an additional file.")
    return "\n".join(lines).rstrip("\n") + "\n"
