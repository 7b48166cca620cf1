"""The synthetic corridor generator produces valid, seed-dependent, corridor-like runs."""

from __future__ import annotations

import numpy as np
import pytest

from rampnet.common.errors import ConfigError
from rampnet.coordinator.identification.synthetic import (
    CorridorConfig,
    corridor_dataset,
    simulate_corridor,
)


def test_runs_are_valid_and_seeded() -> None:
    config = CorridorConfig(n=4, steps=20)
    a, b = simulate_corridor(config, 1), simulate_corridor(config, 2)
    assert a.x.shape == (21, 4) and a.u.shape == (20, 4) and a.flow.shape == (21, 4)
    assert not np.array_equal(a.x, b.x)
    assert np.array_equal(a.x, simulate_corridor(config, 1).x)
    assert np.all((a.u >= 200) & (a.u <= 1800))
    data = corridor_dataset(CorridorConfig(n=4, steps=30), range(6))
    occ = np.vstack([t.x for t in data])
    assert occ.max() > 20 and occ.min() < 15  # free flow and congestion both visited


def test_config_errors() -> None:
    with pytest.raises(ConfigError, match="CFL"):
        CorridorConfig(substep_s=60.0)
    with pytest.raises(ConfigError, match="controller"):
        CorridorConfig(controller="mpc")
