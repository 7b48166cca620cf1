"""``rampnet.networks.inspect`` finds on every bundled network what its scenario file names."""

from __future__ import annotations

from pathlib import Path

import pytest

from rampnet.common.errors import ScenarioError
from rampnet.networks import load_scenario
from rampnet.networks.draft import format_inspection
from rampnet.networks.inspect import inspect_files, inspect_network

BUNDLED = ["single", "single:merge", "corridor:3", "glendale"]


@pytest.mark.parametrize("spec", BUNDLED)
def test_it_finds_the_scenarios_lights_ramps_queues_and_stations(spec: str) -> None:
    scenario = load_scenario(spec)
    found, _ = inspect_files(scenario.path, scenario=scenario)
    lights = {light.id: light for light in found.lights}
    groups = {g.loops: g for g in found.loop_groups}
    for station in scenario.stations:
        assert station.loops in groups, station.id  # one group per station, loops in lane order
    for meter in scenario.meters:
        light = lights[meter.tls]
        assert {k.from_lane for k in light.links} >= set(meter.lanes)
        (ramp,) = [r for r in found.ramps if r.tls == meter.tls]
        assert ramp.meter_lanes == meter.lanes
        assert ramp.queue_edges == meter.queue_edges
        station = scenario.stations[scenario.station_index(meter.station)]
        assert ramp.station == groups[station.loops].id
    text = format_inspection(found)
    assert all(f"  {m.tls}\n" in text for m in scenario.meters)


def test_unreadable_network_is_named(tmp_path: Path) -> None:
    bad = tmp_path / "bad.net.xml"
    bad.write_text("<net><edge")
    with pytest.raises(ScenarioError, match="bad.net.xml' cannot be read"):
        inspect_network(bad)
    with pytest.raises(ScenarioError, match="gone.net.xml' does not exist"):
        inspect_network(tmp_path / "gone.net.xml")
