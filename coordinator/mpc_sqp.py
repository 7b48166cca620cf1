"""Nonlinear MPC by sequential quadratic programming over OSQP (``SQPMPC``).

Method (single-shooting SQP with a Gauss-Newton Hessian):

* The iterate is a rate plan u_0..u_{N-1}, always inside [r_min, r_max]; its states are the
  model's rollout, so every iterate is a dynamically consistent, usable plan.
* Each iteration linearises F along the rollout (the model's Jacobians at (x_l, u_l)) and solves
  the QP of the problem with those linear dynamics (:mod:`coordinator.mpc_qp`; the Hessian is the
  objective's own, which is exact for the quadratic cost and ignores the model's curvature in the
  constraints, as in Gauss-Newton / RTI schemes). OSQP is set up once per Jacobian sparsity; later
  QPs only update values and warm start from the previous QP's primal-dual pair.
* Globalisation: a backtracking (Armijo) line search along the QP step on the merit
  φ(u) = J(u) + ε‖Δu/s_u‖² + ρ₁ Σ viol + ρ₂ Σ viol², with the states from the rollout. This is an
  exact ℓ1 penalty of the soft state bounds; the QP model's decrease φ − m(step) >= 0 is the
  predicted decrease (it vanishes exactly at a KKT point of the penalty problem).
* Stop: predicted decrease below ``tol_decrease · (1 + |φ|)`` or an accepted step whose largest rate
  change is below ``tol_step`` → ``OPTIMAL``; cap ``max_iter`` → ``MAX_ITER``; no sufficient
  decrease → ``STALLED``; a failed QP or a non-finite model value → ``SOLVER_ERROR`` /
  ``INFEASIBLE`` with the last accepted plan (the shifted previous plan or u_prev held).
* Receding horizon: ``solve(..., warm=True)`` starts from the previous plan shifted by one step
  (last move repeated) and warm starts OSQP with the previous solution shifted likewise.

Jacobian sparsity: taken from the model's optional ``jacobian_sparsity()`` (returning boolean
masks of shapes (n, n) and (n, m)), or else probed at a few random points of the bounds box; a
Jacobian that later shows a nonzero outside the masks grows them and sets OSQP up again.
"""

from __future__ import annotations

import time

import numpy as np

from coordinator.model import DynamicsModel
from coordinator.mpc_config import MPCConfig, MPCResult, MPCStatus
from coordinator.mpc_problem import Problem, check_u_prev, check_x0, rollout
from coordinator.mpc_qp import make_qp
from rampnet.errors import ConfigError

__all__ = ["SQPMPC", "JACOBIAN_SPARSITY", "probe_sparsity"]

#: Optional model method: ``jacobian_sparsity() -> (mask_A (n, n) bool, mask_B (n, m) bool)``.
JACOBIAN_SPARSITY = "jacobian_sparsity"


def probe_sparsity(
    model: DynamicsModel, config: MPCConfig, *, points: int = 8, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Union of the Jacobians' nonzeros at random points of the bounds box.

    Parameters
    ----------
    model : DynamicsModel
        The model.
    config : MPCConfig
        Supplies the box [x_min, x_max] x [r_min, r_max].
    points : int
        Number of random points (plus the box centre).
    seed : int
        Seed of the points.

    Returns
    -------
    mask_a : ndarray of bool, shape (n, n)
    mask_b : ndarray of bool, shape (n, m)
    """
    n, m = len(model.station_ids), len(model.meter_ids)
    rng = np.random.default_rng(seed)
    xs = [np.full(n, 0.5 * (config.x_min + config.x_max))]
    us = [np.full(m, 0.5 * (config.r_min + config.r_max))]
    xs += list(rng.uniform(config.x_min, config.x_max, (points, n)))
    us += list(rng.uniform(config.r_min, config.r_max, (points, m)))
    mask_a = np.zeros((n, n), dtype=bool)
    mask_b = np.zeros((n, m), dtype=bool)
    for x, u in zip(xs, us, strict=True):
        a, b = model.jacobians(x, u)
        mask_a |= np.asarray(a) != 0
        mask_b |= np.asarray(b) != 0
    return mask_a, mask_b


class SQPMPC:
    """SQP solver of the MPC problem on a nonlinear :class:`DynamicsModel`.

    Parameters
    ----------
    model : DynamicsModel
        The prediction model F (occupancy %, rates veh/h).
    config : MPCConfig, optional
        Problem and solver settings; the study's by default.
    jacobian_masks : (ndarray, ndarray), optional
        Boolean sparsity masks of A (n, n) and B (n, m); default: the model's
        ``jacobian_sparsity()`` if it has one, else :func:`probe_sparsity`.

    Raises
    ------
    ConfigError
        A weight or target vector does not match the model's sizes, or bad masks.
    """

    def __init__(
        self,
        model: DynamicsModel,
        config: MPCConfig | None = None,
        *,
        jacobian_masks: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        self.config = config if config is not None else MPCConfig()
        _check_model(model, self.config)
        self.model = model
        self.problem = Problem.for_model(self.config, model)
        if jacobian_masks is None:
            sparsity = getattr(model, JACOBIAN_SPARSITY, None)
            if callable(sparsity):
                jacobian_masks = sparsity()
            else:
                jacobian_masks = probe_sparsity(model, self.config)
        self._qp = make_qp(self.problem, *jacobian_masks)
        self._prev_plan: np.ndarray | None = None

    @property
    def n(self) -> int:
        """Number of stations (states)."""
        return self.problem.n

    @property
    def m(self) -> int:
        """Number of meters (inputs)."""
        return self.problem.m

    def reset(self) -> None:
        """Forget the previous plan (the next solve starts cold)."""
        self._prev_plan = None

    # -- helpers ------------------------------------------------------------------------------
    def _linearise(
        self, x: np.ndarray, u: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """A_l, scaled B_l and offsets c_l along a rollout; None if a value is not finite."""
        pr = self.problem
        n, m, n_h, su = pr.n, pr.m, pr.horizon, self.config.rate_scale
        a_s = np.empty((n_h, n, n))
        b_s = np.empty((n_h, n, m))
        for stage in range(n_h):
            a, b = self.model.jacobians(x[stage], u[stage])
            a_s[stage] = a
            b_s[stage] = b
        c = x[1:] - (b_s @ u[:, :, None])[:, :, 0]
        c[1:] -= (a_s[1:] @ x[1:-1, :, None])[:, :, 0]
        if not np.isfinite(c).all():  # a non-finite A_l (l >= 1) or B_l propagates into c
            return None
        b_s *= su
        qp = self._qp
        if not (qp.mask_a.all() and qp.mask_b.all()):
            new_a = (a_s[1:] != 0).any(axis=0) & ~qp.mask_a
            new_b = (b_s != 0).any(axis=0) & ~qp.mask_b
            if new_a.any() or new_b.any():
                qp.set_masks(qp.mask_a | new_a, qp.mask_b | new_b)
        return a_s, b_s, c

    def _result(
        self,
        *,
        x: np.ndarray,
        u: np.ndarray,
        u_prev: np.ndarray,
        status: MPCStatus,
        iterations: int,
        qp_iterations: int,
        qp_setups: int,
        t0: float,
        message: str,
    ) -> MPCResult:
        costs = self.problem.costs(x, u, u_prev)
        if np.all(np.isfinite(u)):
            self._prev_plan = u.copy()
        return MPCResult(
            rates=u[0],
            u_plan=u,
            x_pred=x,
            objective=costs.objective,
            merit=costs.merit,
            max_violation=costs.max_violation,
            status=status,
            iterations=iterations,
            qp_iterations=qp_iterations,
            qp_setups=qp_setups,
            solve_time=time.perf_counter() - t0,
            message=message,
        )

    # -- solve --------------------------------------------------------------------------------
    def solve(self, x0: object, u_prev: object, *, warm: bool = True) -> MPCResult:
        """Solve the MPC problem from a measured state.

        Parameters
        ----------
        x0 : array_like, shape (n,)
            Measured occupancy (%), finite, in [0, 100] (it may violate [x_min, x_max]).
        u_prev : array_like, shape (m,)
            Last applied rates (veh/h), in [r_min, r_max].
        warm : bool
            Start from the previous solve's plan shifted by one step (if there is one).

        Returns
        -------
        MPCResult
            Always a plan; see :class:`MPCStatus` for how it was obtained.

        Raises
        ------
        MeasurementError
            ``x0`` has the wrong shape, a non-finite, negative or > 100 % value.
        RateOutOfRangeError
            ``u_prev`` has the wrong shape or a value outside [r_min, r_max].
        """
        t0 = time.perf_counter()
        cfg, pr = self.config, self.problem
        x0 = check_x0(x0, pr.n)
        u_prev = check_u_prev(u_prev, pr.m, cfg.r_min, cfg.r_max)
        su = cfg.rate_scale
        qp = self._qp
        setups0 = qp.setups
        held = np.tile(u_prev, (pr.horizon, 1))
        warm_start = warm and self._prev_plan is not None
        if warm_start:
            u = pr.clip_rates(np.vstack([self._prev_plan[1:], self._prev_plan[-1:]]))
        else:
            u = held
        x = rollout(self.model, x0, u)
        merit = pr.merit(x[1:], u, u_prev)
        if not np.isfinite(merit) and warm_start:
            u, warm_start = held, False
            x = rollout(self.model, x0, u)
            merit = pr.merit(x[1:], u, u_prev)
        common = {"u_prev": u_prev, "t0": t0}
        if not np.isfinite(merit):
            return self._result(
                x=x, u=u, status=MPCStatus.SOLVER_ERROR, iterations=0, qp_iterations=0,
                qp_setups=0, message="the model's prediction of the initial plan is not finite",
                **common,
            )  # fmt: skip
        qp.set_u_prev(u_prev / su)
        start = qp.shifted_start() if warm_start else None
        if start is None:
            start = (qp.primal(x[1:], u / su), None)
        iterations = qp_iterations = 0
        status, message = MPCStatus.MAX_ITER, "iteration cap reached"
        line_search = cfg.globalisation == "line_search"
        for _ in range(cfg.max_iter):
            lin = self._linearise(x, u)
            if lin is None:
                status, message = MPCStatus.SOLVER_ERROR, "the model's Jacobian is not finite"
                break
            qp.set_dynamics(*lin)
            if start is None and qp.needs_setup:
                start = (qp.primal(x[1:], u / su), None)
            sol = qp.solve(warm=start)
            start = None
            iterations += 1
            qp_iterations += sol.iterations
            if not sol.usable:
                status = MPCStatus.INFEASIBLE if sol.infeasible else MPCStatus.SOLVER_ERROR
                message = f"QP {iterations}: OSQP status {sol.status!r}"
                break
            v = u / su
            v_new = np.clip(sol.v, pr.v_lo, pr.v_hi)
            step = v_new - v
            model_merit = pr.merit(sol.x, v_new * su, u_prev)
            predicted = merit - model_merit
            step_size = float(np.abs(step).max()) * su
            if predicted <= cfg.tol_decrease * (1.0 + abs(merit)) or step_size <= cfg.tol_step:
                u_try = pr.clip_rates(v_new * su)
                x_try = rollout(self.model, x0, u_try)
                merit_try = pr.merit(x_try[1:], u_try, u_prev)
                if merit_try <= merit:
                    u, x, merit = u_try, x_try, merit_try
                status, message = MPCStatus.OPTIMAL, "converged"
                break
            alpha, accepted = 1.0, False
            while alpha >= cfg.min_step:
                u_try = pr.clip_rates((v + alpha * step) * su)
                x_try = rollout(self.model, x0, u_try)
                merit_try = pr.merit(x_try[1:], u_try, u_prev)
                if (not line_search and np.isfinite(merit_try)) or (
                    merit_try <= merit - cfg.armijo * alpha * predicted
                ):
                    accepted = True
                    break
                alpha *= cfg.backtrack
            if not accepted:
                noise = 10.0 * max(cfg.osqp_eps_abs, cfg.osqp_eps_rel) * (1.0 + abs(merit))
                if predicted <= noise:
                    status, message = MPCStatus.OPTIMAL, "converged to the QP's accuracy"
                else:
                    status = MPCStatus.STALLED
                    message = f"line search found no decrease (predicted {predicted:.3g})"
                break
            u, x, merit = u_try, x_try, merit_try
            if alpha * step_size <= cfg.tol_step:
                status, message = MPCStatus.OPTIMAL, "converged (step size)"
                break
            if alpha == 1.0 and abs(merit - model_merit) <= cfg.tol_model * (1.0 + abs(merit)):
                status, message = MPCStatus.OPTIMAL, "converged (model agrees with the step)"
                break
        return self._result(
            x=x, u=u, status=status, iterations=iterations, qp_iterations=qp_iterations,
            qp_setups=qp.setups - setups0, message=message, **common,
        )  # fmt: skip


def _check_model(model: DynamicsModel, config: MPCConfig) -> None:
    """Reject objects that do not behave like a :class:`DynamicsModel` (one probe evaluation)."""
    for name in ("station_ids", "meter_ids", "predict", "jacobians"):
        if not hasattr(model, name):
            raise ConfigError(f"model lacks {name!r}: not a DynamicsModel")
    n, m = len(model.station_ids), len(model.meter_ids)
    x = np.full(n, 0.5 * (config.x_min + config.x_max))
    u = np.full(m, 0.5 * (config.r_min + config.r_max))
    shapes = {
        "predict": np.shape(model.predict(x, u)),
        "jacobians A": np.shape(model.jacobians(x, u)[0]),
        "jacobians B": np.shape(model.jacobians(x, u)[1]),
    }
    expected = {"predict": (n,), "jacobians A": (n, n), "jacobians B": (n, m)}
    for key, shape in shapes.items():
        if shape != expected[key]:
            raise ConfigError(f"model {key} has shape {shape}, expected {expected[key]}")
