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

#: Measured on seed 1 (BENCHMARKS, "glendale:morning"): why the second slow test fails.
LATE_SWITCH_ON = (
    "CA-2S OR #2's station jumps from 10.9 % to 29.4 % in one interval (the CA-2 S join's queue "
    "arriving from downstream), so that meter switches on an interval after its station passed "
    "15 %; the other four switch on below it"
)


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


@pytest.fixture(scope="module")
def morning_alinea(tmp_path_factory):
    """ALINEA on the morning, seed 1 (one SUMO run shared by the slow tests below)."""
    cache = tmp_path_factory.mktemp("morning-cache")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("RAMPNET_CACHE", str(cache))
        scenario = networks.load_scenario("glendale:morning")
        return scenario, run_episode(scenario, ControllerSpec.parse("alinea"), seed=1)


def _switch_ons(scenario, result) -> list[tuple[str, int, float]]:
    """(meter, k, the reading that switched it on (%)) for every dark -> running change."""
    metered = [m for m in result.measurements if m.k >= 0]
    by_k = {m.k: m for m in result.measurements}
    dark = np.array([m.dark for m in metered])
    out = []
    for j, meter in enumerate(scenario.meters):
        i = scenario.station_ids.index(meter.station)
        for row in range(1, len(metered)):
            if dark[row - 1, j] and not dark[row, j]:
                out.append((meter.id, metered[row].k, by_k[metered[row].k - 1].occupancy_pct[i]))
    return out


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_meters_are_dark_in_free_flow_and_switch_on_by_their_station(morning_alinea):
    """Every meter dark through the free-flow hour (the time series's ``dark`` and source), and
    switched on, when it is, by a reading at or above ``activation_on``."""
    scenario, result = morning_alinea
    steps_per_hour = int(3600 / scenario.control.interval_s)
    metered = [m for m in result.measurements if m.k >= 0]
    dark = np.array([m.dark for m in metered])
    assert dark[:steps_per_hour].all(), "a meter ran in the free-flow hour"
    assert (np.array(result.sources)[:steps_per_hour] == "dark").all()
    ons = _switch_ons(scenario, result)
    assert len(ons) >= 1  # today's demand at the end calls for metering
    on = scenario.control.activation_settings.on
    assert all(reading >= on for _, _, reading in ons), ons


@pytest.mark.slow
@pytest.mark.timeout(3600)
@pytest.mark.xfail(strict=True, reason=LATE_SWITCH_ON)
def test_every_meter_switches_on_before_its_station_passes_the_target(morning_alinea):
    scenario, result = morning_alinea
    target = scenario.control.target_occupancy_pct
    late = [on for on in _switch_ons(scenario, result) if on[2] >= target]
    assert not late, late
