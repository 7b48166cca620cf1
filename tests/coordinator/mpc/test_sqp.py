"""SQP-over-OSQP MPC on quadratic models: convergence, bounds, slacks, warm start, failures."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from rampnet.coordinator.mpc import SQPMPC, MPCConfig, MPCStatus, probe_sparsity
from rampnet.coordinator.mpc.problem import rollout
from rampnet.coordinator.mpc.synthetic import corridor_model, glendale_like_model
from tests.coordinator.helpers import true_model


class TwoStationModel:
    """A hand-written quadratic model with known coefficients (w = u / 10 veh/h):

    x1+ = x1 + 2 − 0.5 x1 + 0.05 w1 − 0.002 x1² + 1e-4 x1 w1
    x2+ = x2 + 1 − 0.45 x2 + 0.2 x1 + 0.04 w2 − 0.003 x2² + 2e-4 x1 x2
    """

    station_ids = ("s1", "s2")
    meter_ids = ("r1", "r2")

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x1, x2 = x
        w1, w2 = np.asarray(u) / 10.0
        return np.array([
            x1 + 2 - 0.5 * x1 + 0.05 * w1 - 0.002 * x1**2 + 1e-4 * x1 * w1,
            x2 + 1 - 0.45 * x2 + 0.2 * x1 + 0.04 * w2 - 0.003 * x2**2 + 2e-4 * x1 * x2,
        ])  # fmt: skip

    def jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x1, x2 = x
        w1, _ = np.asarray(u) / 10.0
        a = np.array([
            [0.5 - 0.004 * x1 + 1e-4 * w1, 0.0],
            [0.2 + 2e-4 * x2, 0.55 - 0.006 * x2 + 2e-4 * x1],
        ])  # fmt: skip
        b = np.array([[0.005 + 1e-5 * x1, 0.0], [0.0, 0.004]])
        return a, b

    def casadi_step(self, x, u):  # noqa: ANN001, ANN201
        import casadi as ca

        w1, w2 = u[0] / 10.0, u[1] / 10.0
        return ca.vertcat(
            x[0] + 2 - 0.5 * x[0] + 0.05 * w1 - 0.002 * x[0] ** 2 + 1e-4 * x[0] * w1,
            x[1]
            + 1
            - 0.45 * x[1]
            + 0.2 * x[0]
            + 0.04 * w2
            - 0.003 * x[1] ** 2
            + 2e-4 * x[0] * x[1],
        )


def _check_plan(res, cfg: MPCConfig, n: int, m: int) -> None:  # noqa: ANN001
    assert res.u_plan.shape == (cfg.horizon, m)
    assert res.x_pred.shape == (cfg.horizon + 1, n)
    assert res.rates.shape == (m,)
    assert np.all(res.u_plan >= cfg.r_min) and np.all(res.u_plan <= cfg.r_max)
    np.testing.assert_array_equal(res.rates, res.u_plan[0])
    assert res.solve_time > 0


def test_jacobians_of_test_models_are_right() -> None:
    rng = np.random.default_rng(0)
    for model in (TwoStationModel(), glendale_like_model(seed=2), corridor_model(6, 3, seed=1)):
        n, m = len(model.station_ids), len(model.meter_ids)
        x, u = rng.uniform(5, 60, n), rng.uniform(200, 1800, m)
        a, b = model.jacobians(x, u)
        eps = 1e-5
        a_fd = np.column_stack([(model.predict(x + eps * e, u) - model.predict(x - eps * e, u))
                                / (2 * eps) for e in np.eye(n)])  # fmt: skip
        b_fd = np.column_stack([(model.predict(x, u + eps * e) - model.predict(x, u - eps * e))
                                / (2 * eps) for e in np.eye(m)])  # fmt: skip
        np.testing.assert_allclose(a, a_fd, atol=1e-6)
        np.testing.assert_allclose(b, b_fd, atol=1e-8)


@pytest.mark.parametrize("formulation", ["sparse", "condensed"])
def test_sqp_converges_on_quadratic_model(formulation: str) -> None:
    model = TwoStationModel()
    cfg = MPCConfig(formulation=formulation, tol_model=1e-9, tol_step=1e-3, tol_decrease=1e-12)
    res = SQPMPC(model, cfg).solve([40.0, 35.0], [1500.0, 1500.0])
    assert res.status is MPCStatus.OPTIMAL, res.message
    assert 2 <= res.iterations < cfg.max_iter
    default = SQPMPC(model, replace(cfg, tol_model=1e-3)).solve([40.0, 35.0], [1500.0, 1500.0])
    assert default.status is MPCStatus.OPTIMAL
    assert default.merit == pytest.approx(res.merit, rel=1e-4)
    _check_plan(res, cfg, 2, 2)
    np.testing.assert_allclose(res.x_pred, rollout(model, np.array([40.0, 35.0]), res.u_plan))
    # a local optimum: no nearby feasible plan is better
    rng = np.random.default_rng(0)
    sqp = SQPMPC(model, cfg)
    for _ in range(50):
        u = np.clip(res.u_plan + rng.normal(0, 20, res.u_plan.shape), cfg.r_min, cfg.r_max)
        x = rollout(model, np.array([40.0, 35.0]), u)
        assert sqp.problem.merit(x[1:], u, np.array([1500.0, 1500.0])) >= res.merit - 1e-6


def test_sparse_and_condensed_agree() -> None:
    model = glendale_like_model(seed=4)
    rng = np.random.default_rng(1)
    a = SQPMPC(model, MPCConfig(formulation="sparse"))
    b = SQPMPC(model, MPCConfig(formulation="condensed"))
    for _ in range(5):
        x0, u_prev = rng.uniform(5, 70, 8), rng.uniform(200, 1800, 6)
        ra, rb = a.solve(x0, u_prev, warm=False), b.solve(x0, u_prev, warm=False)
        assert ra.ok and rb.ok
        assert ra.merit == pytest.approx(rb.merit, rel=1e-4)


def test_bounds_respected_on_random_states() -> None:
    model = glendale_like_model(seed=5)
    cfg = MPCConfig(target=np.linspace(10, 30, 8))
    mpc = SQPMPC(model, cfg)
    rng = np.random.default_rng(2)
    for _ in range(20):
        x0, u_prev = rng.uniform(0, 79, 8), rng.uniform(200, 1800, 6)
        res = mpc.solve(x0, u_prev, warm=False)
        assert res.status is MPCStatus.OPTIMAL, res.message
        _check_plan(res, cfg, 8, 6)
        assert res.max_violation <= 1e-6
        assert np.all(res.x_pred[1:] >= cfg.x_min - 1e-6)
        assert np.all(res.x_pred[1:] <= cfg.x_max + 1e-6)


def test_slack_engages_when_x0_violates_x_max() -> None:
    model = TwoStationModel()
    cfg = MPCConfig()
    # x0 violates x_max = 80 % at station 1, but x1(1) = 31.45 + 0.0595 w1 (w1 = u1 / 10 in
    # [20, 180]) lies in [32.6, 42.2] % and x2(1) = 30.18 + 0.04 w2 in [31.0, 37.4] %, and both
    # keep falling: every predicted state meets the bounds, no slack is paid.
    x0, u_prev = np.array([95.0, 20.0]), np.array([1000.0, 1000.0])
    res = SQPMPC(model, cfg).solve(x0, u_prev)
    assert res.status is MPCStatus.OPTIMAL, res.message
    _check_plan(res, cfg, 2, 2)
    assert res.max_violation == 0.0
    du = np.diff(np.vstack([u_prev, res.u_plan]), axis=0)
    regularisation = cfg.du_regularisation / cfg.rate_scale**2 * float(np.sum(du**2))
    assert res.merit == pytest.approx(res.objective + regularisation, rel=1e-12, abs=1e-12)
    # a harder case: x_max = 20 % cannot be met at stage 1 (x1(1) >= 32.6 % for any rate), so
    # the violation is at least 12.6 % and its slack costs at least rho1 * 12.6 + rho2 * 12.6²
    x_max = 20.0
    cfg2 = MPCConfig(x_max=x_max)
    res2 = SQPMPC(model, cfg2).solve(x0, u_prev)
    assert res2.status.ok
    _check_plan(res2, cfg2, 2, 2)
    least = 31.45 + 0.0595 * cfg2.r_min / 10.0 - x_max
    assert res2.max_violation >= least - 1e-9
    assert res2.merit - res2.objective >= (
        cfg2.slack_penalty * least + cfg2.slack_penalty_quadratic * least**2 - 1e-6
    )
    assert res2.rates[0] == cfg2.r_min  # the violating station's meter closes down
    best = min(SQPMPC(model, cfg2).problem.costs(rollout(model, x0, np.full((4, 2), r)),
                                                  np.full((4, 2), r), np.array([1e3, 1e3])).merit
               for r in (200.0, 1000.0, 1800.0))  # fmt: skip
    assert res2.merit <= best + 1e-6


def test_warm_start_reduces_iterations() -> None:
    model = glendale_like_model(seed=6)
    cfg = MPCConfig(r_weight=1e-4, tol_model=1e-6)  # iterate to a tight tolerance
    warm, cold = SQPMPC(model, cfg), SQPMPC(model, cfg)
    rng = np.random.default_rng(3)
    x, u = rng.uniform(15, 45, 8), np.full(6, 1000.0)
    it_warm, it_cold = [], []
    for _ in range(15):
        rw = warm.solve(x, u, warm=True)
        rc = cold.solve(x, u, warm=False)
        assert rw.ok and rc.ok
        assert rw.merit == pytest.approx(rc.merit, rel=1e-3)
        it_warm.append(rw.iterations), it_cold.append(rc.iterations)
        u = np.asarray(rw.rates)
        x = np.clip(model.predict(x, u) + rng.normal(0, 1.0, 8), 0, 100)
    assert np.mean(it_warm[1:]) < np.mean(it_cold[1:])  # SQP iterations (QPs) per step


def test_iteration_cap_gives_explicit_status_and_valid_plan() -> None:
    model = glendale_like_model(seed=7)
    cfg = MPCConfig(max_iter=1, tol_step=1e-9, tol_decrease=1e-15, tol_model=1e-15,
                    starts=(), random_starts=0)  # one run  # fmt: skip
    x0, u_prev = np.full(8, 50.0), np.full(6, 1800.0)
    res = SQPMPC(model, cfg).solve(x0, u_prev)
    assert res.status is MPCStatus.MAX_ITER
    assert res.iterations == 1
    assert res.ok  # usable, though not converged
    _check_plan(res, cfg, 8, 6)
    held = np.tile(u_prev, (cfg.horizon, 1))
    pr = SQPMPC(model, cfg).problem
    assert res.merit < pr.costs(rollout(model, x0, held), held, u_prev).merit
    full = SQPMPC(model).solve(x0, u_prev)
    assert full.status is MPCStatus.OPTIMAL and full.merit <= res.merit + 1e-9


def test_per_station_target_is_tracked() -> None:
    model = TwoStationModel()
    targets = np.array([9.0, 14.0])  # reachable: x1 in ~[6, 21] %, x2 in ~[8, 18] %
    res = SQPMPC(model, MPCConfig(target=targets, horizon=6)).solve([20.0, 20.0], [900.0] * 2)
    assert res.status is MPCStatus.OPTIMAL
    np.testing.assert_allclose(res.x_pred[-1], targets, atol=0.3)
    other_mpc = SQPMPC(model, MPCConfig(target=[14.0, 11.0], horizon=6))
    other = other_mpc.solve([20.0, 20.0], [900.0] * 2)
    np.testing.assert_allclose(other.x_pred[-1], [14.0, 11.0], atol=0.3)
    assert other.rates[0] > res.rates[0]


class _NaNModel(TwoStationModel):
    def __init__(self, where: str) -> None:
        self.where = where

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        out = super().predict(x, u)
        return out * np.nan if self.where == "predict" else out

    def jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, b = super().jacobians(x, u)
        return (a * np.nan, b) if self.where == "jacobians" else (a, b)


@pytest.mark.parametrize("where", ["predict", "jacobians"])
def test_non_finite_model_gives_solver_error_and_fallback(where: str) -> None:
    mpc = SQPMPC(_NaNModel(where), jacobian_masks=(np.ones((2, 2), bool), np.eye(2, dtype=bool)))
    u_prev = np.array([700.0, 1300.0])
    res = mpc.solve([30.0, 30.0], u_prev)
    assert res.status is MPCStatus.SOLVER_ERROR
    assert not res.ok
    assert "not finite" in res.message
    np.testing.assert_array_equal(res.rates, u_prev)  # u_prev held
    np.testing.assert_array_equal(res.u_plan, np.tile(u_prev, (4, 1)))


def test_failure_after_warm_start_falls_back_to_shifted_plan() -> None:
    model = _NaNModel("none")
    mpc = SQPMPC(model)
    first = mpc.solve([30.0, 30.0], [1000.0, 1000.0])
    assert first.ok
    model.where = "jacobians"
    res = mpc.solve([31.0, 29.0], first.rates)
    assert res.status is MPCStatus.SOLVER_ERROR
    shifted = np.vstack([first.u_plan[1:], first.u_plan[-1:]])
    np.testing.assert_allclose(res.u_plan, shifted)


class _SwitchingModel(TwoStationModel):
    """Meter 2 floods into station 1 above 1500 veh/h: A[0, 1], B[0, 1] are zero below that."""

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        out = super().predict(x, u)
        out[0] += 1e-6 * x[1] * max(u[1] - 1500.0, 0.0) ** 2
        return out

    def jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, b = super().jacobians(x, u)
        a[0, 1] = 1e-6 * max(u[1] - 1500.0, 0.0) ** 2
        b[0, 1] = 2e-6 * x[1] * max(u[1] - 1500.0, 0.0)
        return a, b


def test_sparsity_pattern_grows_when_a_jacobian_leaves_it() -> None:
    model = _SwitchingModel()
    masks = (np.array([[True, False], [True, True]]), np.eye(2, dtype=bool))
    mpc = SQPMPC(model, jacobian_masks=masks)
    first = mpc.solve([30.0, 20.0], [900.0, 900.0])  # rates go down: the masks suffice
    assert first.ok and first.qp_setups == 1
    assert not mpc._qp.mask_a[0, 1] and not mpc._qp.mask_b[0, 1]
    res = mpc.solve([10.0, 5.0], [1800.0, 1800.0], warm=False)  # linearised at u2 = 1800
    assert res.ok and res.qp_setups == 1  # set up again once, with the grown masks
    assert mpc._qp.mask_a[0, 1] and mpc._qp.mask_b[0, 1]
    full = SQPMPC(model, jacobian_masks=(np.ones((2, 2), bool), np.ones((2, 2), bool)))
    ref = full.solve([10.0, 5.0], [1800.0, 1800.0])
    assert res.merit == pytest.approx(ref.merit, rel=1e-4)
    assert mpc.solve([10.0, 5.0], [1800.0, 1800.0], warm=False).qp_setups == 0


def test_probe_sparsity_finds_the_corridor_structure() -> None:
    model = corridor_model(6, seed=0)
    mask_a, mask_b = probe_sparsity(model, MPCConfig())
    exp_a, exp_b = model.jacobian_sparsity()
    np.testing.assert_array_equal(mask_a, exp_a)
    np.testing.assert_array_equal(mask_b, exp_b)
    assert mask_a.sum() == 6 + 5 + 5  # self, upstream, downstream


def test_no_globalisation_and_setup_once() -> None:
    model = corridor_model(10, seed=3)
    cfg = MPCConfig(globalisation="none")
    mpc = SQPMPC(model, cfg)
    rng = np.random.default_rng(4)
    x, u = rng.uniform(15, 45, 10), np.full(10, 1000.0)
    setups = []
    for _ in range(6):
        res = mpc.solve(x, u)
        assert res.ok
        _check_plan(res, cfg, 10, 10)
        setups.append(res.qp_setups)
        u = np.asarray(res.rates)
        x = np.clip(model.predict(x, u) + rng.normal(0, 1.0, 10), 0, 100)
    assert setups[0] == 1 and sum(setups[1:]) == 0


def test_reset_forgets_the_warm_start() -> None:
    model = glendale_like_model(seed=8)
    mpc = SQPMPC(model)
    x0, u_prev = np.full(8, 30.0), np.full(6, 900.0)
    first = mpc.solve(x0, u_prev)
    mpc.reset()
    again = mpc.solve(x0, u_prev)
    assert again.merit == pytest.approx(first.merit, rel=1e-6)
    assert again.iterations == first.iterations


def test_sqp_on_the_known_sindyc_model() -> None:
    """The SQP on the identification tests' known sparse SINDYc system."""
    model = true_model()
    cfg = MPCConfig()
    res = SQPMPC(model, cfg).solve(np.array([30.0, 20.0, 25.0]), np.array([800.0, 800.0]))
    assert res.status is MPCStatus.OPTIMAL, res.message
    _check_plan(res, replace(cfg), 3, 2)


def test_osqp_failure_is_an_explicit_status(monkeypatch: pytest.MonkeyPatch) -> None:
    import osqp

    model = TwoStationModel()
    mpc = SQPMPC(model, MPCConfig(starts=(), random_starts=0))  # one run: no other start to try
    first = mpc.solve([30.0, 30.0], [1000.0, 1000.0])
    assert first.ok

    def broken_update(self, **kwargs):  # noqa: ANN001, ANN003, ANN202
        raise ValueError("simulated OSQP failure")

    monkeypatch.setattr(osqp.OSQP, "update", broken_update)
    res = mpc.solve([31.0, 29.0], first.rates)
    assert res.status is MPCStatus.SOLVER_ERROR
    assert "simulated OSQP failure" in res.message
    shifted = np.vstack([first.u_plan[1:], first.u_plan[-1:]])
    np.testing.assert_allclose(res.u_plan, shifted)  # the fallback plan
    monkeypatch.undo()
    again = mpc.solve([31.0, 29.0], first.rates)  # set up afresh, works again
    assert again.ok and again.qp_setups == 1


# -- second derivatives, exact Hessian -------------------------------------------------------


def test_model_curvature_kinds() -> None:
    from rampnet.coordinator.mpc.sqp import model_curvature
    from rampnet.coordinator.mpc.synthetic import AffineModel

    cfg = MPCConfig()
    two = TwoStationModel()
    masks = probe_sparsity(two, cfg)
    curv = model_curvature(two, cfg, masks)
    assert curv.kind == "constant"
    t = np.asarray(curv.tensor).T.reshape(2, 4, 4)  # t[i] = Hessian of F_i over (x1, x2, v1, v2)
    # x1+ = ... − 0.002 x1² + 1e-4 x1 w1 with w = u / 10 = 10 v (v = u / 100)
    assert t[0, 0, 0] == pytest.approx(-0.004)
    assert t[0, 0, 2] == pytest.approx(1e-3) and t[0, 2, 0] == pytest.approx(1e-3)
    assert t[1, 1, 1] == pytest.approx(-0.006) and t[1, 0, 1] == pytest.approx(2e-4)
    assert np.count_nonzero(t) == 6  # the symmetric pairs
    affine = AffineModel(np.eye(2) * 0.5, np.eye(2) * 0.01, np.ones(2))
    assert model_curvature(affine, cfg, probe_sparsity(affine, cfg)).kind == "zero"
    switching = _SwitchingModel()
    assert model_curvature(switching, cfg, probe_sparsity(switching, cfg)).kind == "varying"


@pytest.mark.parametrize("model_name", ["two", "glendale", "switching"])
def test_exact_hessian_is_the_reduced_objectives_hessian(model_name: str) -> None:
    """The condensed QP's rate Hessian with the curvature terms (before convexification) equals
    the finite-difference Hessian of the merit of the plan (states = rollout, no violation)."""
    if model_name == "two":
        model, x0, u_prev = TwoStationModel(), np.array([40.0, 35.0]), np.array([900.0, 1100.0])
    elif model_name == "glendale":
        model, x0, u_prev = glendale_like_model(seed=3), np.full(8, 30.0), np.full(6, 900.0)
    else:
        model, x0, u_prev = _SwitchingModel(), np.array([30.0, 20.0]), np.array([900.0, 1700.0])
    cfg = MPCConfig(formulation="condensed", hessian="exact", x_max=100.0)
    mpc = SQPMPC(model, cfg)
    pr, qp = mpc.problem, mpc._qp
    qp.convexify = False
    m = pr.m
    u = np.tile(u_prev, (4, 1)) + np.linspace(-100, 100, 4 * m).reshape(4, m)
    x = rollout(model, x0, u)
    assert pr.violation(x[1:]).max() == 0
    lin = mpc._linearise(x, u, x[1:])
    qp.set_dynamics(*lin)
    qp.set_u_prev(u_prev / 100)
    p = mpc._multipliers(x, lin[0], np.zeros_like(x[1:]))
    qp.set_curvature(mpc._stage_curvature(x, u, p), np.hstack([x[:-1], u / 100]))
    qp._fill()
    hess = 2.0 * (qp._gq @ qp._g) + qp._band + qp._curvature_hessian()

    def merit(v: np.ndarray) -> float:
        plan = v.reshape(4, m) * 100
        return pr.merit(rollout(model, x0, plan)[1:], plan, u_prev)

    v0, h, nv = (u / 100).ravel(), 1e-3, 4 * m
    eye = np.eye(nv) * h
    fd = np.array([[(merit(v0 + eye[i] + eye[j]) - merit(v0 + eye[i] - eye[j])
                     - merit(v0 - eye[i] + eye[j]) + merit(v0 - eye[i] - eye[j])) / (4 * h * h)
                    for j in range(nv)] for i in range(nv)])  # fmt: skip
    scale = np.abs(fd).max()
    np.testing.assert_allclose(hess, fd, atol=1e-4 * scale)
    gauss_newton = 2.0 * (qp._gq @ qp._g) + qp._band
    if model_name != "switching":  # its curvature is tiny at this point
        assert np.abs(gauss_newton - fd).max() > 1e-3 * scale  # the curvature is not negligible


@pytest.mark.parametrize("formulation", ["sparse", "condensed"])
def test_exact_hessian_finds_the_same_optimum(formulation: str) -> None:
    one = {"starts": (), "random_starts": 0, "tol_model": 1e-9, "tol_step": 1e-3}
    for model, x0, u_prev in (
        (TwoStationModel(), [40.0, 35.0], [1500.0, 1500.0]),
        (glendale_like_model(seed=3), np.full(8, 40.0), np.full(6, 900.0)),
    ):
        gn = SQPMPC(model, MPCConfig(formulation=formulation, **one)).solve(x0, u_prev)
        ex = SQPMPC(model, MPCConfig(formulation=formulation, hessian="exact", **one))
        res = ex.solve(x0, u_prev)
        assert ex.curvature is not None and ex.curvature.kind == "constant"
        assert res.status is MPCStatus.OPTIMAL, res.message
        assert res.merit == pytest.approx(gn.merit, rel=1e-5)
        _check_plan(res, ex.config, len(model.station_ids), len(model.meter_ids))


def test_exact_hessian_on_a_large_sparse_model_keeps_the_sparsity() -> None:
    model = corridor_model(30, seed=2)  # n + m = 60 > hessian_dense_max: diagonal shift
    mpc = SQPMPC(model, MPCConfig(hessian="exact", hessian_dense_max=32))
    assert not mpc._qp.curvature_mask.all()  # the model's pattern, not dense blocks
    rng = np.random.default_rng(5)
    res = mpc.solve(rng.uniform(15, 45, 30), np.full(30, 1000.0))
    ref = SQPMPC(model).solve(res.x_pred[0], np.full(30, 1000.0))
    assert res.ok and res.merit == pytest.approx(ref.merit, rel=1e-3)


# -- multiple shooting, multi-start, trust region --------------------------------------------


class ExplodingModel:
    """x+ = x + 1 + 0.05 x² − 0.025 x w (w = u / 10): unstable unless the rates are high enough;
    u_prev = 200 veh/h held blows up to ~1e7 % within four steps."""

    station_ids = ("s1", "s2")
    meter_ids = ("r1", "r2")

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        w = np.asarray(u) / 10.0
        return x + 1.0 + 0.05 * x**2 - 0.025 * x * w

    def jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w = np.asarray(u) / 10.0
        return np.diag(1.0 + 0.1 * x - 0.025 * w), np.diag(-0.0025 * x)


def test_multiple_shooting_when_the_rollout_leaves_the_physical_range() -> None:
    model, x0, u_prev = ExplodingModel(), np.array([40.0, 30.0]), np.array([200.0, 200.0])
    held = rollout(model, x0, np.tile(u_prev, (4, 1)))
    assert held.max() > 1e6
    one = {"starts": (), "random_starts": 0}
    auto = SQPMPC(model, MPCConfig(**one)).solve(x0, u_prev)
    assert auto.status is MPCStatus.OPTIMAL, auto.message
    assert "multiple shooting" in auto.message
    _check_plan(auto, MPCConfig(), 2, 2)
    np.testing.assert_allclose(auto.x_pred, rollout(model, x0, auto.u_plan))  # its own rollout
    assert auto.merit < 0.01  # the target is reachable: x1 = 15 % needs ~1060 veh/h at once
    single = SQPMPC(model, MPCConfig(shooting="single", **one)).solve(x0, u_prev)
    assert single.ok and "multiple shooting" not in single.message
    assert auto.merit <= single.merit * (1 + 1e-3)
    # a well-behaved start stays in single shooting
    calm = SQPMPC(model, MPCConfig(**one)).solve([15.0, 14.0], [330.0, 330.0])  # ~ steady
    assert calm.ok and "multiple shooting" not in calm.message


def test_multistart_only_when_the_primary_run_struggles() -> None:
    model = glendale_like_model(seed=6)
    mpc = SQPMPC(model)
    rng = np.random.default_rng(3)
    x, u = rng.uniform(15, 45, 8), np.full(6, 1000.0)
    for _ in range(5):  # well-behaved closed loop: one run, converged in a few QPs
        res = mpc.solve(x, u)
        assert res.status is MPCStatus.OPTIMAL and "best of" not in res.message
        assert res.iterations <= 3
        u = np.asarray(res.rates)
        x = np.clip(model.predict(x, u) + rng.normal(0, 1.0, 8), 0, 100)
    # forcing the multi-start (tight tolerances, primary cut after one iteration): the best of
    # all runs wins
    tight = {"tol_model": 1e-9, "tol_step": 1e-3}
    cfg = MPCConfig(starts_after=1, **tight)
    multi = SQPMPC(model, cfg).solve(x, u, warm=False)
    assert multi.ok and "best of 8" in multi.message  # primary + r_min, mid, r_max + 4 random
    assert multi.iterations > 8
    single = SQPMPC(model, MPCConfig(starts=(), random_starts=0, **tight)).solve(x, u, warm=False)
    assert multi.merit <= single.merit * (1 + 1e-4)
    _check_plan(multi, cfg, 8, 6)
    again = SQPMPC(model, cfg).solve(x, u, warm=False)  # deterministic (seeded random plans)
    np.testing.assert_array_equal(again.u_plan, multi.u_plan)


def test_trust_region_globalisation() -> None:
    for model, x0, u_prev in (
        (TwoStationModel(), [40.0, 35.0], [1500.0, 1500.0]),
        (glendale_like_model(seed=4), np.full(8, 50.0), np.full(6, 300.0)),
    ):
        ls = SQPMPC(model, MPCConfig(starts=(), random_starts=0)).solve(x0, u_prev)
        cfg = MPCConfig(globalisation="trust_region", trust_radius=200.0, starts=(),
                        random_starts=0)  # fmt: skip
        tr = SQPMPC(model, cfg).solve(x0, u_prev)
        assert tr.status is MPCStatus.OPTIMAL, tr.message
        assert tr.merit == pytest.approx(ls.merit, rel=1e-3)
        _check_plan(tr, cfg, len(model.station_ids), len(model.meter_ids))
    # One iteration from u_prev held: the optimum lies ~1300 veh/h away, the step stops at the
    # trust region's edge (50 veh/h).
    u_prev = np.array([1500.0, 1500.0])
    cfg = MPCConfig(globalisation="trust_region", trust_radius=50.0, max_iter=1, starts=(),
                    random_starts=0)  # fmt: skip
    one = SQPMPC(TwoStationModel(), cfg).solve([40.0, 35.0], u_prev, warm=False)
    assert one.status is MPCStatus.MAX_ITER
    assert np.abs(one.u_plan - u_prev).max() == pytest.approx(50.0, abs=1e-3)
