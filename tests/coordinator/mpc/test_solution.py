"""Self-checking results: QPSolution's residuals against a QP with a known answer, and MPCResult.

The QP (OSQP's documentation example)::

    min ½ z'Pz + q'z,  P = [[4, 1], [1, 2]], q = [1, 1]
    s.t. z_1 + z_2 = 1,  0 <= z_1 <= 0.7,  0 <= z_2 <= 0.7

has the solution z* = (0.3, 0.7) with multipliers y* = (−2.9, 0, 0.2) (OSQP's sign): Pz* + q +
A'y* = 0, Az* = (1, 0.3, 0.7) within the bounds, and the duality gap z'Pz + q'z + u'y⁺ + l'y⁻ =
1.76 + 1 + 0.14 − 2.9 = 0.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from rampnet.common.errors import ModelError, RampnetError
from rampnet.coordinator.mpc import (
    SQPMPC,
    LinearMPC,
    MPCConfig,
    MPCResult,
    MPCStatus,
    QPSolution,
    SolverError,
)
from rampnet.coordinator.mpc.qp import QPData, qp_status
from rampnet.coordinator.mpc.synthetic import AffineModel, glendale_like_model

P = np.array([[4.0, 1.0], [1.0, 2.0]])
Q = np.array([1.0, 1.0])
A = np.array([[1.0, 1.0], [1.0, 0.0], [0.0, 1.0]])
LO = np.array([1.0, 0.0, 0.0])
HI = np.array([1.0, 0.7, 0.7])
Z_STAR = np.array([0.3, 0.7])
Y_STAR = np.array([-2.9, 0.0, 0.2])


def _solution(z, y, *, data=None, solved=True, usable=None, status="solved", iterations=25,
              eps=1e-6):  # fmt: skip
    return QPSolution(
        v=np.empty((0, 0)), x=np.empty((0, 0)), usable=solved if usable is None else usable,
        solved=solved,
        infeasible=False, status=status, iterations=iterations,
        z=None if z is None else np.asarray(z, dtype=float),
        y=None if y is None else np.asarray(y, dtype=float),
        data=QPData.from_matrices(P, Q, A, LO, HI) if data is None else data,
        eps_abs=eps, eps_rel=0.0,
    )  # fmt: skip


def _osqp(lo: np.ndarray, hi: np.ndarray, **settings):
    solver = osqp.OSQP()
    solver.setup(sp.csc_matrix(np.triu(P)), Q, sp.csc_matrix(A), lo, hi, verbose=False,
                 **settings)  # fmt: skip
    return solver.solve(raise_error=False)


def test_the_known_solution_has_zero_residuals() -> None:
    sol = _solution(Z_STAR, Y_STAR)
    assert sol.primal_residual() == pytest.approx(0.0, abs=1e-15)
    assert sol.dual_residual() == pytest.approx(0.0, abs=1e-15)
    assert sol.duality_gap() == pytest.approx(0.0, abs=1e-14)
    assert sol.is_optimal()
    sol.check()


def test_residuals_of_a_perturbed_point_are_the_hand_computed_ones() -> None:
    # z = (0.5, 0.7): Az = (1.2, 0.5, 0.7), the equality row 0.2 off; with y*, Pz + q + A'y* =
    # (2 + 0.7 + 1 - 2.9, 0.5 + 1.4 + 1 - 2.7) = (0.8, 0.2).
    sol = _solution([0.5, 0.7], Y_STAR)
    assert sol.primal_residual() == pytest.approx(0.2)
    assert sol.dual_residual() == pytest.approx(0.8)
    # z'Pz = 0.5 (2 + 0.7) + 0.7 (0.5 + 1.4) = 2.68; q'z = 1.2; u'y+ + l'y- = 0.14 - 2.9
    assert sol.duality_gap() == pytest.approx(abs(2.68 + 1.2 + 0.14 - 2.9))
    assert not sol.is_optimal()
    assert sol.is_optimal(eps_abs=2.0)
    with pytest.raises(SolverError, match=r"primal residual 0\.2 exceeds its tolerance 1e-06"):
        sol.check()
    with pytest.raises(SolverError, match=r"dual residual 0\.8 exceeds"):
        sol.check(eps_abs=0.5)


def test_osqp_solves_it_optimally_and_the_residuals_agree_with_osqps() -> None:
    res = _osqp(LO, HI, eps_abs=1e-9, eps_rel=1e-9, polishing=False)
    assert res.info.status_val == osqp.SolverStatus.OSQP_SOLVED
    sol = _solution(res.x, res.y, eps=1e-9)
    np.testing.assert_allclose(sol.z, Z_STAR, atol=1e-7)
    assert sol.is_optimal()
    assert (
        sol.primal_residual() <= res.info.prim_res * (1 + 1e-9) + 1e-15
    )  # ‖Az - Π(Az)‖ <= ‖Az - z‖
    assert sol.dual_residual() == pytest.approx(res.info.dual_res, rel=1e-6, abs=1e-15)
    assert sol.duality_gap() == pytest.approx(abs(res.info.duality_gap), rel=1e-3, abs=1e-13)


def test_an_infeasible_qp_is_not_optimal_and_check_names_its_status() -> None:
    lo, hi = np.array([3.0, 0.0, 0.0]), np.array([3.0, 0.7, 0.7])  # z_1 + z_2 = 3 > 1.4
    res = _osqp(lo, hi)
    assert res.info.status_val == osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE
    sol = dataclasses.replace(
        _solution(res.x, res.y, data=QPData.from_matrices(P, Q, A, lo, hi), solved=False,
                  status=res.info.status, iterations=res.info.iter),
        infeasible=True,
    )  # fmt: skip
    assert not sol.is_optimal()
    assert qp_status(sol) is MPCStatus.INFEASIBLE
    with pytest.raises(SolverError, match="QP not solved: status 'primal infeasible'"):
        sol.check()


def test_a_max_iterations_stop_is_not_optimal() -> None:
    res = _osqp(LO, HI, max_iter=3)
    assert res.info.status_val == osqp.SolverStatus.OSQP_MAX_ITER_REACHED
    sol = _solution(res.x, res.y, solved=False, usable=True, status=res.info.status,
                    iterations=3)  # fmt: skip
    assert not sol.is_optimal(eps_abs=10.0)  # whatever the residuals: OSQP did not finish
    assert sol.primal_residual() > 1e-6 or sol.dual_residual() > 1e-6
    assert qp_status(sol) is MPCStatus.MAX_ITER
    with pytest.raises(SolverError, match="status 'maximum iterations reached' after 3 iter"):
        sol.check()


def test_without_data_or_vectors_the_residuals_are_infinite() -> None:
    assert math.isinf(_solution(None, None).primal_residual())
    no_data = dataclasses.replace(_solution(Z_STAR, Y_STAR), data=None)
    assert math.isinf(no_data.dual_residual()) and math.isinf(no_data.duality_gap())
    assert not no_data.is_optimal()
    assert math.isinf(_solution([np.nan, 0.7], Y_STAR).primal_residual())


def test_qp_data_keeps_the_upper_triangle_and_copies() -> None:
    full = QPData.from_matrices(P, Q, A, LO, HI)
    upper = QPData.from_matrices(sp.csc_matrix(np.triu(P)), Q, A, LO, HI)
    np.testing.assert_array_equal(full.p_data, upper.p_data)
    np.testing.assert_array_equal(full.p_full.toarray(), P)
    np.testing.assert_array_equal(full.a_matrix.toarray(), A)
    q = Q.copy()
    data = QPData.from_matrices(P, q, A, LO, HI)
    q[0] = 99.0
    assert data.q[0] == 1.0


def test_solver_error_is_a_model_error() -> None:
    assert issubclass(SolverError, ModelError) and issubclass(SolverError, RampnetError)


# -- the MPC's own QPs and results ------------------------------------------------------------


def _affine() -> AffineModel:
    rng = np.random.default_rng(5)
    a = 0.6 * np.eye(4) + 0.05 * rng.random((4, 4))
    return AffineModel(a, 0.003 * rng.random((4, 2)), np.ones(4))


def test_the_linear_mpcs_qp_carries_its_data_and_is_optimal() -> None:
    model = _affine()
    cfg = MPCConfig(osqp_eps_abs=1e-8, osqp_eps_rel=1e-8)
    res = LinearMPC(model, cfg).solve(np.full(4, 25.0), np.full(2, 900.0))
    assert res.status is MPCStatus.OPTIMAL and res.config is cfg
    sol = res.qp
    assert isinstance(sol, QPSolution) and sol.solved and sol.data is not None
    assert (sol.eps_abs, sol.eps_rel) == (1e-8, 1e-8)
    assert sol.is_optimal()
    # the residuals from the carried data, recomputed densely
    d = sol.data
    p_full, a_mat = d.p_full.toarray(), d.a_matrix.toarray()
    az = a_mat @ sol.z
    assert sol.primal_residual() == pytest.approx(
        float(np.max(np.abs(az - np.clip(az, d.lo, d.hi)))), abs=1e-15
    )
    assert sol.dual_residual() == pytest.approx(
        float(np.max(np.abs(p_full @ sol.z + d.q + a_mat.T @ sol.y))), rel=1e-9, abs=1e-15
    )
    assert res.is_optimal(model=model)
    assert res.primal_residual(model) == pytest.approx(0.0, abs=1e-9)  # QP dynamics = model's
    assert res.dual_residual() == sol.dual_residual()
    res.check(model=model)


def test_the_sqp_result_is_optimal_and_carries_its_last_qp() -> None:
    model = glendale_like_model(seed=2)
    res = SQPMPC(model, MPCConfig()).solve(np.full(8, 20.0), np.full(6, 900.0))
    assert res.status is MPCStatus.OPTIMAL and res.qp is not None and res.qp.solved
    assert res.is_optimal(model=model)
    res.check(model=model)


def test_an_mpc_stopped_at_its_iteration_cap_is_not_optimal() -> None:
    model = _affine()
    res = LinearMPC(model, MPCConfig(osqp_max_iter=1)).solve(np.full(4, 25.0), np.full(2, 900.0))
    assert res.status is MPCStatus.MAX_ITER and res.qp is not None and not res.qp.solved
    assert not res.is_optimal()
    with pytest.raises(SolverError, match="MPC solve ended 'max_iter', not optimal: OSQP status"):
        res.check()
    sqp = SQPMPC(glendale_like_model(seed=2), MPCConfig(max_iter=1, starts=(), random_starts=0))
    capped = sqp.solve(np.full(8, 20.0), np.full(6, 900.0))
    assert capped.status is MPCStatus.MAX_ITER and not capped.is_optimal()


def test_a_tampered_plan_fails_its_check_naming_the_entry() -> None:
    model = _affine()
    res = LinearMPC(model, MPCConfig()).solve(np.full(4, 25.0), np.full(2, 900.0))
    over = res.u_plan.copy()
    over[2, 1] = 1850.0
    bad = dataclasses.replace(res, u_plan=over)
    assert bad.primal_residual() == pytest.approx(50.0)
    with pytest.raises(SolverError, match=r"50 exceeds its tolerance 0\.5 veh/h: u_plan\[2, 1\]"):
        bad.check()
    assert bad.is_optimal(rate_tol=60.0)
    x = res.x_pred.copy()
    x[3, 0] += 0.01
    off = dataclasses.replace(res, x_pred=x)
    assert off.is_optimal()  # without the model the prediction is not checked
    assert off.primal_residual(model) == pytest.approx(0.01, rel=1e-6)
    with pytest.raises(SolverError, match=r"0\.01 exceeds its tolerance 0\.0001 %: x_pred\[3, 0\]"):
        off.check(model=model)
    shifted = dataclasses.replace(res, rates=res.rates + 1.0)
    with pytest.raises(SolverError, match=r"rates\[0\] = .* is not u_plan\[0\]"):
        shifted.check()
    nan = dataclasses.replace(res, x_pred=np.full_like(res.x_pred, np.nan))
    assert math.isinf(nan.primal_residual())


def test_move_blocks_are_checked_to_the_rate_tolerance() -> None:
    model = glendale_like_model(seed=2)
    res = SQPMPC(model, MPCConfig(move_blocks=(2, 2))).solve(np.full(8, 20.0), np.full(6, 900.0))
    assert res.is_optimal(model=model)  # blocked to OSQP's tolerance, well within 0.5 veh/h
    tied = res.u_plan.copy()
    tied[1] = tied[0] + 3.0
    with pytest.raises(SolverError, match=r"u_plan\[1, 0\] leaves its move block"):
        dataclasses.replace(res, u_plan=tied).check()


def test_a_hand_built_result_checks_its_status_and_plan_only() -> None:
    res = MPCResult(rates=np.ones(2) * 500, u_plan=np.ones((3, 2)) * 500, x_pred=np.ones((4, 5)),
                    objective=1.0, merit=1.0, max_violation=0.0, status=MPCStatus.OPTIMAL,
                    iterations=1, qp_iterations=1, qp_setups=0, solve_time=0.0)  # fmt: skip
    assert res.config is None and res.qp is None
    assert res.is_optimal() and math.isnan(res.dual_residual())


def test_the_ipopt_reference_result_has_no_qp() -> None:
    pytest.importorskip("casadi", reason="CasADi (test extra) is not installed")
    from rampnet.coordinator.mpc.reference import IpoptMPC

    model = glendale_like_model(seed=2)
    res = IpoptMPC.from_model(model, MPCConfig()).solve(np.full(8, 20.0), np.full(6, 900.0))
    assert res.status is MPCStatus.OPTIMAL and res.qp is None
    assert res.is_optimal(model=model) and math.isnan(res.dual_residual())
