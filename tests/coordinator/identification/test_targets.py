"""Critical occupancy from a fundamental diagram, with fallback."""

from __future__ import annotations

import numpy as np
import pytest

from rampnet.common.errors import ConfigError, ModelError
from rampnet.coordinator.identification.dataset import Dataset, Trajectory
from rampnet.coordinator.identification.targets import (
    TargetConfig,
    estimate_targets,
    fit_triangular_fd,
    target_vector,
    targets_from_dicts,
)


def _fd(occ: np.ndarray, critical: float, capacity: float = 6000.0, jam: float = 85.0):
    return np.where(
        occ <= critical,
        capacity / critical * occ,
        capacity - capacity / (jam - critical) * (occ - critical),
    )


def _dataset(occ: np.ndarray, flow: np.ndarray, runs: int = 3) -> Dataset:
    trajs = []
    per = occ.shape[0] // runs
    for r in range(runs):
        sl = slice(r * per, (r + 1) * per)
        trajs.append(
            Trajectory(
                x=occ[sl],
                u=np.full((per - 1, 1), 600.0),
                flow=flow[sl],
                station_ids=tuple(f"S{i + 1}" for i in range(occ.shape[1])),
                meter_ids=("M1",),
                interval_s=120.0,
                scenario="fd",
                controller="alinea",
                seed=r,
            )
        )
    return Dataset(tuple(trajs))


def test_recovers_critical_occupancy_with_noise() -> None:
    rng = np.random.default_rng(3)
    n = 240
    occ = np.column_stack([rng.uniform(2, 45, n), rng.uniform(3, 40, n)])
    flow = np.column_stack([_fd(occ[:, 0], 18.0), _fd(occ[:, 1], 13.0)])
    flow = np.maximum(flow + rng.normal(0, 150, flow.shape), 0.0)
    targets = estimate_targets(_dataset(occ, flow))
    for target, truth in zip(targets, (18.0, 13.0), strict=True):
        assert target.source == "fd", target.reason
        assert target.target_pct == pytest.approx(truth, abs=0.6)
        assert target.ci_low_pct <= truth + 0.3 and truth - 0.3 <= target.ci_high_pct
        assert target.ci_high_pct - target.ci_low_pct < 3.0
        assert target.fd.capacity_veh_h == pytest.approx(6000.0, rel=0.05)
    np.testing.assert_allclose(
        target_vector(targets, ["S2", "S1"]), [targets[1].target_pct, targets[0].target_pct]
    )
    back = targets_from_dicts([t.to_dict() for t in targets])
    assert back == targets


def test_falls_back_in_free_flow() -> None:
    rng = np.random.default_rng(4)
    n = 240
    occ = rng.uniform(2, 12, (n, 1))
    flow = np.maximum(_fd(occ, 18.0) + rng.normal(0, 150, occ.shape), 0.0)
    (target,) = estimate_targets(_dataset(occ, flow), TargetConfig(fallback_pct=16.0))
    assert target.source == "fallback"
    assert target.target_pct == 16.0
    assert "congestion" in target.reason or "does not fall" in target.reason


def test_falls_back_on_few_samples_or_wide_interval() -> None:
    rng = np.random.default_rng(5)
    occ = rng.uniform(2, 45, (12, 1))
    flow = _fd(occ, 18.0)
    (target,) = estimate_targets(_dataset(occ, flow, runs=2))
    assert target.source == "fallback" and "only 12 samples" in target.reason
    occ = rng.uniform(2, 45, (240, 1))
    noisy = np.maximum(_fd(occ, 18.0) + rng.normal(0, 1000, occ.shape), 0.0)
    (target,) = estimate_targets(_dataset(occ, noisy), TargetConfig(max_ci_width_pct=0.5))
    assert target.source == "fallback" and target.target_pct == 15.0
    assert "wider than 0.5 %" in target.reason
    assert target.ci_low_pct < 18.0 < target.ci_high_pct


def test_fit_and_config_errors() -> None:
    fd = fit_triangular_fd(np.array([5.0, 10.0, 20.0, 30.0]), np.array([1000.0, 2000, 1800, 900]))
    assert 9.0 <= fd.critical_pct <= 20.0 and fd.congested_slope > 0
    with pytest.raises(ModelError, match=">= 3"):
        fit_triangular_fd(np.array([1.0]), np.array([1.0]))
    with pytest.raises(ConfigError, match="fallback_pct"):
        TargetConfig(fallback_pct=0)
    with pytest.raises(ConfigError, match="ci_level"):
        TargetConfig(ci_level=1.5)
    with pytest.raises(ModelError, match="no target for station"):
        target_vector([], ["S1"])
