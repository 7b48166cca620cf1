"""Rewards by hand on a made-up interval: ``local_tts`` shares the interval's TTS among meters."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rampnet.common.errors import ConfigError
from rampnet.sim.rewards import make_reward, tts_shares
from tests.scenario_files import toy_measurement, toy_scenario


def test_local_tts_by_hand(tmp_path: Path) -> None:
    reward = make_reward("local_tts", toy_scenario(tmp_path))
    m = toy_measurement()  # TTS 4.5 veh h; ramps 360, 720, 5400 veh s; M1, M2, M3 at S1, S3, S4
    # ramps: 0.1, 0.2, 1.5 veh h; the rest 4.5 - 1.8 = 2.7 veh h, split by the occupancy of
    # S1, S3, S4 (10, 20, 15 %): 2/9, 4/9, 3/9 -> 0.6, 1.2, 0.9
    np.testing.assert_allclose(reward(m), [-0.7, -1.4, -2.4])
    assert reward(m).sum() == pytest.approx(-m.tts_veh_h)
    shared = make_reward("shared_tts", toy_scenario(tmp_path))(m)
    np.testing.assert_allclose(shared, -4.5)


def test_local_tts_without_occupancy_splits_equally_and_nan_counts_zero() -> None:
    station_of = np.array([0, 2, 3])
    empty = toy_measurement(occupancy_pct=np.zeros(4))
    np.testing.assert_allclose(tts_shares(empty, station_of), [0.1 + 0.9, 0.2 + 0.9, 1.5 + 0.9])
    nan = toy_measurement(occupancy_pct=np.array([10.0, 30.0, np.nan, 30.0]))
    np.testing.assert_allclose(tts_shares(nan, station_of), [0.1 + 0.675, 0.2, 1.5 + 2.025])
    assert tts_shares(nan, station_of).sum() == pytest.approx(4.5)


def test_local_tts_needs_no_targets_and_names_are_checked(tmp_path: Path) -> None:
    auto = toy_scenario(tmp_path, target="auto")
    assert make_reward("local_tts", auto)(toy_measurement()).shape == (3,)
    with pytest.raises(ConfigError, match="local_occupancy.*needs the per-station targets"):
        make_reward("local_occupancy", auto)
    with pytest.raises(ConfigError, match=r"unknown reward 'tts'; choose one of \['local_occ"):
        make_reward("tts", auto)
