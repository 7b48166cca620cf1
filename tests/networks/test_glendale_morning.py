"""``glendale:morning``: a free-flow hour rising into today's demand, meters dark until needed."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from rampnet import networks
from rampnet.control.episode import run_episode
from rampnet.control.specs import ControllerSpec
from rampnet.networks import glendale_morning
from rampnet.networks.check import check_network


def test_morning_builds_with_its_profile_and_activation(cache):
    path = networks.resolve("glendale:morning")
    assert path.parent.name.startswith("glendale_morning-")
    control = tomllib.loads(path.read_text())["control"]
    profile = glendale_morning.MORNING_PROFILE
    assert control["burn_in_s"] == 1800 and control["duration_s"] == 2 * 3600
    assert control["burn_in_s"] + control["duration_s"] == profile.total_s
    assert (control["activation"], control["activation_on"], control["activation_off"]) == (
        "occupancy", 12.0, 8.0)  # fmt: skip
    base = tomllib.loads(networks.resolve("glendale").read_text())["control"]
    assert "activation" not in base  # the study's scenario file keeps its table
    scenario = networks.load_scenario("glendale:morning")
    check_network(scenario)
    assert scenario.meter_ids == networks.load_scenario("glendale").meter_ids
    settings = scenario.control.activation_settings
    assert settings.off < settings.on < scenario.control.target_occupancy_pct


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_meters_are_dark_in_free_flow_and_switch_on_before_the_target(session_cache, monkeypatch):
    """ALINEA on the morning, seed 1: every meter dark through the free-flow hour (the time
    series's ``dark`` and source), and every meter that switches on does so on a reading below
    ô = 15 %, before its station passes the target."""
    monkeypatch.setenv("RAMPNET_CACHE", str(session_cache))
    scenario = networks.load_scenario("glendale:morning")
    result = run_episode(scenario, ControllerSpec.parse("alinea"), seed=1)
    target = scenario.control.target_occupancy_pct
    steps_per_hour = int(3600 / scenario.control.interval_s)
    metered = [m for m in result.measurements if m.k is not None and m.k >= 0]
    dark = np.array([m.dark for m in metered])
    assert dark[:steps_per_hour].all(), "a meter ran in the free-flow hour"
    sources = np.array(result.sources)
    assert (sources[:steps_per_hour] == "dark").all()
    station_of = [scenario.station_ids.index(m.station) for m in scenario.meters]
    by_k = {m.k: m for m in result.measurements if m.k is not None}
    switched = 0
    for j, i in enumerate(station_of):
        for row in range(1, len(metered)):
            if dark[row - 1, j] and not dark[row, j]:  # switched on by the reading before
                reading = by_k[metered[row].k - 1].occupancy_pct[i]
                assert reading < target, (scenario.meter_ids[j], metered[row].k, reading)
                switched += 1
    assert switched >= 1  # today's demand at the end calls for metering
