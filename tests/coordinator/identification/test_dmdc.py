"""DMDc: recovery of a known linear system, truncation, Jacobians."""

from __future__ import annotations

import numpy as np
import pytest

from rampnet.common.errors import ConfigError, ModelError
from rampnet.coordinator.identification.dataset import Dataset, Trajectory
from rampnet.coordinator.identification.dmdc import DMDcConfig, DMDcModel
from rampnet.coordinator.model import DynamicsModel
from tests.coordinator.helpers import finite_difference_jacobians

A = np.array([[0.8, 0.05, 0.0], [0.1, 0.75, 0.05], [0.0, 0.1, 0.85]])
B = np.array([[0.004, 0.0], [0.001, 0.003], [0.0, 0.002]])  # % per veh/h
C = np.array([1.0, 0.5, 0.2])


def _linear_data(seeds, steps: int = 30, affine: bool = True) -> Dataset:
    trajs = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        x = np.empty((steps, 3))
        x[0] = rng.uniform(5, 30, 3)
        u = rng.uniform(200, 1800, (steps - 1, 2))
        for k in range(steps - 1):
            x[k + 1] = A @ x[k] + B @ u[k] + (C if affine else 0.0)
        trajs.append(
            Trajectory(
                x=x,
                u=u,
                flow=np.ones_like(x),
                station_ids=("S1", "S2", "S3"),
                meter_ids=("M1", "M2"),
                interval_s=120.0,
                scenario="lin",
                controller="random",
                seed=seed,
            )
        )
    return Dataset(tuple(trajs))


def test_recovers_known_a_b_c() -> None:
    model = DMDcModel.fit(_linear_data(range(4)))
    assert isinstance(model, DynamicsModel)
    np.testing.assert_allclose(model.a, A, atol=1e-9)
    np.testing.assert_allclose(model.b, B, atol=1e-11)
    np.testing.assert_allclose(model.c, C, atol=1e-8)
    assert model.fit_info["rank"] == 6


def test_linear_without_constant() -> None:
    model = DMDcModel.fit(_linear_data(range(3), affine=False), DMDcConfig(affine=False))
    np.testing.assert_allclose(model.a, A, atol=1e-9)
    np.testing.assert_allclose(model.b, B, atol=1e-11)
    assert np.all(model.c == 0)


def test_rank_truncation() -> None:
    model = DMDcModel.fit(_linear_data(range(4)), DMDcConfig(rank=3))
    assert model.fit_info["rank"] == 3
    g = np.hstack([model.a, model.b * 10, model.c[:, None]])
    assert np.linalg.matrix_rank(g, tol=1e-9) == 3


def test_pairs_stay_within_trajectories() -> None:
    # exact recovery from runs that start anywhere: no pair joins two runs
    model = DMDcModel.fit(_linear_data(range(10, 13), steps=8))
    np.testing.assert_allclose(model.a, A, atol=1e-8)


def test_jacobians_and_predict(rng) -> None:
    model = DMDcModel.fit(_linear_data(range(3)))
    x, u = rng.uniform(5, 30, 3), rng.uniform(200, 1800, 2)
    a, b = model.jacobians(x, u)
    a_fd, b_fd = finite_difference_jacobians(model, x, u)
    np.testing.assert_allclose(a, a_fd, atol=1e-8)
    np.testing.assert_allclose(b, b_fd, atol=1e-10)
    np.testing.assert_allclose(model.predict(x, u), A @ x + B @ u + C, atol=1e-8)
    batch = model.predict_many(np.vstack([x, x]), np.vstack([u, u]))
    np.testing.assert_allclose(batch[1], model.predict(x, u), rtol=1e-12)
    with pytest.raises(ModelError, match="expected x of shape"):
        model.predict(x[:2], u)


def test_config_and_shape_errors() -> None:
    with pytest.raises(ConfigError, match="rank"):
        DMDcConfig(rank=0)
    with pytest.raises(ConfigError, match="u_scale"):
        DMDcConfig(u_scale=-1.0)
    with pytest.raises(ModelError, match="DMDc b has shape"):
        DMDcModel(("S1",), ("M1",), np.eye(1), np.zeros((1, 2)), np.zeros(1))
