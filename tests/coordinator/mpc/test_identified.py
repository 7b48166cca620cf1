"""The MPC on identified models: SINDYc/DMDc expose what the SQP and the IPOPT reference need."""

from __future__ import annotations

import numpy as np
import pytest

from rampnet.coordinator.identification.dmdc import DMDcModel
from rampnet.coordinator.identification.sindyc import SINDYcConfig, SINDYcModel
from rampnet.coordinator.identification.synthetic import CorridorConfig, corridor_dataset
from rampnet.coordinator.mpc import SQPMPC, LinearMPC, MPCConfig


@pytest.fixture(scope="module")
def dataset():
    return corridor_dataset(CorridorConfig(n=8), range(12))


@pytest.fixture(scope="module")
def sindyc(dataset) -> SINDYcModel:
    """The study's pipeline with normalised columns: a strongly nonlinear fitted model."""
    return SINDYcModel.fit(dataset, SINDYcConfig.study(normalize_columns=True))


@pytest.fixture(scope="module")
def sindyc_default(dataset) -> SINDYcModel:
    """The default (tuned, ridge-regularised) pipeline."""
    return SINDYcModel.fit(dataset, SINDYcConfig())


def _points(dataset, count: int, seed: int):
    """(x, u) pairs drawn from the recorded trajectories, where the model was fitted."""
    rng = np.random.default_rng(seed)
    pairs = [(t.x[k], t.u[k]) for t in dataset.trajectories for k in range(len(t.u))]
    return [pairs[i] for i in rng.choice(len(pairs), size=count, replace=False)]


@pytest.mark.parametrize("kind", ["sindyc", "dmdc"])
def test_casadi_step_equals_predict_and_sparsity_covers_jacobians(kind, dataset, sindyc) -> None:
    ca = pytest.importorskip("casadi", reason="CasADi (test extra) is not installed")
    model = sindyc if kind == "sindyc" else DMDcModel.fit(dataset)
    n, m = len(model.station_ids), len(model.meter_ids)
    xs, us = ca.MX.sym("x", n), ca.MX.sym("u", m)
    step = ca.Function("step", [xs, us], [model.casadi_step(xs, us)])
    mask_a, mask_b = model.jacobian_sparsity()
    for x, u in _points(dataset, 5, 1):
        np.testing.assert_allclose(np.asarray(step(x, u)).ravel(), model.predict(x, u),
                                   rtol=1e-10, atol=1e-10)  # fmt: skip
        a, b = model.jacobians(x, u)
        assert not np.any(a[~mask_a]) and not np.any(b[~mask_b])


@pytest.mark.xfail(
    strict=True,
    reason="known shortfall (issue 5, open): this strongly nonlinear fitted SINDYc model has "
    "many local optima; with multiple shooting and the multi-start the SQP is within 1 % of "
    "IPOPT or lower on 38 of these 50 states (lower on 36), but up to 2.34x its objective on the "
    "rest (IPOPT itself, started elsewhere, lands in other optima too); the bar is 1 % on all",
)
def test_sqp_on_sindyc_within_one_percent_of_ipopt(dataset, sindyc) -> None:
    _sqp_within_one_percent_of_ipopt(dataset, sindyc)


def test_sqp_on_default_sindyc_within_one_percent_of_ipopt(dataset, sindyc_default) -> None:
    _sqp_within_one_percent_of_ipopt(dataset, sindyc_default)


def _sqp_within_one_percent_of_ipopt(dataset, sindyc) -> None:
    pytest.importorskip("casadi", reason="CasADi (test extra) is not installed")
    from rampnet.coordinator.mpc.reference import IpoptMPC

    config = MPCConfig()
    sqp, ipopt = SQPMPC(sindyc, config), IpoptMPC.from_model(sindyc, config)
    # the QP's own rates, not the clipped plan, against the bounds (tolerance: test_recorded.py)
    slack = (config.osqp_eps_abs + 100.0 * config.osqp_eps_rel) * config.rate_scale
    worse = []
    for x0, u_prev in _points(dataset, 50, 7):
        a, b = sqp.solve(x0, u_prev, warm=False), ipopt.solve(x0, u_prev, warm=False)
        qp_rates = sqp.last_qp_rates
        assert a.ok and qp_rates is not None
        assert qp_rates.min() >= config.r_min - slack and qp_rates.max() <= config.r_max + slack
        worse.append(a.objective / max(b.objective, 1e-9))
    assert max(worse) <= 1.01, f"SQP objective above IPOPT's by {max(worse) - 1:.2%}"


def test_linear_mpc_takes_a_dmdc_model(dataset) -> None:
    model = DMDcModel.fit(dataset)
    result = LinearMPC(model, MPCConfig()).solve(np.full(8, 30.0), np.full(8, 900.0))
    assert result.ok and result.rates.shape == (8,)
