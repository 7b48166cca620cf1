"""The case-study scenario for its full 1.5 h (slow): with the meters dark it congests."""

from __future__ import annotations

import numpy as np
import pytest

from rampnet.networks import load_scenario
from rampnet.sim.metrics import run_metrics
from rampnet.sim.world import World


def test_glendale_layout() -> None:
    scenario = load_scenario("glendale")
    assert scenario.station_ids == (
        "CA-134E #1", "CA-134E #2", "CA-134E #3", "I-5N #1", "I-5N #2",
        "CA-2S #1", "CA-2S #2", "CA-2S #3",
    )  # fmt: skip
    assert set(scenario.meter_ids) == {
        "CA-134E OR #1", "CA-134E OR #2", "CA-134E OR #3", "I-5N OR #2", "CA-2S OR #1",
        "CA-2S OR #2",
    }  # fmt: skip
    c = scenario.control
    assert (c.burn_in_s, c.duration_s, c.interval_s) == (1800, 3600, 120)


@pytest.mark.slow
def test_no_control_congests_over_the_run() -> None:
    scenario = load_scenario("glendale")
    with World(scenario) as world:
        history = [world.reset(seed=1)]
        while not world.done:
            history.append(world.step(np.full(world.n_meters, 1800.0)))
    window = [m for m in history if m.k >= 0]
    half = len(window) // 2
    target = scenario.control.target_occupancy_pct
    dev = [np.mean(np.abs(m.occupancy_pct - target)) for m in window]
    tts = [m.tts_veh_h for m in window]
    assert np.mean(dev[half:]) > np.mean(dev[:half])
    assert np.mean(tts[half:]) > np.mean(tts[:half])
    metrics = run_metrics(history, scenario.station_ids, scenario.meter_ids, target)
    assert metrics.summary()["mean_occ_dev_pct"] > 10
