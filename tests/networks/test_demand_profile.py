"""The time-of-day demand profile: validation, flow splitting by hand, the ``glendale:day`` table.

No SUMO here (the builds and runs are in ``test_demand_profile_runs.py``).
"""

from __future__ import annotations

import math

import pytest

from rampnet.common.errors import ConfigError
from rampnet.networks import glendale, glendale_day
from rampnet.networks.demand_profile import (
    DemandPeriod,
    DemandProfile,
    apply_profile,
    ramp_origins,
    split_flows,
)
from rampnet.networks.model import Control, Design, Edge, Flow, PlainNet


@pytest.mark.parametrize(
    ("kwargs", "field", "value"),
    [
        ({"duration_s": 0}, "duration_s", "0"),
        ({"duration_s": -60}, "duration_s", "-60"),
        ({"duration_s": 1.5}, "duration_s", "1.5"),
        ({"duration_s": True}, "duration_s", "True"),
        ({"duration_s": "600"}, "duration_s", "'600'"),
        ({"duration_s": 600, "mainline": -0.1}, "mainline", "-0.1"),
        ({"duration_s": 600, "mainline": math.nan}, "mainline", "nan"),
        ({"duration_s": 600, "ramps": math.inf}, "ramps", "inf"),
        ({"duration_s": 600, "ramps": -2}, "ramps", "-2"),
        ({"duration_s": 600, "ramps": None}, "ramps", "None"),
    ],
)
def test_a_bad_period_names_its_field_and_value(kwargs, field, value):
    with pytest.raises(ConfigError) as info:
        DemandPeriod(**kwargs)
    message = str(info.value)
    assert f"DemandPeriod.{field}" in message
    assert value in message


def test_zero_factors_are_allowed():
    period = DemandPeriod(60, 0.0, 0.0)
    assert (period.mainline, period.ramps) == (0.0, 0.0)


def test_from_rows_names_the_row():
    with pytest.raises(ConfigError) as info:
        DemandProfile.from_rows(((600, 1.0, 1.0), (300, 1.0, -1.0)))
    assert "periods[1]" in str(info.value) and "ramps" in str(info.value)
    assert "-1.0" in str(info.value)
    with pytest.raises(ConfigError, match=r"periods\[0\] must be \(duration_s, mainline, ramps\)"):
        DemandProfile.from_rows(((600, 1.0),))  # type: ignore[arg-type]


@pytest.mark.parametrize("periods", [(), [DemandPeriod(60)], (DemandPeriod(60), (60, 1.0, 1.0))])
def test_a_bad_profile_names_its_field(periods):
    with pytest.raises(ConfigError, match=r"DemandProfile\.periods"):
        DemandProfile(periods)


def test_profile_bounds_and_total():
    profile = DemandProfile.from_rows(((300, 1.0, 0.5), (600, 0.5, 2.0), (300, 0.0, 1.0)))
    assert profile.total_s == 1200
    assert profile.bounds_s == ((0, 300), (300, 900), (900, 1200))
    with pytest.raises(AttributeError):
        profile.periods = ()  # frozen


def _edge(edge_id: str, priority: int) -> Edge:
    return Edge(edge_id, f"{edge_id}_a", f"{edge_id}_b", 1, 30.0, 100.0, priority)


def _design(flows: tuple[Flow, ...], burn_in_s: int = 60, duration_s: int = 1140) -> Design:
    net = PlainNet(
        nodes=(),
        edges=(_edge("main_0", 3), _edge("main_1", 3), _edge("ramp_in", 1), _edge("link", 2)),
        connections=(),
    )
    return Design(
        name="toy",
        stem="toy",
        description="a toy",
        net=net,
        flows=flows,
        loops=(),
        stations=(),
        meters=(),
        control=Control(burn_in_s=burn_in_s, duration_s=duration_s),
    )


def test_ramp_origins_are_the_edges_below_the_mainline_class():
    assert ramp_origins(_design(())) == {"ramp_in", "link"}


def test_split_flows_by_hand():
    """Rates, begins and ends of the split flows, computed by hand for a 3-period profile."""
    profile = DemandProfile.from_rows(((300, 1.0, 0.5), (600, 0.5, 2.0), (300, 0.0, 1.0)))
    flows = (
        Flow("main", "main_0", "main_1", 3600.0),  # the whole run
        Flow("ramp", "ramp_in", "main_1", 1200.0, "avg"),
        Flow("late", "main_0", "main_1", 1000.0, begin_s=100.0, end_s=500.0),  # mainline, clipped
    )
    split = split_flows(flows, profile, ramp_origins(_design(flows)))
    got = [(f.id, f.from_edge, f.veh_per_h, f.begin_s, f.end_s, f.depart_speed) for f in split]
    assert got == [
        # period 0: 0-300 s, mainline x1.0, ramps x0.5
        ("main_p0", "main_0", 3600.0, 0.0, 300.0, "max"),
        ("ramp_p0", "ramp_in", 600.0, 0.0, 300.0, "avg"),
        ("late_p0", "main_0", 1000.0, 100.0, 300.0, "max"),
        # period 1: 300-900 s, mainline x0.5, ramps x2.0
        ("main_p1", "main_0", 1800.0, 300.0, 900.0, "max"),
        ("ramp_p1", "ramp_in", 2400.0, 300.0, 900.0, "avg"),
        ("late_p1", "main_0", 500.0, 300.0, 500.0, "max"),
        # period 2: 900-1200 s, mainline x0 (no flow), ramps x1.0; "late" has ended
        ("ramp_p2", "ramp_in", 1200.0, 900.0, 1200.0, "avg"),
    ]
    # Expected vehicles: what the constant flows would bring, times the factors.
    expected = sum(f.veh_per_h * (f.end_s - f.begin_s) / 3600.0 for f in split)
    by_hand = (3600 * 300 + 1800 * 600) / 3600 + (600 * 300 + 2400 * 600 + 1200 * 300) / 3600
    by_hand += (1000 * 200 + 500 * 200) / 3600
    assert expected == pytest.approx(by_hand)


def test_a_flow_outside_the_profile_is_refused():
    profile = DemandProfile.from_rows(((600, 1.0, 1.0),))
    for flow in (
        Flow("long", "main_0", "main_1", 100.0, end_s=700.0),
        Flow("early", "main_0", "main_1", 100.0, begin_s=-1.0, end_s=300.0),
        Flow("late", "main_0", "main_1", 100.0, begin_s=600.0),
    ):
        with pytest.raises(ConfigError) as info:
            split_flows((flow,), profile, frozenset())
        assert repr(flow.id) in str(info.value) and "600 s" in str(info.value)


def test_apply_profile_sets_the_run_to_the_profile_length():
    profile = DemandProfile.from_rows(((300, 1.0, 0.5), (900, 0.5, 2.0)))
    design = _design((Flow("main", "main_0", "main_1", 3600.0),), burn_in_s=60, duration_s=30)
    out = apply_profile(design, profile, name="toy:day")
    assert (out.control.burn_in_s, out.control.duration_s) == (60, 1140)
    assert out.control.burn_in_s + out.control.duration_s == profile.total_s
    assert out.name == "toy:day" and out.description == "a toy"
    assert [f.id for f in out.flows] == ["main_p0", "main_p1"]
    assert apply_profile(design, profile, burn_in_s=300).control.duration_s == 900


@pytest.mark.parametrize("burn_in_s", [1200, 5000, -1])
def test_apply_profile_needs_an_analysis_window(burn_in_s):
    profile = DemandProfile.from_rows(((300, 1.0, 0.5), (900, 0.5, 2.0)))
    with pytest.raises(ConfigError) as info:
        apply_profile(_design(()), profile, burn_in_s=burn_in_s)
    assert "burn_in_s" in str(info.value) and str(burn_in_s) in str(info.value)


def test_apply_profile_refuses_an_origin_off_the_network():
    profile = DemandProfile.from_rows(((600, 1.0, 1.0),))
    design = _design((Flow("lost", "nowhere", "main_1", 100.0),))
    with pytest.raises(ConfigError, match="'nowhere'"):
        apply_profile(design, profile)


def test_glendale_day_profile():
    """At least 4 h of analysis after a 30 min burn-in at today's demand, with a peak above
    today's on mainline and ramps and a fall back below it."""
    design = glendale_day.design()
    profile = glendale_day.DAY_PROFILE
    assert design.name == "glendale:day"
    assert design.control.burn_in_s == 1800
    assert design.control.duration_s >= 4 * 3600
    assert design.control.burn_in_s + design.control.duration_s == profile.total_s
    first = profile.periods[0]
    assert first.duration_s >= design.control.burn_in_s  # burn-in at today's demand
    assert (first.mainline, first.ramps) == (1.0, 1.0)
    peak = max(profile.periods, key=lambda p: p.ramps)
    assert peak.duration_s >= 3600 and peak.mainline > 1.0 and peak.ramps > 1.1
    last = profile.periods[-1]
    assert last.mainline < 1.0 and last.ramps < 1.0
    base = glendale.design()
    assert len(design.flows) == len(base.flows) * len(profile.periods)
    # Every base flow, once per period, at its rate times its class's factor.
    ramps = ramp_origins(base)
    by_id = {f.id: f for f in design.flows}
    for k, (period, (begin, end)) in enumerate(zip(profile.periods, profile.bounds_s, strict=True)):
        for flow in base.flows:
            part = by_id[f"{flow.id}_p{k}"]
            factor = period.ramps if flow.id.startswith("ramp_") else period.mainline
            assert (flow.from_edge in ramps) == flow.id.startswith("ramp_")
            assert part.veh_per_h == pytest.approx(flow.veh_per_h * factor)
            assert (part.begin_s, part.end_s) == (begin, end)
            assert (part.from_edge, part.to_edge) == (flow.from_edge, flow.to_edge)
