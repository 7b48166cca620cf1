"""An inspected network as text, and as a draft scenario file for the user to edit."""

from __future__ import annotations

import tomlkit

from rampnet.common.scenario import ControlSettings

from .inspect import DraftSumo, NetworkInspection
from .tomlout import array_of_tables, toml_table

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
        if r.queue_detector is not None:
            lines.append(
                f"    queue loops: {r.queue_detector} at the entrance, {r.passage_detector} at "
                f"the meter"
            )
        for loop in r.proposed_loops:
            lines.append(f"    proposed loop: {loop.xml()}")
    lines += ["", f"induction loop groups by prefix and edge ({len(found.loop_groups)}): "
              f"station candidates"]  # fmt: skip
    for g in found.loop_groups:
        lines.append(f"  {g.id}: {', '.join(g.loops)} on edge {g.edge} at {g.pos_m:.1f} m")
    if not found.additional:
        lines.append("  (no additional files: pass a .sumocfg or --additional to see loops)")
    if found.stray_loops:
        lines.append(f"  loops on lanes the network lacks: {', '.join(found.stray_loops)}")
    return "\n".join(lines) + "\n"


def draft_scenario(found: NetworkInspection, source: DraftSumo, name: str) -> str:
    """A draft scenario TOML from an inspection: every loop group a station, every ramp
    candidate with a light a meter; paths relative to ``source.base``."""
    c = ControlSettings()
    doc = tomlkit.document()
    for line in [
        "Draft scenario written by `rampnet inspect --toml`. Paths are relative to",
        f"{source.base}: save it there, check every id and number, then run",
        "`rampnet check FILE`.",
    ]:
        doc.add(tomlkit.comment(line))
    doc.add("name", name)
    doc.add(tomlkit.nl())
    doc.add("sumo", toml_table((k, v) for k, v in source.sumo.items() if v != []))
    doc.add("control", toml_table([
        ("interval_s", c.interval_s), ("burn_in_s", c.burn_in_s), ("burn_in", c.burn_in),
        ("duration_s", c.duration_s), ("r_min_veh_h", c.r_min_veh_h),
        ("r_max_veh_h", c.r_max_veh_h), ("green_s", c.green_s),
        ("target_occupancy_pct", c.target_occupancy_pct),
    ]))  # fmt: skip
    if found.loop_groups:
        doc.add("stations", array_of_tables(
            toml_table([("id", g.id), ("loops", list(g.loops))]) for g in found.loop_groups
        ))  # fmt: skip
    metered = [(r, r.tls) for r in found.ramps if r.tls is not None]
    per_light = {tls: sum(t == tls for _, t in metered) for _, tls in metered}
    meters = []
    for r, tls in metered:
        meter = toml_table([
            ("id", tls if per_light[tls] == 1 else f"{tls}:{r.edge}"),
            ("tls", tls),
            ("lanes", list(r.meter_lanes)),
            ("queue_edges", list(r.queue_edges)),
        ])  # fmt: skip
        if r.station is not None:
            meter.add("station", r.station)
        else:
            meter.add(tomlkit.comment("station = ...  (no loop group found downstream)"))
        # what +q and HERO keep the queue within; the queue edges' standstill storage, as the
        # MPC takes it without one
        meter.add("queue_limit_veh", int(r.storage_veh))
        meter["queue_limit_veh"].comment(
            f"the queue edges hold {r.storage_veh:.0f} veh at a standstill: set the ramp's own"
        )
        if r.queue_detector is not None and r.passage_detector is not None:
            meter.add("queue_detector", r.queue_detector)
            meter.add("passage_detector", r.passage_detector)
        elif r.proposed_loops:
            queue, passage = r.proposed_loops
            for line in [
                "Queue from detectors: add these loops to an additional file,",
                *(f"  {loop.xml(c.interval_s)}" for loop in r.proposed_loops),
                f'then: queue_detector = "{queue.id}", passage_detector = "{passage.id}"',
                "(without them the controllers read the exact queue count)",
            ]:
                meter.add(tomlkit.comment(line))
        meters.append(meter)
    if meters:
        doc.add("meters", array_of_tables(meters))
    unmetered = [r for r in found.ramps if r.tls is None]
    notes = []
    if unmetered:
        notes.append("Ramp candidates without a traffic light (give one a light to meter it):")
        notes += [f"  {r.edge} joins {r.joins} into {r.into}" for r in unmetered]
    if not found.loop_groups:
        notes.append("No induction loops found: add stations' loops in an additional file.")
    if notes:
        doc.add(tomlkit.nl())
        for note in notes:
            doc.add(tomlkit.comment(note))
    return tomlkit.dumps(doc)
