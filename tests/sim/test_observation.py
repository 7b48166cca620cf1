"""Observation layouts: ``local`` and ``neighbours``, computed by hand on a made-up interval."""

from __future__ import annotations

import numpy as np
import pytest

from rampnet.common.errors import ConfigError
from rampnet.sim.observation import (
    ObservationScales,
    agent_observation_space,
    check_observation_mode,
)
from tests.scenario_files import toy_measurement


def _scales(observation: str) -> ObservationScales:
    """Scales of ``toy_scenario``: M1 at S1, M2 at S3, M3 at S4; queue limits 30, none, 50."""
    return ObservationScales(
        station_of=np.array([0, 2, 3]),
        flow_veh_h=np.array([2000.0, 4000.0, 2000.0, 2000.0]),
        speed_m_s=np.array([30.0, 30.0, 25.0, 25.0]),
        queue_veh=np.array([30.0, 100.0, 50.0]),
        r_max_veh_h=1800.0,
        observation=observation,
        steps=10,
    )


def test_neighbours_appends_stations_meters_and_clock() -> None:
    m = toy_measurement()  # k = 4; occupancy 10, 30, 20, 15 %; queues 6, 20, 45 veh
    local, wide = _scales("local").observations(m), _scales("neighbours").observations(m)
    assert local.shape == (3, 6) and wide.shape == (3, 11) and wide.dtype == np.float32
    np.testing.assert_array_equal(wide[:, :6], local)
    np.testing.assert_allclose(local[1], [0.2, 1800 / 2000, 1.0, 0.2, 0.03, 600 / 1800],
                               rtol=1e-6)  # fmt: skip
    expected = [
        # up   down  queue before  queue after  (k + 1) / steps
        [0.0, 0.30, 0.0, 20 / 100, 0.5],  # M1 at S1: no station before it, no meter before it
        [0.30, 0.15, 6 / 30, 45 / 50, 0.5],  # M2 at S3: S2 and S4; M1 and M3
        [0.20, 0.0, 20 / 100, 0.0, 0.5],  # M3 at S4: S3, none after; M2, none after
    ]
    np.testing.assert_allclose(wide[:, 6:], expected, rtol=1e-6)
    space = agent_observation_space("neighbours")
    assert space.shape == (11,) and all(space.contains(row) for row in wide)
    assert agent_observation_space().shape == (6,)


@pytest.mark.parametrize(("k", "share"), [(-1, 0.0), (-3, 0.0), (0, 0.1), (9, 1.0)])
def test_the_clock_is_the_next_steps_share_of_the_window(k: int, share: float) -> None:
    obs = _scales("neighbours").observations(toy_measurement(k=k))
    np.testing.assert_allclose(obs[:, 10], share, rtol=1e-6)


def test_unknown_modes_are_config_errors() -> None:
    message = r"observation must be one of \['local', 'neighbours'\], got 'global'"
    for call in (lambda: check_observation_mode("global"),
                 lambda: agent_observation_space("global"),
                 lambda: _scales("global")):  # fmt: skip
        with pytest.raises(ConfigError, match=message):
            call()
    with pytest.raises(ConfigError, match="steps must be >= 1, got 0"):
        ObservationScales(np.zeros(1, int), np.ones(1), np.ones(1), np.ones(1), 1800.0, "local", 0)
