"""The world's loop readings against SUMO's own E1 output, with standing queues on the loops."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from rampnet.networks import load_scenario
from rampnet.sim.runfiles import STATION_E1_FILE
from rampnet.sim.world import World


def _file_intervals(path: Path) -> dict[tuple[str, float], dict[str, float]]:
    """SUMO's E1 file as {(loop id, interval end): {occupancy, count, speed}}."""
    out = {}
    for el in ET.parse(path).getroot().iter("interval"):
        out[(el.get("id"), float(el.get("end")))] = {
            "occupancy": float(el.get("occupancy")),
            "count": float(el.get("nVehContrib")),
            "speed": float(el.get("speed")),
        }
    return out


def _run(spec: str, out: Path, backend: str, duration_s: int | None = None):
    """Run ``spec`` with the meters open.

    Returns the scenario and, per interval, the world's loop readings, its measurement and
    TraCI's own last-interval occupancy of each station loop (the reading rampnet replaced).
    """
    scenario = load_scenario(spec)
    if duration_s is not None:
        scenario = scenario.with_control(duration_s=duration_s)
    ids = [d for s in scenario.stations for d in s.loops]
    loops, stations, api_occupancy = [], [], []
    with World(scenario, backend=backend, output_dir=out) as world:

        def record(measurement):
            stations.append(measurement)
            loops.append(world.last_loop_readings)
            loop_api = world._backend.api.inductionloop
            api_occupancy.append([loop_api.getLastIntervalOccupancy(d) for d in ids])

        record(world.reset(seed=3))
        while not world.done:
            record(world.step([scenario.control.r_max_veh_h] * world.n_meters))
    return scenario, loops, stations, np.array(api_occupancy)


@pytest.fixture(scope="module")
def jam(tmp_path_factory):
    out = tmp_path_factory.mktemp("jam")
    scenario, loops, stations, api = _run("single:jam", out, "libsumo")
    return scenario, loops, stations, api, _file_intervals(out / STATION_E1_FILE)


def test_every_loop_and_interval_matches_sumos_e1_file(jam):
    scenario, loops, stations, _, file = jam
    ids = [d for s in scenario.stations for d in s.loops]
    n = 0
    congested = free = 0
    for readings, m in zip(loops, stations, strict=True):
        for j, loop in enumerate(ids):
            ref = file[(loop, m.t_end_s)]
            assert readings.occupancy_pct[j] == pytest.approx(ref["occupancy"], abs=0.1), loop
            assert readings.count_veh[j] == ref["count"], (loop, m.t_end_s)
            if ref["count"] > 0:
                assert readings.speed_m_s[j] == pytest.approx(ref["speed"], abs=0.01)
            else:
                assert np.isnan(readings.speed_m_s[j])
            congested += ref["occupancy"] > 40
            free += ref["occupancy"] < 12
            n += 1
    # every interval of the burn-in's last and the window's, for all three loops
    assert n == 3 * (scenario.control.steps + 1)
    assert congested >= 10 and free >= 3, (congested, free)


def test_station_values_aggregate_the_file(jam):
    scenario, _, stations, _, file = jam
    (station,) = scenario.stations
    for m in stations:
        refs = [file[(d, m.t_end_s)] for d in station.loops]
        counts = np.array([r["count"] for r in refs])
        assert m.occupancy_pct[0] == pytest.approx(np.mean([r["occupancy"] for r in refs]), abs=0.1)
        assert m.flow_veh_h[0] == pytest.approx(counts.sum() * 3600 / m.interval_s)
        speeds = np.array([r["speed"] for r in refs])
        if counts.sum() > 0:
            expected = np.sum(counts[counts > 0] * speeds[counts > 0]) / counts.sum()
            assert m.speed_m_s[0] == pytest.approx(expected, abs=0.01)


def test_the_jam_stands_on_the_loops_where_the_interval_api_reads_low(jam):
    """The case the reading exists for: TraCI's interval occupancy misses standing vehicles."""
    scenario, loops, stations, api, file = jam
    ids = scenario.stations[0].loops
    ref = np.array([[file[(d, m.t_end_s)]["occupancy"] for d in ids] for m in stations])
    ours = np.array([r.occupancy_pct[: len(ids)] for r in loops])
    assert np.abs(ours - ref).max() < 0.1
    assert np.abs(api - ref).max() > 10.0  # the old reading, far off in the same intervals


def test_traci_backend_reads_the_same(tmp_path):
    scenario, loops, stations, _ = _run("single:jam", tmp_path, "traci", duration_s=600)
    file = _file_intervals(tmp_path / STATION_E1_FILE)
    for r, m in zip(loops, stations, strict=True):
        for j, d in enumerate(scenario.stations[0].loops):
            assert r.occupancy_pct[j] == pytest.approx(file[(d, m.t_end_s)]["occupancy"], abs=0.1)
            assert r.count_veh[j] == file[(d, m.t_end_s)]["count"]
