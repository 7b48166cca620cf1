"""The freeway layout helper and the writers, without netconvert."""

from __future__ import annotations

import tomllib
from dataclasses import replace

import pytest

from rampnet.common.errors import NetworkBuildError
from rampnet.networks import single, tomlout, xmlout
from rampnet.networks.freeway import Diverge, Freeway, OffRamp, OnRamp, Section, lay_out
from rampnet.networks.model import Station
from rampnet.networks.plain import NetBuilder


def _fw(*features, length=3000.0, lanes=3):
    return Freeway("f", (0.0, 0.0), 0.0, length, lanes, tuple(features))


def test_lanes_and_speeds_follow_the_features():
    net = NetBuilder()
    features = (
        OnRamp(500.0, "r", "L", tls="T"),
        Section(1000.0, lanes=2, speed_ms=11.0),
        OffRamp(1500.0, "off"),
    )
    ids = lay_out(net, _fw(*features))
    frozen = net.freeze()
    edges = {e.id: e for e in frozen.edges}
    assert [edges[f"f_{k}"].lanes for k in range(5)] == [3, 4, 3, 2, 2]
    assert [edges[f"f_{k}"].speed for k in range(5)] == [29.1, 29.1, 29.1, 11.0, 11.0]
    assert sum(edges[f"f_{k}"].length for k in range(5)) == pytest.approx(3000.0)
    assert ids.off_ramps == ("off",)
    (ramp,) = ids.ramps
    assert [loop.lane for loop in ramp.loops] == ["f_2_0", "f_2_1", "f_2_2"]
    assert ramp.loops[0].pos == pytest.approx(50.0)
    # The acceleration lane (f_1_0) ends: no connection leaves it.
    assert not [c for c in frozen.connections if c.from_edge == "f_1" and c.from_lane == 0]
    # The 3 -> 2 drop ends the rightmost lane.
    assert sorted(
        (c.from_lane, c.to_lane)
        for c in frozen.connections
        if c.from_edge == "f_2" and c.to_edge == "f_3"
    ) == [(1, 0), (2, 1)]


@pytest.mark.parametrize(
    "features",
    [
        (OffRamp(1000.0, "a"), OffRamp(1010.0, "b")),  # too close
        (OffRamp(3500.0, "a"),),  # beyond the end
        (OnRamp(1000.0, "r", "L"), OffRamp(1252.0, "a")),  # station (1250) on a node
        (Diverge(1000.0, "x", "c", 2, 0),),  # keeps too few lanes
    ],
)
def test_bad_layouts_raise(features):
    with pytest.raises(NetworkBuildError):
        lay_out(NetBuilder(), _fw(*features))


def test_toml_strings_are_escaped():
    design = single.design()
    tricky = 'say "hi" # not a comment \\ é'
    design = replace(design, description=tricky, stations=(Station(tricky, ("S1_0",)),))
    parsed = tomllib.loads(tomlout.scenario_toml(design))
    assert parsed["description"] == tricky
    assert parsed["stations"][0]["id"] == tricky


def test_routes_are_poisson_flows_over_the_whole_run():
    design = single.design()
    text = xmlout.routes_xml(design)
    assert f'period="exp({single.MAINLINE_VEH_H / 3600:.6f})"' in text
    assert f'end="{design.control.burn_in_s + design.control.duration_s}"' in text
    assert text.count("<flow ") == 2
