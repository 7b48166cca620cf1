"""The local-law baseline of residual control: ALINEA built as the alinea controller builds it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rampnet.agents.baseline import LocalLawBaseline, alinea_baseline
from rampnet.agents.law_spec import LawSpec
from rampnet.agents.laws import Alinea, PIAlinea
from rampnet.common.errors import ConfigError, MeasurementError, RateOutOfRangeError
from rampnet.common.rates import RateBounds
from tests.scenario_files import toy_scenario


def test_alinea_baseline_is_the_alinea_controllers_laws(tmp_path: Path) -> None:
    scenario = toy_scenario(tmp_path, target_occupancy_pct=18.0, r_min_veh_h=300.0)
    baseline = alinea_baseline(scenario)
    assert [repr(law) for law in baseline.laws] == [
        repr(law) for law in LawSpec("alinea").build_all(scenario)
    ]
    law = baseline.laws[0]
    assert isinstance(law, Alinea) and law.params.k_r == 70.0
    assert law.params.target_occupancy_pct == 18.0 and law.bounds == RateBounds(300.0, 1800.0)
    targets = [12.0, 15.0, 25.0, 18.0]
    per_station = alinea_baseline(scenario, np.array(targets))
    got = [law.params.target_occupancy_pct for law in per_station.laws]  # type: ignore[attr-defined]
    assert got == [12.0, 25.0, 18.0]  # the stations of M1, M2, M3


def test_alinea_baseline_errors(tmp_path: Path) -> None:
    auto = toy_scenario(tmp_path, target="auto")
    with pytest.raises(ConfigError, match='target = "auto"\\) needs the per-station targets'):
        alinea_baseline(auto)
    assert len(alinea_baseline(auto, [15.0] * 4)) == 3
    with pytest.raises(ConfigError, match=r"station_targets_pct must have shape \(4,\)"):
        alinea_baseline(auto, [15.0] * 3)


def test_decide_steps_every_law_and_checks_shapes() -> None:
    bounds = RateBounds(200.0, 1800.0)
    baseline = LocalLawBaseline([Alinea(bounds), PIAlinea(bounds)])
    rates, notes = baseline.decide(np.array([20.0, 20.0]), np.zeros(2), np.zeros(2),
                                   np.array([1000.0, 1000.0]))  # fmt: skip
    # ALINEA: 1000 + 70 (15 - 20); PI-ALINEA's first step has no previous occupancy: the same
    np.testing.assert_array_equal(rates, [650.0, 650.0])
    assert notes == (None, None)
    rates, _ = baseline.decide(np.array([25.0, 25.0]), np.zeros(2), np.zeros(2), rates)
    # ALINEA 650 - 700 -> 200; PI-ALINEA also subtracts K_P (25 - 20) = 175 -> 200 as well
    np.testing.assert_array_equal(rates, [200.0, 200.0])
    baseline.reset()
    with pytest.raises(MeasurementError, match=r"arrays of shape \(2,\)"):
        baseline.decide(np.zeros(3), np.zeros(2), np.zeros(2), np.full(2, 1000.0))
    with pytest.raises(RateOutOfRangeError):
        baseline.decide(np.zeros(2), np.zeros(2), np.zeros(2), np.array([1000.0, 5000.0]))
    with pytest.raises(ConfigError, match="one ControlLaw per meter"):
        LocalLawBaseline([])
