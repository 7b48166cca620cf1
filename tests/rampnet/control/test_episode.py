"""The in-process runner: burn-in dark, under the controller's law, or under ALINEA."""

from __future__ import annotations

import numpy as np
import pytest

from rampnet.common.errors import ScenarioError
from rampnet.control.episode import run_episode
from rampnet.control.specs import ControllerSpec
from rampnet.networks import load_scenario
from rampnet.results.frames import timeseries_frame
from tests.scenario_files import scenario_copy


@pytest.fixture(scope="module")
def runs():
    base = load_scenario("single").with_control(burn_in_s=480.0, duration_s=360.0)
    spec = ControllerSpec.parse("fixed:600")
    return {mode: run_episode(base.with_control(burn_in=mode), spec, seed=4)
            for mode in ("dark", "law")}  # fmt: skip


def test_law_burn_in_meters_from_the_second_interval(runs) -> None:
    law = runs["law"]
    assert [m.k for m in law.measurements] == list(range(-4, 3))
    first, *burn_in = [m for m in law.measurements if m.k < 0]
    assert first.dark.all() and first.green_share_pct[0] == 100.0
    assert len(burn_in) == 3
    for m in burn_in:
        assert not m.dark.any() and m.rate_veh_h[0] == 600.0
        assert m.green_share_pct[0] == pytest.approx(600 * 2 / 36, abs=1.0)
    assert len(law.sources) == len(law.measurements) - 1
    ts = timeseries_frame([law])
    meter = ts[ts["element"] == "meter"].set_index("k")["source"]
    assert meter.loc[-4] == "dark" and set(meter.loc[-3:]) == {"local"}


def test_dark_burn_in_keeps_the_meter_off(runs) -> None:
    dark = runs["dark"]
    assert [m.k for m in dark.measurements] == list(range(-1, 3))
    assert dark.measurements[0].dark.all()
    # metering during the burn-in holds the ramp's vehicles back: the queue at the start of
    # the window is longer than after a dark burn-in
    law = runs["law"]
    assert law.measurements[3].queue_veh[0] > dark.measurements[0].queue_veh[0]
    assert np.all([not m.dark.any() for m in dark.measurements[1:]])


def test_burn_in_mode_is_checked() -> None:
    with pytest.raises(ScenarioError, match="burn_in must be one of .*'alinea'.*, got 'on'"):
        load_scenario("single").with_control(burn_in="on")


@pytest.fixture(scope="module")
def alinea_start():
    """The study's start: ALINEA through the burn-in, then the controller."""
    base = load_scenario("single").with_control(burn_in_s=480.0, duration_s=360.0)
    return {
        (mode, label): run_episode(base.with_control(burn_in=mode), ControllerSpec.parse(label), 4)
        for mode, label in (("alinea", "fixed:600"), ("alinea", "alinea"), ("law", "alinea"))
    }


def test_alinea_burn_in_meters_with_alinea_then_hands_over(alinea_start) -> None:
    fixed = alinea_start[("alinea", "fixed:600")]
    law_alinea = alinea_start[("law", "alinea")]
    assert [m.k for m in fixed.measurements] == list(range(-4, 3))
    assert fixed.measurements[0].dark.all()
    # the burn-in's metered intervals are ALINEA's, rate for rate, whatever the controller
    burn = [m.rate_veh_h[0] for m in fixed.measurements if -4 < m.k < 0]
    assert burn == [m.rate_veh_h[0] for m in law_alinea.measurements if -4 < m.k < 0]
    assert burn != [600.0] * 3
    # from k = 0 the controller's own rates
    assert [m.rate_veh_h[0] for m in fixed.measurements if m.k >= 0] == [600.0] * 3
    assert all(s == ("local",) for s in fixed.sources)
    # for ALINEA itself the study's start is the law burn-in
    alinea = alinea_start[("alinea", "alinea")]
    assert alinea.metrics.tts_veh_h == law_alinea.metrics.tts_veh_h


def test_activation_darkens_meters_until_their_station_calls_for_them() -> None:
    """single's station passes 14 % in the hour: with on = 14 %, off = 10 % the meter starts
    dark and switches by the hysteresis of its own readings; the law decides throughout."""
    scenario = load_scenario("single").with_control(
        burn_in_s=240, duration_s=1800, activation="occupancy", activation_on=14.0,
        activation_off=10.0,
    )  # fmt: skip
    result = run_episode(scenario, ControllerSpec.parse("alinea"), seed=4)
    ms = result.measurements
    state, expected = False, []
    for m in ms[:-1]:  # reading k sets interval k + 1
        occ = m.occupancy_pct[0]
        state = occ >= 14.0 if not state else not occ < 10.0
        expected.append(not state)
    dark = [bool(m.dark[0]) for m in ms[1:]]
    assert dark == expected and any(dark) and not all(dark)
    assert [s[0] == "dark" for s in result.sources] == expected
    for m in ms[1:]:
        if m.dark[0]:  # all green, reported as r_max
            assert m.green_share_pct[0] == 100.0 and m.rate_veh_h[0] == 1800.0


def _zone_m1(data: dict) -> None:
    """corridor:2 with M1 switched by its station S1 and the next one downstream, S2."""
    data["control"].update(burn_in_s=360, duration_s=960, activation="occupancy",
                           activation_on=15.0, activation_off=14.5)  # fmt: skip
    data["meters"][0]["activation_stations"] = ["S2"]


def test_a_meters_zone_switches_it_by_the_largest_reading_of_its_stations(tmp_path) -> None:
    """M1 by the larger of S1's and S2's readings, M2 by its own station's: the hysteresis
    replayed by hand on the run's readings gives every step's ``dark``."""
    scenario = load_scenario(scenario_copy(tmp_path, "corridor:2", _zone_m1))
    assert scenario.activation_zones == ((0, 1), (1,))
    result = run_episode(scenario, ControllerSpec.parse("alinea"), seed=3)
    ms = result.measurements
    state, expected = [False, False], []
    for m in ms[:-1]:  # reading k sets interval k + 1
        row = []
        for j, zone in enumerate(((0, 1), (1,))):
            reading = max(m.occupancy_pct[i] for i in zone)
            state[j] = reading >= 15.0 if not state[j] else not reading < 14.5
            row.append(not state[j])
        expected.append(row)
    np.testing.assert_array_equal([m.dark for m in ms[1:]], expected)
    assert [[s == "dark" for s in step] for step in result.sources] == expected
