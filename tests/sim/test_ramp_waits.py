"""Per-vehicle ramp waits against SUMO's own output: vehroute exit times and tripinfo."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from rampnet.networks import load_scenario
from rampnet.sim.world import World

_OUTPUTS = [
    "--vehroute-output", "vehroutes.xml", "--vehroute-output.exit-times", "true",
    "--vehroute-output.write-unfinished", "true",
    "--tripinfo-output", "tripinfo.xml", "--tripinfo-output.write-unfinished", "true",
]  # fmt: skip


def _sumo_waits(out: Path, edges: tuple[str, ...], window: tuple[float, float]) -> dict:
    """Each ramp vehicle's wait from SUMO's files: from its planned departure (depart minus
    tripinfo's departDelay) to its exit time of its last queue edge, for exits in [t0, t1)."""
    delay = {
        t.get("id"): float(t.get("departDelay")) for t in ET.parse(out / "tripinfo.xml").getroot()
    }
    waits = {}
    for vehicle in ET.parse(out / "vehroutes.xml").getroot().iter("vehicle"):
        route = vehicle.find("route")
        names, exits = route.get("edges").split(), route.get("exitTimes")
        if names[0] not in edges or exits is None:
            continue
        last = max(i for i, e in enumerate(names) if e in edges)
        times = [float(x) for x in exits.split()]
        if last < len(times) and window[0] <= times[last] < window[1]:
            start = float(vehicle.get("depart")) - delay[vehicle.get("id")]
            waits[vehicle.get("id")] = times[last] - start
    return waits


@pytest.mark.parametrize(("rate", "queued"), [(300.0, True), (1800.0, False)])
def test_waits_are_sumos_in_congestion_and_free_flow(
    tmp_path: Path, rate: float, queued: bool
) -> None:
    scenario = load_scenario("single").with_control(burn_in_s=240, duration_s=960)
    with World(scenario, output_dir=tmp_path, sumo_args=_OUTPUTS) as world:
        world.reset(seed=3)
        t0 = world.time_s
        mine, waits, last = {}, [], None
        while not world.done:
            last = world.step([rate])
            waits.append(last.ramp_waits_s[0])
            mine |= {vid: end - start for vid, start, end in world.last_ramp_waits[0]}
        t1 = world.time_s
    sumo = _sumo_waits(tmp_path, scenario.meters[0].queue_edges, (t0, t1))
    assert set(mine) == set(sumo) and len(sumo) > 50
    # SUMO writes times with two decimals
    np.testing.assert_allclose([mine[v] for v in sumo], list(sumo.values()), atol=0.006)
    np.testing.assert_allclose(np.sort(np.concatenate(waits)), np.sort(list(mine.values())))
    if queued:  # a standing queue: waits of minutes, the oldest still on the ramp too
        assert np.median(list(sumo.values())) > 120 and last.oldest_wait_s[0] > 120
    else:  # free flow: the drive along the ramp, well under a minute
        assert np.median(list(sumo.values())) < 60


def test_waits_are_sumos_at_every_meter_of_the_bottleneck(tmp_path: Path) -> None:
    """Four meters whose queues reach back onto their arterial streets (three queue edges each)."""
    scenario = load_scenario("bottleneck").with_control(burn_in_s=600, duration_s=840)
    with World(scenario, output_dir=tmp_path, sumo_args=_OUTPUTS) as world:
        world.reset(seed=5)
        t0, mine = world.time_s, [{} for _ in scenario.meters]
        while not world.done:
            world.step([600.0] * len(scenario.meters))
            for i, done in enumerate(world.last_ramp_waits):
                mine[i] |= {vid: end - start for vid, start, end in done}
        t1 = world.time_s
    for i, meter in enumerate(scenario.meters):
        sumo = _sumo_waits(tmp_path, meter.queue_edges, (t0, t1))
        assert set(mine[i]) == set(sumo) and len(sumo) > 20, meter.id
        np.testing.assert_allclose([mine[i][v] for v in sumo], list(sumo.values()), atol=0.006)
