"""Linear MPC (DMD-MPC): optimality against an independent bounded least-squares solve, KKT."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from rampnet.common.errors import ConfigError
from rampnet.coordinator.mpc import SQPMPC, LinearMPC, MPCConfig, MPCStatus
from rampnet.coordinator.mpc.synthetic import AffineModel, corridor_model


def _linear_model() -> AffineModel:
    """3 stations in a line, 3 meters: stable, states well inside [0, 80] for every rate."""
    a = np.array([[0.55, 0.0, 0.05], [0.2, 0.5, 0.05], [0.0, 0.2, 0.5]])
    b = np.diag([0.01, 0.008, 0.012]) + np.array([[0, 0, 0], [0.002, 0, 0], [0, 0.002, 0]])
    c = np.array([2.0, 1.5, 1.0])
    return AffineModel(a, b, c)


def _condensed(model: AffineModel, horizon: int, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x_{1..N} = gamma u + free, built by simulating unit inputs (independent of the QP code)."""
    n, m = model.b.shape

    def sim(u: np.ndarray) -> np.ndarray:
        x, out = x0, []
        for k in range(horizon):
            x = model.predict(x, u[k])
            out.append(x)
        return np.concatenate(out)

    free = sim(np.zeros((horizon, m)))
    gamma = np.column_stack(
        [sim(np.eye(horizon * m)[j].reshape(horizon, m)) - free for j in range(horizon * m)]
    )
    return gamma, free


def _reference_plan(model: AffineModel, cfg: MPCConfig, x0: np.ndarray, u_prev: np.ndarray):
    """Solve the (bound-inactive-state) MPC as a bounded least-squares problem (BVLS)."""
    n, m = model.b.shape
    n_h = cfg.horizon
    gamma, free = _condensed(model, n_h, x0)
    q = np.concatenate([np.full(n * (n_h - 1), cfg.q_weight), np.full(n, cfg.p_weight)])
    target = np.tile(np.broadcast_to(cfg.target, (n,)), n_h)
    w = np.asarray(cfg.r_weight) + cfg.du_regularisation / cfg.rate_scale**2
    w = np.broadcast_to(w, (m,))
    diff = np.eye(n_h * m) - np.eye(n_h * m, k=-m)
    d0 = np.zeros(n_h * m)
    d0[:m] = u_prev
    rows = np.vstack([np.sqrt(q)[:, None] * gamma, np.sqrt(np.tile(w, n_h))[:, None] * diff])
    rhs = np.concatenate([np.sqrt(q) * (target - free), np.sqrt(np.tile(w, n_h)) * d0])
    sol = lsq_linear(rows, rhs, bounds=(cfg.r_min, cfg.r_max), method="bvls", tol=1e-14)
    u = sol.x
    ww = np.tile(w, n_h)
    cost = float(np.sum(q * (gamma @ u + free - target) ** 2) + np.sum(ww * (diff @ u - d0) ** 2))
    return u.reshape(n_h, m), cost, (gamma, free, q, target, diff, d0, ww)


@pytest.mark.parametrize("formulation", ["sparse", "condensed"])
@pytest.mark.parametrize("seed", range(6))
def test_linear_mpc_matches_direct_qp(formulation: str, seed: int) -> None:
    model = _linear_model()
    rng = np.random.default_rng(seed)
    cfg = MPCConfig(horizon=4, r_weight=2e-5, target=15.0, formulation=formulation)
    tight = replace(cfg, osqp_eps_abs=1e-8, osqp_eps_rel=1e-8, osqp_polish=True)
    x0 = rng.uniform(5.0, 40.0, 3)
    u_prev = rng.uniform(200.0, 1800.0, 3)
    u_ref, cost_ref, _ = _reference_plan(model, cfg, x0, u_prev)
    res = LinearMPC(model, tight).solve(x0, u_prev)
    assert res.status is MPCStatus.OPTIMAL
    assert res.max_violation == 0.0
    assert res.merit == pytest.approx(cost_ref, rel=1e-7, abs=1e-8)
    np.testing.assert_allclose(res.u_plan, u_ref, atol=0.05)  # veh/h
    default = LinearMPC(model, cfg).solve(x0, u_prev)  # default OSQP accuracy
    assert default.merit == pytest.approx(cost_ref, rel=2e-4)
    np.testing.assert_allclose(default.u_plan, u_ref, atol=5.0)


@pytest.mark.parametrize("seed", range(4))
def test_linear_mpc_kkt_with_study_weights(seed: int) -> None:
    """R = 0: check the projected gradient (KKT of the box-constrained QP) at the plan."""
    model = _linear_model()
    rng = np.random.default_rng(100 + seed)
    cfg = MPCConfig(osqp_eps_abs=1e-7, osqp_eps_rel=1e-7, osqp_polish=True)
    x0 = rng.uniform(5.0, 40.0, 3)
    u_prev = rng.uniform(200.0, 1800.0, 3)
    res = LinearMPC(model, cfg).solve(x0, u_prev)
    u = res.u_plan.ravel()
    _, cost_ref, (gamma, free, q, target, diff, d0, w) = _reference_plan(model, cfg, x0, u_prev)
    grad = 2 * gamma.T @ (q * (gamma @ u + free - target)) + 2 * diff.T @ (w * (diff @ u - d0))
    at_lo, at_hi = u <= cfg.r_min + 1e-6, u >= cfg.r_max - 1e-6
    scale = 1e-3 * (1.0 + np.abs(grad).max())
    assert np.all(np.abs(grad[~at_lo & ~at_hi]) <= scale)
    assert np.all(grad[at_lo] >= -scale)
    assert np.all(grad[at_hi] <= scale)
    assert res.merit <= cost_ref * (1 + 1e-6) + 1e-6


def test_linear_mpc_one_qp_per_step_no_refactorisation() -> None:
    model = _linear_model()
    mpc = LinearMPC(model, MPCConfig())
    x, u = np.array([30.0, 30.0, 30.0]), np.full(3, 1000.0)
    setups = []
    for _ in range(8):
        res = mpc.solve(x, u)
        assert res.iterations == 1 and res.status is MPCStatus.OPTIMAL
        setups.append(res.qp_setups)
        u = np.asarray(res.rates)
        x = model.predict(x, u) + 0.5
    assert setups[0] == 1 and sum(setups[1:]) == 0


def test_sqp_on_linear_model_agrees_with_linear_mpc() -> None:
    model = _linear_model()
    cfg = MPCConfig(r_weight=1e-5)
    x0, u_prev = np.array([35.0, 10.0, 25.0]), np.array([300.0, 1500.0, 900.0])
    lin = LinearMPC(model, cfg).solve(x0, u_prev)
    sqp = SQPMPC(model, cfg).solve(x0, u_prev)
    assert sqp.status is MPCStatus.OPTIMAL
    assert sqp.iterations <= 2
    assert sqp.merit == pytest.approx(lin.merit, rel=1e-5)
    np.testing.assert_allclose(sqp.u_plan, lin.u_plan, atol=2.0)


def test_linear_mpc_rejects_nonlinear_model() -> None:
    with pytest.raises(ConfigError, match="not affine"):
        LinearMPC(corridor_model(3))


def test_linear_mpc_vector_target() -> None:
    model = _linear_model()
    target = np.array([14.0, 18.0, 25.0])
    res = LinearMPC(model, MPCConfig(target=target, horizon=6)).solve([20.0] * 3, [900.0] * 3)
    assert res.status is MPCStatus.OPTIMAL
    np.testing.assert_allclose(res.x_pred[-1], target, atol=0.5)
