"""Draft scenarios from ``rampnet.networks.inspect``: each bundled network's checks pass."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from rampnet.common.scenario import parse_scenario
from rampnet.networks import load_scenario
from rampnet.networks.check import check_network
from rampnet.networks.draft import draft_scenario, format_inspection
from rampnet.networks.geometry import scenario_geometry
from rampnet.networks.inspect import inspect_files
from tests.scenario_files import sumocfg_scenario

BUNDLED = ["single", "single:merge", "corridor:3", "glendale"]


@pytest.mark.parametrize("spec", BUNDLED)
def test_the_draft_scenario_checks_against_the_network(spec: str) -> None:
    scenario = load_scenario(spec)
    found, source = inspect_files(scenario.path, scenario=scenario)
    draft = parse_scenario(
        tomllib.loads(draft_scenario(found, source, scenario.name)),
        scenario.path.parent / "draft.toml",
    )
    check_network(draft)
    assert draft.sumo.net == scenario.sumo.net and draft.sumo.routes == scenario.sumo.routes
    assert {s.loops for s in draft.stations} == {s.loops for s in scenario.stations}
    by_light = {m.tls: m for m in draft.meters}
    assert set(by_light) == {m.tls for m in scenario.meters}
    for meter in scenario.meters:
        mine = by_light[meter.tls]
        assert (mine.lanes, mine.queue_edges) == (meter.lanes, meter.queue_edges)
        station = draft.stations[draft.station_index(mine.station)]
        assert station.loops == scenario.stations[scenario.station_index(meter.station)].loops
        # the ramp's own queue and passage loops where the network has them
        assert mine.queue_loops == meter.queue_loops
    # each meter's queue limit: its queue edges' standstill storage, as the MPC takes it
    storage = scenario_geometry(draft).storage_veh
    assert [m.queue_limit_veh for m in draft.meters] == [int(v) for v in storage]
    assert all(m.queue_limit_veh > 0 for m in draft.meters)


def test_the_draft_proposes_queue_loops_a_network_lacks() -> None:
    scenario = load_scenario("corridor:3")
    assert not scenario.has_queue_loops
    found, source = inspect_files(scenario.path, scenario=scenario)
    text = draft_scenario(found, source, "c")
    for meter in scenario.meters:
        (ramp,) = [r for r in found.ramps if r.tls == meter.tls]
        queue, passage = ramp.proposed_loops
        assert queue.lane == f"{meter.queue_edges[0]}_0" and queue.pos_m == 8.0
        assert passage.lane == meter.lanes[0]
        assert f"#   {queue.xml()}" in text
        assert f'queue_detector = "{queue.id}", passage_detector = "{passage.id}"' in text
    assert "proposed loop: <inductionLoop" in format_inspection(found)


def test_inspect_finds_a_ramps_loops_past_a_shared_approach() -> None:
    """On the bottleneck the queue edges start on an arterial shared with through traffic: the
    queue loop is the one on the ramp proper, and it is no station."""
    scenario = load_scenario("bottleneck")
    found, _ = inspect_files(scenario.path, scenario=scenario)
    by_light = {r.tls: r for r in found.ramps if r.tls is not None}
    for meter in scenario.meters:
        ramp = by_light[meter.tls]
        assert (ramp.queue_detector, ramp.passage_detector) == meter.queue_loops
        assert ramp.proposed_loops == ()
    station_loops = {lid for g in found.loop_groups for lid in g.loops}
    assert not station_loops & {lid for m in scenario.meters for lid in m.queue_loops or ()}


def test_glendale_connectors_are_candidates_without_a_light() -> None:
    scenario = load_scenario("glendale")
    found, source = inspect_files(scenario.path, scenario=scenario)
    unmetered = {r.edge for r in found.ramps if r.tls is None}
    assert {"5N_to_134E", "134E_to_2S", "2S_to_5N"} <= unmetered
    assert {"ramp_2S_3_merge", "ramp_5N_1_merge"} <= unmetered  # the two unmetered on-ramps
    assert "#   5N_to_134E joins 134E_0 into 134E_1" in draft_scenario(found, source, "g")


def test_a_sumocfg_draft_names_the_real_meter(tmp_path: Path) -> None:
    sumocfg_scenario(tmp_path)
    cfg = tmp_path / "cfg" / "my.sumocfg"
    found, source = inspect_files(cfg)
    text = draft_scenario(found, source, "my")
    draft = parse_scenario(tomllib.loads(text), cfg.parent / "draft.toml")
    assert draft.sumo.config == cfg.resolve()
    (meter,) = draft.meters
    assert (meter.id, meter.tls, meter.lanes, meter.station) == (
        "M1",
        "M1",
        ("ramp_meter_0",),
        "S1",
    )
    assert {s.id: s.loops for s in draft.stations} == {
        "S1": ("S1_0", "S1_1", "S1_2"),
        "extra": ("extra_0",),
    }
    check_network(draft)


def test_a_network_alone_has_no_loops_and_a_routes_placeholder(tmp_path: Path) -> None:
    scenario = load_scenario("single")
    found, source = inspect_files(scenario.sumo.net)
    assert found.loop_groups == () and len(found.ramps) == 1
    assert "no additional files" in format_inspection(found)
    text = draft_scenario(found, source, "single")
    assert 'routes = ["EDIT-ME.rou.xml"]' in text and "No induction loops found" in text
    found, _ = inspect_files(scenario.sumo.net, scenario.sumo.additional)
    assert [g.id for g in found.loop_groups] == ["S1"]
