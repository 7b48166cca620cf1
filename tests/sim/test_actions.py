"""Action modes: settings and their errors, the residual map, ALINEA plus residual (no SUMO)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rampnet.agents.baseline import alinea_baseline
from rampnet.agents.law_spec import LawSpec
from rampnet.agents.laws import LocalMeasurement
from rampnet.common.errors import ConfigError, RateOutOfRangeError
from rampnet.sim.actions import ActionSettings, ResidualActions, residual_rates
from tests.scenario_files import toy_measurement, toy_scenario


def test_settings_default_to_rate_and_validate_mode_and_scale() -> None:
    assert ActionSettings() == ActionSettings("rate", 400.0) and not ActionSettings().residual
    assert ActionSettings("residual", 250).residual_scale_veh_h == 250.0
    with pytest.raises(ConfigError, match=r"action must be one of \['rate', 'residual'\], got 'x'"):
        ActionSettings("x")
    for bad, message in [
        (0.0, "must be > 0, got 0.0"),
        (-5.0, "must be > 0, got -5.0"),
        (float("nan"), "must be finite"),
        ("big", "must be a real number, got 'big'"),
    ]:
        with pytest.raises(ConfigError, match=f"action.residual_scale_veh_h {message}"):
            ActionSettings("residual", bad)  # type: ignore[arg-type]


def test_residual_rates_clip_the_action_then_the_rate() -> None:
    rates, clipped = residual_rates(
        np.array([1000.0, 250.0, 1700.0, 900.0]),
        np.array([0.25, -0.5, 2.0, -1.0]),
        400.0,
        200.0,
        1800.0,
    )
    # 1000 + 100; 250 - 200 -> 200 (bound); 1700 + 400 (action clipped to 1) -> 1800; 900 - 400
    np.testing.assert_array_equal(rates, [1100.0, 200.0, 1800.0, 500.0])
    np.testing.assert_array_equal(clipped, [False, False, True, False])
    with pytest.raises(RateOutOfRangeError, match="NaN"):
        residual_rates(np.array([1000.0]), np.array([np.nan]), 400.0, 200.0, 1800.0)
    with pytest.raises(RateOutOfRangeError, match=r"expected \(2,\) residual actions"):
        residual_rates(np.array([1000.0, 900.0]), np.array([0.0]), 400.0, 200.0, 1800.0)


def test_zero_residual_is_alinea_at_each_meters_station(tmp_path: Path) -> None:
    scenario = toy_scenario(tmp_path)  # M1 at S1, M2 at S3, M3 at S4; ô = 15 %
    residual = ResidualActions(scenario, alinea_baseline(scenario), 400.0)
    residual.reset()
    m = toy_measurement()  # occupancy S1..S4 = 10, 30, 20, 15 %; applied 1800, 600, 200 veh/h
    baseline = residual.baseline_rates(m)
    # 1800 + 70 (15 - 10) -> 1800 (r_max); 600 + 70 (15 - 20) = 250; 200 + 70 (15 - 15) = 200
    np.testing.assert_array_equal(baseline.rates_veh_h, [1800.0, 250.0, 200.0])
    assert baseline.notes == (None, None, None)
    rates, clipped = residual.rates(baseline, np.zeros(3))
    np.testing.assert_array_equal(rates, baseline.rates_veh_h)
    rates, _ = residual.rates(baseline, np.array([-0.5, 0.5, 1.0]))
    np.testing.assert_array_equal(rates, [1600.0, 450.0, 600.0])
    # each meter's rate is what its own ALINEA law object gives for its own station
    laws = LawSpec("alinea").build_all(scenario)
    for i, (law, s) in enumerate(zip(laws, [0, 2, 3], strict=True)):
        local = LocalMeasurement(m.occupancy_pct[s], m.flow_veh_h[s], m.queue_veh[i])
        assert law.decide(local, m.rate_veh_h[i]).rate_veh_h == baseline.rates_veh_h[i]


def test_per_station_targets_and_held_rates(tmp_path: Path) -> None:
    scenario = toy_scenario(tmp_path)
    residual = ResidualActions(scenario, alinea_baseline(scenario, [12.0, 15.0, 25.0, 18.0]), 400)
    baseline = residual.baseline_rates(toy_measurement())
    # M2 tracks S3's 25 %: 600 + 70 (25 - 20) = 950; M3 tracks S4's 18 %: 200 + 70 · 3 = 410
    np.testing.assert_array_equal(baseline.rates_veh_h, [1800.0, 950.0, 410.0])
    bad = toy_measurement(occupancy_pct=np.array([10.0, 30.0, np.nan, 15.0]))
    held = residual.baseline_rates(bad)
    assert held.rates_veh_h[1] == 600.0 and "occupancy_pct=nan" in (held.notes[1] or "")


def test_baseline_must_have_one_law_per_meter(tmp_path: Path) -> None:
    scenario = toy_scenario(tmp_path)
    other = toy_scenario(tmp_path / "..", duration_s=600)
    assert len(alinea_baseline(other)) == 3
    short = alinea_baseline(scenario)
    short.laws.pop()
    with pytest.raises(ConfigError, match="baseline has 2 laws, scenario 'toy' has 3 meters"):
        ResidualActions(scenario, short, 400.0)
    with pytest.raises(ConfigError, match="residual_scale_veh_h must be > 0, got -1.0"):
        ResidualActions(scenario, alinea_baseline(scenario), -1.0)
