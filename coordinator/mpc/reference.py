"""Independent reference solvers: the same MPC NLP in CasADi, solved by IPOPT (``IpoptMPC``) or
by CasADi's own SQP, ``sqpmethod`` (``CasadiSQPMPC``, with OSQP or qrqp for its QPs).

Used by the tests and the speed benchmark to check the SQP; CasADi is imported only when this
solver is built (it is a test extra, not a runtime dependency).

The model enters symbolically. A model offers ``casadi_step(x, u)`` (:data:`CASADI_STEP`): given
CasADi column symbols x (n, 1) of occupancies (%) and u (m, 1) of rates (veh/h) it returns the
(n, 1) expression of x(k+1) (%), built from arithmetic CasADi can differentiate (polynomials
for SINDYc, matrix products for DMDc). Any callable with that signature works too. A model whose
step depends on values set between solves (the ramp demand of
:class:`~rampnet.coordinator.mpc.augment.RampQueueModel`) also offers
``casadi_parameters()`` (:data:`CASADI_PARAMETERS`): their current values; its step then takes
them as a third symbol, ``casadi_step(x, u, p)``, and each solve passes the values of the moment,
so one solver built once follows them.

The soft state bounds and the wait rows are read from :attr:`IpoptMPC.problem` at every solve:
bounds changed in place there (``problem.x_lo``, ``problem.x_hi``, ``problem.wait_on``, as the
:class:`~rampnet.coordinator.mpc.planning.Planner` changes its MPC's with the ramp demand) apply
to the next solve, a wait row that is off is dropped.

The NLP is the softened problem of :mod:`rampnet.coordinator.mpc.config` in multiple-shooting form:
variables (scaled rates v = u / s_u, states x_1..x_N, slacks s), dynamics as equality
constraints, the same objective terms; exact Hessian from CasADi's automatic differentiation.
The reported plan is evaluated with the same numpy cost function as the SQP's, on the model's
own rollout when a model is given (else on the CasADi step evaluated numerically).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from rampnet.common.errors import ConfigError
from rampnet.coordinator.model import DynamicsModel
from rampnet.coordinator.mpc.config import MPCConfig, MPCResult, MPCStatus
from rampnet.coordinator.mpc.problem import Predictor, Problem, check_u_prev, rollout

__all__ = ["CASADI_PARAMETERS", "CASADI_STEP", "CasadiSQPMPC", "IpoptMPC", "casadi_available"]

#: Name of the optional model method giving x(k+1) as a CasADi expression.
CASADI_STEP = "casadi_step"

#: Name of the optional model method giving the current values of its step's parameters.
CASADI_PARAMETERS = "casadi_parameters"

_IPOPT_OK = {"Solve_Succeeded", "Solved_To_Acceptable_Level"}


def casadi_available() -> bool:
    """True when CasADi can be imported."""
    try:
        import casadi  # noqa: F401
    except ImportError:
        return False
    return True


class _CasadiModel:
    """A numeric DynamicsModel-like wrapper of a CasADi step (predict only)."""

    def __init__(self, fun: Any, n: int) -> None:
        self._fun = fun
        self._n = n

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.asarray(self._fun(x, u), dtype=float).reshape(self._n)


class IpoptMPC:
    """The MPC problem solved by CasADi + IPOPT.

    Parameters
    ----------
    step : callable (x, u) -> expression, or (x, u, p) -> expression with ``parameters``
        The symbolic model step (see the module docstring).
    n, m : int
        Stations and meters.
    config : MPCConfig, optional
        The same configuration as the solver under test.
    model : DynamicsModel, optional
        Used to evaluate the returned plan (rollout); default: the step evaluated numerically.
    ipopt_options : mapping, optional
        Extra IPOPT options (``"ipopt."`` prefix not needed), e.g. ``{"tol": 1e-10}``.
    parameters : callable () -> ndarray, optional
        The current values of the step's parameters; ``step`` is then called as
        ``step(x, u, p)`` with p a (len, 1) symbol (see the module docstring).

    Raises
    ------
    ImportError
        CasADi is not installed.
    """

    def __init__(
        self,
        step: Callable[..., Any],
        n: int,
        m: int,
        config: MPCConfig | None = None,
        *,
        model: DynamicsModel | None = None,
        ipopt_options: Mapping[str, object] | None = None,
        parameters: Callable[[], np.ndarray] | None = None,
    ) -> None:
        # CasADi option values (bool, number, str, nested dicts): typed Any, as nlpsol takes them
        opts: dict[str, Any] = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False}
        opts.update({f"ipopt.{key}": value for key, value in (ipopt_options or {}).items()})
        self._setup(step, n, m, config, model, "ipopt", opts, parameters)

    def _setup(
        self,
        step: Callable[..., Any],
        n: int,
        m: int,
        config: MPCConfig | None,
        model: DynamicsModel | None,
        plugin: str,
        opts: Mapping[str, Any],
        parameters: Callable[[], np.ndarray] | None = None,
    ) -> None:
        """Build the NLP and its CasADi solver ``plugin`` with options ``opts``."""
        import casadi as ca

        self.config = config if config is not None else MPCConfig()
        self.problem = pr = Problem.build(self.config, n, m)
        cfg = self.config
        n_h, su = pr.horizon, cfg.rate_scale
        self._parameters = parameters
        n_p = 0 if parameters is None else int(np.asarray(parameters(), dtype=float).size)
        xs, us, ps = ca.SX.sym("x", n), ca.SX.sym("u", m), ca.SX.sym("d", n_p)
        nxt = step(xs, us) if parameters is None else step(xs, us, ps)
        if nxt.shape != (n, 1):
            raise ConfigError(f"step returned shape {nxt.shape}, expected ({n}, 1)")
        step_fun = ca.Function("F", [xs, us, ps], [nxt])
        self._step_fun = step_fun
        if model is None and parameters is not None:
            raise ConfigError("a parametrised step needs the model to evaluate its plans")
        self._eval_model: Predictor = (
            model if model is not None else _CasadiModel(ca.Function("F0", [xs, us], [nxt]), n)
        )
        v = ca.SX.sym("v", m, n_h)
        x = ca.SX.sym("x", n, n_h)
        s = ca.SX.sym("s", n, n_h)
        n_t = m if pr.wait_h is not None else 0
        t = ca.SX.sym("t", n_t, n_h)  # the wait rows' slacks (veh)
        par = ca.SX.sym("p", n + m + n_p)
        x0, v_prev, p_model = par[:n], par[n : n + m], par[n + m :]
        f: ca.SX | float = pr.residual_const if (pr.config.economic or pr.config.ramp_queues) else 0
        g = []
        state, v_last = x0, v_prev
        q = ca.DM(pr.stage_q.T)
        target = ca.DM(pr.target)
        lin = ca.DM(pr.stage_residual.T)
        rho1, rho2 = ca.DM(pr.rho1), ca.DM(pr.rho2)
        w_dv = ca.DM(pr.w_dv)
        for stage in range(n_h):
            g.append(x[:, stage] - step_fun(state, v[:, stage] * su, p_model))
            g.append(x[:, stage] + s[:, stage])
            g.append(x[:, stage] - s[:, stage])
            dev = x[:, stage] - target
            dv = v[:, stage] - v_last
            f += ca.dot(q[:, stage] * dev, dev) + ca.dot(w_dv * dv, dv)
            if pr.config.economic or pr.config.ramp_queues:
                f += ca.dot(lin[:, stage], x[:, stage])
            f += ca.dot(rho1, s[:, stage]) + ca.dot(rho2 * s[:, stage], s[:, stage])
            if pr.wait_h is not None:  # w_{l+1} − (W / 3600) u_l <= t_l, t_l >= 0, priced
                g.append(x[pr.n_occ :, stage] - ca.DM(pr.wait_h) * v[:, stage] * su - t[:, stage])
                f += pr.wait_rho1 * ca.sum1(t[:, stage])
                f += pr.wait_rho2 * ca.dot(t[:, stage], t[:, stage])
            state, v_last = x[:, stage], v[:, stage]
        w = ca.vertcat(ca.vec(v), ca.vec(x), ca.vec(s), ca.vec(t))
        self._solver = ca.nlpsol("mpc_ref", plugin, {"x": w, "f": f, "g": ca.vertcat(*g),
                                                     "p": par}, opts)  # fmt: skip
        inf = np.inf
        nv, nx, nt = n_h * m, n_h * n, n_h * n_t
        self._lbw = np.concatenate([np.full(nv, pr.v_lo), np.full(nx, -inf), np.zeros(nx),
                                    np.zeros(nt)])  # fmt: skip
        self._ubw = np.concatenate([np.full(nv, pr.v_hi), np.full(nx, inf), np.full(nx, inf),
                                    np.full(nt, inf)])  # fmt: skip
        self._n_t = n_t
        self._prev: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._last_rates: np.ndarray | None = None

    def _constraint_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lbg, ubg) of the constraints from the problem's bounds as they are now: per stage
        the dynamics (= 0), x + s >= x_lo, x − s <= x_hi and the wait rows (<= 0, or free
        where ``problem.wait_on`` is off)."""
        pr, n, n_t, inf = self.problem, self.problem.n, self._n_t, np.inf
        wait_hi = np.zeros(n_t)
        if n_t and pr.wait_on is not None:
            wait_hi = np.where(pr.wait_on, 0.0, inf)
        lbg = np.concatenate([np.zeros(n), pr.x_lo, np.full(n, -inf), np.full(n_t, -inf)])
        ubg = np.concatenate([np.zeros(n), np.full(n, inf), pr.x_hi, wait_hi])
        return np.tile(lbg, pr.horizon), np.tile(ubg, pr.horizon)

    @classmethod
    def from_model(cls, model: DynamicsModel, config: MPCConfig | None = None,
                   **kwargs: Any) -> IpoptMPC:  # fmt: skip
        """Build from a model with a ``casadi_step`` method.

        Raises
        ------
        ConfigError
            The model has no ``casadi_step``.
        """
        step = getattr(model, CASADI_STEP, None)
        if not callable(step):
            raise ConfigError(f"{type(model).__name__} has no {CASADI_STEP}(x, u) method")
        parameters = getattr(model, CASADI_PARAMETERS, None)
        if callable(parameters):
            kwargs.setdefault("parameters", parameters)
        return cls(step, len(model.station_ids), len(model.meter_ids), config, model=model,
                   **kwargs)  # fmt: skip

    def reset(self) -> None:
        """Forget the previous solution (next solve starts cold)."""
        self._prev = None

    @property
    def last_rates(self) -> np.ndarray | None:
        """Rates (veh/h, shape (N, m)) of the last solve as the NLP solver returned them, before
        the plan is clipped into [r_min, r_max] (None before the first solve)."""
        return None if self._last_rates is None else self._last_rates.copy()

    def solve(
        self,
        x0: object,
        u_prev: object,
        *,
        warm: bool = True,
        u_init: np.ndarray | None = None,
    ) -> MPCResult:
        """Solve the MPC NLP with IPOPT.

        Parameters
        ----------
        x0 : array_like, shape (n,)
            Measured occupancy (%).
        u_prev : array_like, shape (m,)
            Last applied rates (veh/h).
        warm : bool
            Initial guess from the previous solution shifted one stage (else u_prev held and its
            rollout).
        u_init : ndarray, shape (N, m), optional
            Initial guess of the rates (veh/h, clipped into the bounds) and, for the states, its
            rollout with each state clipped into [0, 100] % before it is propagated; overrides
            ``warm``. For checking another solver's plan (IPOPT started there) and multi-starts.

        Returns
        -------
        MPCResult
            ``iterations`` are IPOPT iterations; ``qp_*`` are 0.
        """
        t0 = time.perf_counter()
        cfg, pr = self.config, self.problem
        n, m, n_h, su = pr.n, pr.m, pr.horizon, cfg.rate_scale
        x0 = pr.check_x0(x0)
        u_prev = check_u_prev(u_prev, m, cfg.r_min, cfg.r_max)
        if u_init is not None:
            u_g = pr.clip_rates(np.asarray(u_init, dtype=float).reshape(n_h, m))
            xg = np.empty((n_h, n))
            state = x0
            with np.errstate(all="ignore"):
                for stage in range(n_h):
                    state = np.clip(
                        self._eval_model.predict(state, u_g[stage]), pr.box_lo, pr.box_hi
                    )
                    xg[stage] = state
            if not np.all(np.isfinite(xg)):
                xg = np.tile(x0, (n_h, 1))
            v0, sg = u_g / su, pr.violation(xg)
        elif warm and self._prev is not None:
            v0, xg, sg = self._prev
            shift = np.concatenate([np.arange(1, n_h), [n_h - 1]])
            v0, xg, sg = v0[shift], xg[shift], sg[shift]
        else:
            u_held = np.tile(u_prev, (n_h, 1))
            xr = rollout(self._eval_model, x0, u_held)
            if not np.all(np.isfinite(xr)):
                xr = np.tile(x0, (n_h + 1, 1))
            v0, xg, sg = u_held / su, xr[1:], pr.violation(xr[1:])
        parts = [v0.ravel(), xg.ravel(), sg.ravel()]
        if pr.wait_h is not None:  # column-major like ca.vec: stage by stage
            parts.append(np.maximum(0.0, pr.wait_excess(xg, v0 * su)).ravel())
        w0 = np.concatenate(parts)
        lbg, ubg = self._constraint_bounds()
        p_model = (np.zeros(0) if self._parameters is None
                   else np.asarray(self._parameters(), dtype=float).ravel())  # fmt: skip
        sol = self._solver(x0=w0, lbx=self._lbw, ubx=self._ubw, lbg=lbg, ubg=ubg,
                           p=np.concatenate([x0, u_prev / su, p_model]))  # fmt: skip
        try:
            stats = self._solver.stats()
        except RuntimeError as exc:  # seen with sqpmethod's eigen-clip convexification
            stats = {"return_status": f"no solver statistics ({exc})".splitlines()[0]}
        w = np.asarray(sol["x"], dtype=float).ravel()
        nv, nx = n_h * m, n_h * n
        v = w[:nv].reshape(n_h, m)
        xs, ss = w[nv : nv + nx].reshape(n_h, n), w[nv + nx : nv + 2 * nx].reshape(n_h, n)
        rs = stats.get("return_status", "unknown")
        if rs in _IPOPT_OK or (rs != "unknown" and bool(stats.get("success"))):
            status = MPCStatus.OPTIMAL
        elif rs == "Maximum_Iterations_Exceeded":
            status = MPCStatus.MAX_ITER
        elif rs == "Infeasible_Problem_Detected":
            status = MPCStatus.INFEASIBLE
        else:
            status = MPCStatus.SOLVER_ERROR
        self._last_rates = v * su
        if np.all(np.isfinite(v)):
            self._prev = (v.copy(), xs.copy(), ss.copy())
            u = pr.clip_rates(v * su)
        else:
            u = np.tile(u_prev, (n_h, 1))
        x = rollout(self._eval_model, x0, u)
        costs = pr.costs(x, u, u_prev)
        return MPCResult(
            rates=u[0],
            u_plan=u,
            x_pred=x,
            objective=costs.objective,
            merit=costs.merit,
            max_violation=costs.max_violation,
            status=status,
            iterations=int(stats.get("iter_count", 0)),
            qp_iterations=0,
            qp_setups=0,
            solve_time=time.perf_counter() - t0,
            message=str(rs),
            config=cfg,
        )


class CasadiSQPMPC(IpoptMPC):
    """The same NLP solved by CasADi's own SQP (``sqpmethod``), a maintained second reference.

    Parameters
    ----------
    step, n, m, config, model, parameters
        As for :class:`IpoptMPC`.
    qpsol : str
        CasADi QP plugin for the subproblems (``"osqp"``, or CasADi's active-set ``"qrqp"``).
    qpsol_options : mapping, optional
        Options of the QP plugin, over the defaults below (a key given replaces the default's:
        ``{"osqp": {...}}`` replaces all of OSQP's own settings).
    sqp_options : mapping, optional
        Options of ``sqpmethod`` (e.g. ``{"max_iter": 100}``). Defaults: the exact Hessian of
        the Lagrangian, not convexified (CasADi 3.8.2's ``convexify_strategy = "eigen-clip"``
        fails in its statistics on these problems; a QP that is not convex is then reported
        by the QP solver and the solve counts as failed), CasADi's default globalisation; with
        OSQP, tolerances of 1e-9 and polishing (OSQP's defaults, 1e-3, leave the SQP's dual
        infeasibility above its tolerance, so it never reports convergence).

    Raises
    ------
    ImportError
        CasADi is not installed.
    """

    def __init__(
        self,
        step: Callable[..., Any],
        n: int,
        m: int,
        config: MPCConfig | None = None,
        *,
        model: DynamicsModel | None = None,
        qpsol: str = "osqp",
        qpsol_options: Mapping[str, object] | None = None,
        sqp_options: Mapping[str, object] | None = None,
        parameters: Callable[[], np.ndarray] | None = None,
    ) -> None:
        if qpsol == "osqp":
            accurate = {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 100_000, "polishing": True}
            quiet: dict[str, object] = {"osqp": {"verbose": False, **accurate}}
        else:
            quiet = {"print_iter": False, "print_header": False}
        opts: dict[str, Any] = {
            "qpsol": qpsol,
            "qpsol_options": {"error_on_fail": False, **quiet, **dict(qpsol_options or {})},
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "print_time": False,
            "error_on_fail": False,
            **dict(sqp_options or {}),
        }
        self._setup(step, n, m, config, model, "sqpmethod", opts, parameters)
