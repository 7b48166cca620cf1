"""The ``bottleneck`` scenario: its build, its checks, a short run and its capacity drop."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from rampnet import networks
from rampnet.common.errors import ConfigError
from rampnet.networks import bottleneck
from rampnet.networks.bottleneck import BottleneckLayout
from rampnet.networks.check import check_network
from rampnet.sim.world import World

from .bottleneck_capacity import capacity_drop


@pytest.fixture(scope="module")
def scenario():
    return networks.load_scenario("bottleneck")


def test_builds_and_passes_the_network_checks(scenario):
    index = check_network(scenario)
    assert scenario.meter_ids == ("M1", "M2", "M3", "M4")
    assert scenario.station_ids == ("S1", "S2", "S3", "S4", "SB")
    assert [m.station for m in scenario.meters] == ["S1", "S2", "S3", "S4"]
    # Ramp stations span the 3 mainline lanes, the bottleneck station the 2 after the drop.
    assert [len(s.loops) for s in scenario.stations] == [3, 3, 3, 3, 2]
    layout = BottleneckLayout()
    sb_lane = index.loops["SB_0"].lane
    s4_lane = index.loops["S4_0"].lane
    assert int(sb_lane.split("_")[1]) > int(s4_lane.split("_")[1])  # a later mainline edge
    import sumolib

    net = sumolib.net.readNet(str(scenario.sumo.net))
    assert net.getLane(sb_lane).getEdge().getLaneNumber() == layout.drop_lanes
    # The queue counts the arterial's shared approach, then the ramp up to its stop line.
    assert [m.queue_edges for m in scenario.meters] == [
        (f"ramp{i}_art", f"ramp{i}_in", f"ramp{i}_meter") for i in range(1, 5)
    ]
    storage = [sum(net.getEdge(e).getLength() for e in m.queue_edges[1:]) for m in scenario.meters]
    assert storage == pytest.approx([s + 50.0 for s in layout.storage_m])
    assert all(net.getEdge(m.queue_edges[0]).getLength() == layout.arterial_m
               for m in scenario.meters)  # fmt: skip
    # Queue limits come from the ramp's own storage: 60 % of it at 7.5 m per vehicle.
    assert [m.queue_limit_veh for m in scenario.meters] == [int(0.6 * s / 7.5) for s in storage]
    # The approach leads both up the ramp and off along the arterial.
    for i in range(1, 5):
        approach = net.getEdge(f"ramp{i}_art")
        assert {e.getID() for e in approach.getOutgoing()} == {f"ramp{i}_in", f"ramp{i}_art_out"}


def test_the_nearest_ramp_has_the_shortest_storage_and_the_highest_demand():
    layout = BottleneckLayout()
    nearest = int(np.argmax(layout.ramp_pos_m))
    assert np.argmin(layout.storage_m) == nearest
    assert np.argmax(layout.ramp_veh_h) == nearest
    assert max(layout.ramp_veh_h) < 1800.0  # below r_max: metering can serve every ramp
    # The peak's excess over the drop's free-flow capacity (about 4450 veh/h) is more than the
    # nearest ramp can store, but within what the four store together over a few minutes.
    peak = layout.mainline_veh_h + sum(layout.ramp_veh_h)
    assert peak > 4450.0


def test_routes_follow_the_profile_and_use_the_bounded_acceleration(scenario):
    routes = ET.parse(scenario.sumo.routes[0]).getroot()
    (vtype,) = routes.iter("vType")
    assert vtype.get("accel") == "1.5" and vtype.get("lcAssertive") == "2"
    flows = {f.get("id"): f for f in routes.iter("flow")}
    starts = [t for t, _ in bottleneck.PROFILE]
    assert len(flows) == 9 * len(starts)  # mainline, 4 ramps, 4 arterials
    art = flows["art4_p2"]
    assert (art.get("from"), art.get("to")) == ("ramp4_art", "ramp4_art_out")
    assert float(art.get("period")[4:-1]) * 3600.0 == pytest.approx(400.0, rel=1e-5)
    for k, (begin, factor) in enumerate(bottleneck.PROFILE):
        main = flows[f"main_p{k}"]
        assert float(main.get("begin")) == begin
        end = starts[k + 1] if k + 1 < len(starts) else 4200.0
        assert float(main.get("end")) == end
        rate = float(main.get("period")[4:-1]) * 3600.0
        assert rate == pytest.approx(2500.0 * factor, rel=1e-5)
    begins = [float(f.get("begin")) for f in routes.iter("flow")]
    assert begins == sorted(begins)  # SUMO reads route files in departure order


@pytest.mark.parametrize(
    ("change", "word"),
    [
        ({"storage_m": (350.0, 300.0)}, "same number"),
        ({"ramp_pos_m": (1000.0, 1600.0, 1500.0, 2800.0)}, "ramp_pos_m"),
        ({"ramp_veh_h": (400.0, 450.0, 550.0, 1800.0)}, "r_max"),
        ({"storage_m": (350.0, 300.0, 0.0, 150.0)}, "storage_m"),
        ({"mainline_veh_h": float("nan")}, "mainline_veh_h"),
        ({"arterial_veh_h": -1.0}, "arterial_veh_h"),
        ({"arterial_m": 0.0}, "arterial_m"),
        ({"drop_lanes": 3}, "drop_lanes"),
        ({"drop_m": 3000.0}, "drop_m"),
        ({"station_after_drop_m": 2000.0}, "station_after_drop_m"),
        ({"profile": ((100.0, 1.0),)}, "profile"),
        ({"profile": ((0.0, 1.0), (600.0, -0.1))}, "profile"),
        ({"profile": ((0.0, 1.0), (5000.0, 0.5))}, "profile"),
    ],
)
def test_bad_layouts_are_rejected_naming_the_field(change, word):
    with pytest.raises(ConfigError, match=word):
        BottleneckLayout(**change)


def test_peak_is_the_highest_profile_period():
    assert BottleneckLayout().peak_s == (1200.0, 3000.0)
    assert BottleneckLayout(profile=((0.0, 0.5), (600.0, 1.2))).peak_s == (600.0, 4200.0)


def test_capacity_drop_definition_on_a_hand_made_series():
    t = np.arange(1, 13) * 120.0  # 120 ... 1440 s
    occ = [5, 6, 7, 8, 20, 25, 14, 30, 22, 12, 30, 9]
    flow = [3000, 4400, 4500, 4600, 4300, 4200, 4100, 4000, 3900, 3800, 3700, 4500]
    # Congested (> 15 %) twice, then once, then twice: never three in a row, so no breakdown.
    assert capacity_drop(t, occ, flow, peak_end_s=1080.0) is None
    occ[6] = 16  # now the 5th to 9th intervals are congested: breakdown at the 5th (600 s)
    d = capacity_drop(t, occ, flow, peak_end_s=1080.0)
    assert d is not None and d.breakdown_s == 600.0
    assert d.before_veh_h == pytest.approx((4400 + 4500 + 4600) / 3)
    # After: from 2 intervals on (the 7th) until the first interval starting at or after the
    # peak's end (1080 s) that is not congested: the 10th (starts 1080 s, 12 %), excluded.
    assert d.after_intervals == 3
    assert d.after_veh_h == pytest.approx((4100 + 4000 + 3900) / 3)
    assert d.drop_pct == pytest.approx(100 * (1 - 4000 / 4500))
    assert capacity_drop(t, [30] * 12, flow, 1080.0) is None  # congested from the start


def test_short_run_without_control_congests_upstream_of_the_drop(scenario):
    """Through the peak with the meters dark: the drop's queue stands over S4, SB discharges."""
    short = scenario.with_control(duration_s=2400)  # to the end of the peak (3000 s)
    with World(short) as world:
        world.reset(seed=11)
        ms = [world.step([1800.0] * 4) for _ in range(short.control.steps)]
    occ = np.array([m.occupancy_pct for m in ms])
    speed = np.array([m.speed_m_s for m in ms])
    flow = np.array([m.flow_veh_h for m in ms])
    s4, sb = short.station_index("S4"), short.station_index("SB")
    congested = occ[:, s4] > 20.0
    assert congested.sum() >= 5, occ[:, s4]
    # Downstream of the drop traffic runs free (it leaves the queue) and carries what the
    # two lanes discharge.
    assert np.all(speed[congested, sb] > 15.0)
    assert np.all(occ[congested, sb] < 20.0)
    assert flow[congested, sb].mean() > 3500.0
    assert sum(m.teleports for m in ms) <= 2


@pytest.mark.slow
def test_capacity_drop_under_no_control():
    """Five seeds with the meters dark: the bottleneck discharges less after breakdown."""
    scenario = networks.load_scenario("bottleneck")
    # A short burn-in records the intervals before the breakdown; the run is as long.
    full = scenario.with_control(burn_in_s=120, duration_s=4080)
    s4, sb = full.station_index("S4"), full.station_index("SB")
    drops = []
    for seed in range(1, 6):
        with World(full) as world:
            ms = [world.reset(seed=seed)]
            ms += [world.step([1800.0] * 4) for _ in range(full.control.steps)]
        drop = capacity_drop(
            [m.t_end_s for m in ms],
            [m.occupancy_pct[s4] for m in ms],
            [m.flow_veh_h[sb] for m in ms],
            BottleneckLayout().peak_s[1],
        )
        assert drop is not None, f"seed {seed}: no breakdown"
        drops.append(drop)
    before = np.mean([d.before_veh_h for d in drops])
    after = np.mean([d.after_veh_h for d in drops])
    assert 4200.0 < before < 4800.0  # two lanes' free-flow capacity
    assert after < 0.96 * before
