"""Linear MPC (DMD-MPC): the same problem on x(k+1) = A x + B u + c, one QP per control step.

The QP (:mod:`rampnet.coordinator.mpc.qp`) is set up once with the constant A, B; each step only the
right-hand sides (A x0 + c in the first dynamics row; c taken from the model at every solve, so
an input set between solves, such as the ramp demand of
:class:`~rampnet.coordinator.mpc.augment.RampQueueModel`, is followed), the linear cost term of
u_prev and the warm start change, so OSQP keeps its factorisation from step to step. The
soft-bounded linear problem is a convex QP, so its OSQP solution is the MPC's optimum (status
``OPTIMAL`` when OSQP reports "solved"; ``MAX_ITER`` when OSQP's answer is usable but not to
tolerance).
"""

from __future__ import annotations

import time

import numpy as np

from rampnet.common.errors import ConfigError
from rampnet.coordinator.model import DynamicsModel
from rampnet.coordinator.mpc.config import MPCConfig, MPCResult
from rampnet.coordinator.mpc.problem import Problem, check_u_prev
from rampnet.coordinator.mpc.qp import make_qp, qp_status

__all__ = ["LinearMPC"]

#: Largest relative deviation from affinity accepted when a model is checked.
AFFINE_TOLERANCE = 1.0e-8


class LinearMPC:
    """MPC on an affine model (one QP per step).

    Parameters
    ----------
    model : DynamicsModel
        An affine model x(k+1) = A x + B u + c (e.g. DMDc). A, B are its Jacobians at the centre
        of the bounds box and c its offset there; the model is checked to be affine at a second
        point.
    config : MPCConfig, optional
        Problem and OSQP settings.
    check_affine : bool
        Verify affinity (raise :class:`ConfigError` if the model is not affine).

    Raises
    ------
    ConfigError
        The model is not affine, or a weight / target vector does not match it.
    """

    def __init__(
        self,
        model: DynamicsModel,
        config: MPCConfig | None = None,
        *,
        check_affine: bool = True,
    ) -> None:
        self.config = cfg = config if config is not None else MPCConfig()
        n, m = len(model.station_ids), len(model.meter_ids)
        box = Problem.build(cfg, n, m)
        xr = 0.5 * (box.probe_lo + box.probe_hi)
        ur = np.full(m, 0.5 * (cfg.r_min + cfg.r_max))
        a, b = (np.array(j, dtype=float) for j in model.jacobians(xr, ur))
        if a.shape != (n, n) or b.shape != (n, m):
            raise ConfigError(f"model Jacobians have shapes {a.shape}, {b.shape}")
        c = np.asarray(model.predict(xr, ur), dtype=float) - a @ xr - b @ ur
        if check_affine:
            rng = np.random.default_rng(0)
            x2 = rng.uniform(box.probe_lo, box.probe_hi)
            u2 = rng.uniform(cfg.r_min, cfg.r_max, m)
            f2 = np.asarray(model.predict(x2, u2), dtype=float)
            err = np.max(np.abs(f2 - (a @ x2 + b @ u2 + c)))
            if not err <= AFFINE_TOLERANCE * (1.0 + np.max(np.abs(f2))):
                raise ConfigError(
                    f"model is not affine (prediction off by {err:.3g} % from its linearisation);"
                    " use SQPMPC"
                )
        self.model = model
        self.a, self.b, self.c = a, b, c
        self._xr, self._ur = xr, ur
        self.problem = pr = Problem.build(cfg, n, m)
        self._qp = make_qp(pr, a != 0, b != 0)
        n_h = pr.horizon
        self._As = np.broadcast_to(a, (n_h, n, n))
        self._Bs = np.broadcast_to(b * cfg.rate_scale, (n_h, n, m))
        self._first = True
        self._prev_plan: np.ndarray | None = None

    def update_state_bounds(self) -> None:
        """Solve with the problem's soft state bounds as changed in place (``problem.x_lo``,
        ``problem.x_hi``), e.g. queue limits that depend on the ramps' demand."""
        self._qp.update_state_bounds()

    @property
    def wait_soft(self) -> np.ndarray | None:
        """Per stage and meter (N, m), whether the last QP's wait row was soft (no rate in its
        box met it); None without wait limits or before a QP."""
        soft = self._qp.wait_soft
        return None if soft is None else soft.copy()

    def reset(self) -> None:
        """Forget the previous solution (the next solve starts cold)."""
        self._prev_plan = None

    def solve(self, x0: object, u_prev: object, *, warm: bool = True) -> MPCResult:
        """Solve the linear MPC QP.

        Parameters
        ----------
        x0 : array_like, shape (n,)
            Measured occupancy (%).
        u_prev : array_like, shape (m,)
            Last applied rates (veh/h).
        warm : bool
            Warm start OSQP from the previous solution shifted by one stage.

        Returns
        -------
        MPCResult
            ``iterations`` is 1 (one QP).

        Raises
        ------
        MeasurementError, RateOutOfRangeError
            Bad ``x0`` / ``u_prev`` (see :func:`rampnet.coordinator.mpc.problem.check_x0`).
        """
        t0 = time.perf_counter()
        cfg, pr = self.config, self.problem
        x0 = pr.check_x0(x0)
        u_prev = check_u_prev(u_prev, pr.m, cfg.r_min, cfg.r_max)
        su = cfg.rate_scale
        qp = self._qp
        setups0 = qp.setups
        # the offset as the model gives it now: a model's inputs set between solves (the ramp
        # demand of RampQueueModel) move it while A and B stay
        self.c = np.asarray(self.model.predict(self._xr, self._ur), dtype=float) - (
            self.a @ self._xr + self.b @ self._ur
        )
        c = np.tile(self.c, (pr.horizon, 1))
        c[0] += self.a @ x0
        qp.set_dynamics(self._As, self._Bs, c, matrices_changed=self._first)
        self._first = False
        qp.set_u_prev(u_prev / su)
        start: tuple[np.ndarray, np.ndarray | None] | None = (
            qp.shifted_start() if warm and self._prev_plan is not None else None
        )
        if start is None or pr.blocked:
            v0 = np.tile(u_prev / su, (pr.horizon, 1))
            start = (qp.primal(qp.propagate(v0), v0), None)
        sol = qp.solve(warm=start)
        status = qp_status(sol)
        if sol.usable:
            u = pr.clip_rates(sol.v * su)
            message = f"OSQP status {sol.status!r}"
        else:
            message = f"OSQP status {sol.status!r}; fallback plan"
            if self._prev_plan is not None:
                u = np.vstack([self._prev_plan[1:], self._prev_plan[-1:]])
            else:
                u = np.tile(u_prev, (pr.horizon, 1))
        x = np.vstack([x0[None, :], qp.propagate(u / su)])
        self._prev_plan = u.copy()
        costs = pr.costs(x, u, u_prev)
        return MPCResult(
            rates=u[0],
            u_plan=u,
            x_pred=x,
            objective=costs.objective,
            merit=costs.merit,
            max_violation=costs.max_violation,
            status=status,
            iterations=1,
            qp_iterations=sol.iterations,
            qp_setups=qp.setups - setups0,
            solve_time=time.perf_counter() - t0,
            message=message,
            config=cfg,
            qp=sol,
        )
