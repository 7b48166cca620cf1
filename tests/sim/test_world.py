"""The world on real SUMO: meter discharge, measurements, shared lights, rejected rates."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rampnet.common.errors import RateOutOfRangeError, ScenarioError, SimulationError
from rampnet.networks import load_scenario
from rampnet.networks.check import check_network
from rampnet.sim.world import World
from tests.scenario_files import scenario_copy


@pytest.fixture(scope="module")
def single():
    return load_scenario("single")


def _served_veh_h_at_600(spec: str) -> float:
    scenario = load_scenario(spec).with_control(burn_in_s=240, duration_s=1320)
    with World(scenario) as world:
        world.reset(seed=7)
        world.step([600.0])  # let the queue build before measuring
        served, queues = 0.0, []
        for _ in range(10):  # 20 min
            m = world.step([600.0])
            served += m.discharged_veh[0]
            queues.append(m.queue_veh[0] + m.backlog_veh[0])
    assert min(queues) > 5, "the test needs a standing queue"
    return served * 3600 / 1200


def test_commanded_600_discharges_600_veh_h_from_a_standing_queue() -> None:
    assert _served_veh_h_at_600("single") == pytest.approx(600, rel=0.05)


def test_meter_at_the_merge_never_serves_more_than_commanded() -> None:
    # A light at the merge itself gives the ramp vehicle its green, but it still has to find a
    # gap in the mainline, so some greens go unused: fewer vehicles, never more.
    assert 300 < _served_veh_h_at_600("single:merge") <= 600 * 1.05


def test_shared_light_switches_only_ramp_links() -> None:
    scenario = load_scenario("single:merge")
    index = check_network(scenario)
    links = index.meters[0]
    held = index.tls_held_state[links.tls]
    others = [i for i in range(len(held)) if i not in links.ramp_links]
    assert others, "single:merge must put mainline links on the meter's light"
    with World(scenario.with_control(burn_in_s=120, duration_s=240)) as world:
        world.reset(seed=1)
        world.step([400.0])
        api = world._backend.api
        (logic,) = [
            lg
            for lg in api.trafficlight.getAllProgramLogics(links.tls)
            if lg.programID == "rampnet"
        ]
        states = [ph.state for ph in logic.phases]
    assert all(s[i] in "Gg" for s in states for i in others)  # mainline always green
    ramp = links.ramp_links[0]
    assert {s[ramp] for s in states} == {links.green_state, "r"}  # ramp switches


def test_measurements_are_consistent(single) -> None:
    scenario = single.with_control(burn_in_s=240, duration_s=600)
    with World(scenario) as world:
        burn = world.reset(seed=3)
        assert burn.k == -1 and burn.dark.all() and burn.green_share_pct[0] == 100.0
        ms = [world.step([900.0]) for _ in range(5)]
        assert world.done
        with pytest.raises(SimulationError, match="analysis window"):
            world.step([900.0])
    for k, m in enumerate(ms):
        assert m.k == k and m.t_end_s - m.t_start_s == 120.0
        assert m.t_start_s == 240.0 + 120.0 * k
        assert np.all((m.occupancy_pct >= 0) & (m.occupancy_pct <= 100))
        assert np.all(m.flow_veh_h >= 0) and m.flow_veh_h[0] > 1000  # a busy freeway
        assert m.rate_veh_h[0] == 900.0 and not m.dark[0]
        assert m.green_share_pct[0] == pytest.approx(900 * 2 / 36, abs=2.0)
        assert m.max_queue_veh[0] >= m.queue_veh[0]
        # TTS of an interval is bounded by (vehicles present) x interval, and positive.
        assert 0 < m.tts_veh_h < 3 * (m.running_veh + m.waiting_veh + 500) * 120 / 3600
        assert m.arrived_veh > 0


def test_bad_rates_are_rejected_before_the_world_moves(single) -> None:
    with World(single.with_control(burn_in_s=120, duration_s=240)) as world:
        with pytest.raises(SimulationError, match="before reset"):
            world.step([600.0])
        world.reset(seed=1)
        t = world.time_s
        for bad in ([150.0], [float("nan")], [1801.0], [600.0, 600.0], {"nosuch": 600.0}, {}):
            with pytest.raises(RateOutOfRangeError):
                world.step(bad)
        assert world.time_s == t and world.k == 0
        m = world.step({"M1": 1800.0})
        assert m.green_share_pct[0] == 100.0


def test_libsumo_holds_one_world_per_process(single) -> None:
    with World(single.with_control(burn_in_s=120, duration_s=240)) as first:
        first.reset(seed=1)
        second = World(single)
        with pytest.raises(SimulationError, match="one simulation per process"):
            second.reset(seed=1)
        second.close()


def test_traci_backend_runs_a_second_world_beside_libsumo(single) -> None:
    scenario = single.with_control(burn_in_s=120, duration_s=240)
    with World(scenario) as a, World(scenario, backend="traci") as b:
        ma, mb = a.reset(seed=5), b.reset(seed=5)
        np.testing.assert_allclose(ma.occupancy_pct, mb.occupancy_pct)
        np.testing.assert_allclose(a.step([700.0]).flow_veh_h, b.step([700.0]).flow_veh_h)


@pytest.mark.parametrize(
    ("section", "key", "value", "message"),
    [
        ("meters", "tls", "nosuch_tls", "meter 'M1': traffic light 'nosuch_tls' is not in"),
        ("meters", "lanes", ["nosuch_0"], "meter 'M1': lane 'nosuch_0' is not in the network"),
        ("meters", "queue_edges", ["nosuch"], "meter 'M1': queue edge 'nosuch' is not in"),
        ("stations", "loops", ["nosuch_loop"], "station 'S1': induction loop 'nosuch_loop'"),
    ],
)
def test_unknown_ids_fail_before_sumo_starts(tmp_path: Path, section, key, value, message) -> None:
    def edit(data: dict) -> None:
        data[section][0][key] = value

    scenario = load_scenario(scenario_copy(tmp_path, "single", edit))
    with pytest.raises(ScenarioError, match=message):
        World(scenario)


def test_meter_whose_lanes_have_no_link_at_its_light(tmp_path: Path, single) -> None:
    from rampnet.networks.check import read_induction_loops

    mainline = read_induction_loops(single.sumo.additional)[single.stations[0].loops[0]].lane

    def edit(data: dict) -> None:
        data["meters"][0]["lanes"] = [mainline]

    with pytest.raises(ScenarioError, match="controls no link from its lanes"):
        World(load_scenario(scenario_copy(tmp_path, "single", edit)))


def test_broken_network_file_is_reported(tmp_path: Path) -> None:
    def edit(data: dict) -> None:
        broken = tmp_path / "broken.net.xml"
        broken.write_text("<net><edge id=")
        data["sumo"]["net"] = str(broken)

    with pytest.raises(ScenarioError, match="broken.net.xml' cannot be read"):
        World(load_scenario(scenario_copy(tmp_path, "single", edit)))


def test_station_loops_with_another_period_are_patched(tmp_path: Path, single) -> None:
    source = Path(single.sumo.additional[0])
    text = source.read_text().replace('period="120"', 'period="60"')
    assert 'period="60"' in text

    def edit(data: dict) -> None:
        other = tmp_path / "other.add.xml"
        other.write_text(text)
        data["sumo"]["additional"] = [str(other)]

    scenario = load_scenario(scenario_copy(tmp_path, "single", edit))
    with World(scenario.with_control(burn_in_s=120, duration_s=240)) as patched:
        a = patched.reset(seed=2)
    with World(single.with_control(burn_in_s=120, duration_s=240)) as plain:
        b = plain.reset(seed=2)
    np.testing.assert_allclose(a.occupancy_pct, b.occupancy_pct)
    np.testing.assert_allclose(a.flow_veh_h, b.flow_veh_h)
