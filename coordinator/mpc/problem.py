"""The MPC problem resolved against a model's dimensions: weights, bounds, costs, input checks.

Shared by the SQP, the linear MPC and the CasADi reference, so all of them minimise (and report)
exactly the same function.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from rampnet.common.errors import ConfigError, MeasurementError, RateOutOfRangeError
from rampnet.coordinator.model import DynamicsModel
from rampnet.coordinator.mpc.config import MPCConfig, Weight

__all__ = [
    "Costs",
    "Predictor",
    "Problem",
    "check_u_prev",
    "check_x0",
    "rollout",
]

#: Rates this far outside [r_min, r_max] (veh/h) are accepted as rounding and clipped.
RATE_TOLERANCE = 1.0e-6


class Predictor(Protocol):
    """What :func:`rollout` needs of a model: the one-step prediction of a
    :class:`~rampnet.coordinator.model.DynamicsModel` (which satisfies it)."""

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x(k+1) (%, shape (n,)) from occupancy ``x`` (%, (n,)) and rates ``u`` (veh/h, (m,))."""
        ...


def _vector(name: str, value: Weight, size: int, what: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.full(size, float(arr))
    if arr.shape != (size,):
        raise ConfigError(f"{name} has {arr.size} entries, the model has {size} {what}")
    return arr.copy()


@dataclass(frozen=True)
class Costs:
    """Costs of a plan (see :class:`rampnet.coordinator.mpc.config.MPCConfig` for the terms)."""

    objective: float
    """The study's J (tracking + R-weighted rate changes)."""
    merit: float
    """J + rate regularisation + slack penalty (+ the wait rows' penalty): the minimised
    function."""
    max_violation: float
    """Largest state-bound violation (%)."""
    max_wait_violation: float = 0.0
    """Largest excess of a queue over what its wait limit allows, w_{l+1} − (W / 3600) u_l
    (veh; 0 without wait limits or when every wait row holds)."""


@dataclass(frozen=True, eq=False)
class Problem:
    """An :class:`MPCConfig` resolved for the model's state and input sizes (internal units).

    The state is x = [occupancies (n_occ, %)] or, with ``config.ramp_queues``, [occupancies,
    ramp queues (m, veh)]. Every state carries its own weights and soft bounds, so all
    formulations share one cost: per stage l = 1..N

        Σ_i stage_q[l, i] x_i² + stage_c[l, i] x_i   (+ stage_const, see ``costs``)

    plus the rate-change terms, the rate regularisation and the soft-bound penalty
    Σ_i rho1_i s_i + rho2_i s_i², x_lo − s <= x <= x_hi + s.

    Attributes
    ----------
    n, m, horizon : int
        States (n = n_occ, or n_occ + m with ramp queues), meters, horizon N.
    n_occ : int
        Occupancy states (the first ``n_occ``).
    stage_q : ndarray, shape (N, n)
        Quadratic state weights of stages 1..N.
    stage_c : ndarray, shape (N, n)
        Linear state weights of stages 1..N.
    stage_const : float
        Constant part of the state cost (so that the study's tracking cost is exact).
    target : ndarray, shape (n,)
        ô (%) for the occupancies, 0 for queues (what the tracking part aims at).
    x_lo, x_hi : ndarray, shape (n,)
        Soft state bounds (x_hi may be +inf).
    rho1, rho2 : ndarray, shape (n,)
        Linear and quadratic penalty per unit of bound violation and stage.
    box_lo, box_hi : ndarray, shape (n,)
        Physical range of each state (occupancy 0..100 %, queues >= 0): measured states are
        checked against it and multiple shooting clips into it.
    probe_lo, probe_hi : ndarray, shape (n,)
        A finite box of typical states (for probing a model's Jacobians).
    r : ndarray, shape (m,)
        R diagonal, per (veh/h)².
    w_dv : ndarray, shape (m,)
        Weight of the squared scaled rate change: R · s_u² + ε.
    v_lo, v_hi : float
        Rate bounds in scaled units (r / s_u).
    w_du : ndarray, shape (m,)
        Merit weight per (veh/h)² of rate change: R + ε / s_u².
    blocks : ndarray of int, shape (N,)
        Block index of each stage's rates (``config.move_blocks``; 0..N-1 when unblocked).
    wait_h : ndarray, shape (m,), or None
        Each meter's wait limit W / 3600 (h): the wait rows w_{l+1} − wait_h · u_l <= 0 (None:
        no wait rows).
    wait_rho1, wait_rho2 : float
        Linear and quadratic penalty per vehicle (and vehicle²) and stage of a wait row's
        excess.
    wait_on : ndarray of bool, shape (m,), or None
        Which meters' wait rows apply (changed in place by the planner under
        ``wait_limits_where = "reachable"``; the QP takes it in at every solve).
    """

    config: MPCConfig
    n: int
    m: int
    horizon: int
    n_occ: int
    stage_q: np.ndarray
    stage_c: np.ndarray
    stage_const: float
    target: np.ndarray
    x_lo: np.ndarray
    x_hi: np.ndarray
    rho1: np.ndarray
    rho2: np.ndarray
    box_lo: np.ndarray
    box_hi: np.ndarray
    probe_lo: np.ndarray
    probe_hi: np.ndarray
    r: np.ndarray
    w_dv: np.ndarray
    v_lo: float
    v_hi: float
    w_du: np.ndarray
    blocks: np.ndarray
    wait_h: np.ndarray | None = None
    wait_rho1: float = 0.0
    wait_rho2: float = 0.0
    wait_on: np.ndarray | None = None

    @classmethod
    def build(cls, config: MPCConfig, n: int, m: int) -> Problem:
        """Resolve ``config`` for a model with ``n`` states and ``m`` inputs."""
        n_occ = n - m if config.ramp_queues else n
        if n_occ < 1 or m < 1:
            raise ConfigError(
                f"the model needs at least one station and one meter, got {n} states and m={m}"
                + (" (with ramp queues: n stations + m queues)" if config.ramp_queues else "")
            )
        n_q = n - n_occ
        q = _vector("q_weight", config.q_weight, n_occ, "stations")
        p = _vector("p_weight", config.p_weight, n_occ, "stations")
        r = _vector("r_weight", config.r_weight, m, "meters")
        target_occ = _vector("target", config.target, n_occ, "stations")
        n_h = config.horizon
        quad = np.zeros((n_h, n))
        quad[:, :n_occ] = np.vstack([np.tile(q, (n_h - 1, 1)), p[None, :]])
        target = np.concatenate([target_occ, np.zeros(n_q)])
        lin = -2.0 * quad * target
        const = float(np.sum(quad * target**2))
        hours = config.interval_s / 3600.0
        if config.tts_weight > 0:
            kappa = _vector("vehicles_per_pct", config.vehicles_per_pct, n_occ, "stations")
            lin[:, :n_occ] += config.tts_weight * hours * kappa
            lin[:, n_occ:] += config.tts_weight * hours
        if config.queue_weight > 0:
            lin[:, n_occ:] += config.queue_weight
        if config.throughput_weight > 0:
            cap = _vector("fd_capacity_veh_h", config.fd_capacity_veh_h, n_occ, "stations")
            crit = _vector("fd_critical_pct", config.fd_critical_pct, n_occ, "stations")
            # minus the vehicles passing each station in a stage, q(x) = C (2 x/o_c − (x/o_c)²)
            w = config.throughput_weight * hours * cap
            quad[:, :n_occ] += w / crit**2
            lin[:, :n_occ] -= 2.0 * w / crit
        x_hi_occ = _vector("x_max", config.x_max, n_occ, "stations")
        limits = (
            np.full(n_q, np.inf)
            if config.queue_limits is None
            else _vector("queue_limits", config.queue_limits, n_q, "meters")
        )
        x_lo = np.concatenate([np.full(n_occ, config.x_min), np.zeros(n_q)])
        x_hi = np.concatenate([x_hi_occ, limits])
        rho1 = np.concatenate([np.full(n_occ, config.slack_penalty),
                               np.full(n_q, config.queue_penalty)])  # fmt: skip
        rho2 = np.concatenate([np.full(n_occ, config.slack_penalty_quadratic),
                               np.full(n_q, 1.0e-3)])  # fmt: skip
        box_lo = np.zeros(n)
        box_hi = np.concatenate([np.full(n_occ, 100.0), np.full(n_q, np.inf)])
        probe_hi = np.concatenate([x_hi_occ, np.where(np.isfinite(limits), limits, 100.0)])
        su = config.rate_scale
        wait_h = (
            None
            if config.wait_limits_s is None
            else _vector("wait_limits_s", config.wait_limits_s, m, "meters") / 3600.0
        )
        blocks = (
            np.repeat(np.arange(len(config.move_blocks)), config.move_blocks)
            if config.move_blocks
            else np.arange(n_h)
        )
        return cls(
            config=config,
            n=n,
            m=m,
            horizon=n_h,
            n_occ=n_occ,
            stage_q=quad,
            stage_c=lin,
            stage_const=const,
            target=target,
            x_lo=x_lo,
            x_hi=x_hi,
            rho1=rho1,
            rho2=rho2,
            box_lo=box_lo,
            box_hi=box_hi,
            probe_lo=x_lo.copy(),
            probe_hi=probe_hi,
            r=r,
            w_dv=r * su**2 + config.du_regularisation,
            v_lo=config.r_min / su,
            v_hi=config.r_max / su,
            w_du=r + config.du_regularisation / su**2,
            blocks=blocks,
            wait_h=wait_h,
            wait_rho1=config.wait_penalty if wait_h is not None else 0.0,
            wait_rho2=1.0e-3 if wait_h is not None else 0.0,
            wait_on=np.ones(m, dtype=bool) if wait_h is not None else None,
        )

    @classmethod
    def for_model(cls, config: MPCConfig, model: DynamicsModel) -> Problem:
        """Resolve ``config`` for ``model``'s state and meter counts."""
        return cls.build(config, len(model.station_ids), len(model.meter_ids))

    @property
    def state_scale(self) -> np.ndarray:
        """Each state's unit inside the QP, in its own unit, shape (n,): 1 for the occupancies
        (%), ``config.queue_scale`` for the ramp queues (veh per internal unit)."""
        scale = np.ones(self.n)
        scale[self.n_occ :] = self.config.queue_scale
        return scale

    def scaled(self, scale: np.ndarray) -> Problem:
        """The same problem in the states x̃ = x / ``scale`` (per state, shape (n,), > 0).

        Weights, bounds and penalties change with the unit so that every cost is the same
        function: stage_q · scale², stage_c · scale, rho1 · scale, rho2 · scale² (the slack s̃ =
        s / scale), bounds, target and boxes / scale. An all-ones ``scale`` returns ``self``.

        Raises
        ------
        ConfigError
            ``scale`` is not n finite values > 0.
        """
        d = np.asarray(scale, dtype=float)
        if d.shape != (self.n,) or not np.all(np.isfinite(d)) or np.any(d <= 0):
            raise ConfigError(f"a state scale must be {self.n} finite values > 0, got {d!r}")
        if np.all(d == 1.0):
            return self
        return dataclasses.replace(
            self,
            stage_q=self.stage_q * d**2,
            stage_c=self.stage_c * d,
            target=self.target / d,
            x_lo=self.x_lo / d,
            x_hi=self.x_hi / d,
            rho1=self.rho1 * d,
            rho2=self.rho2 * d**2,
            box_lo=self.box_lo / d,
            box_hi=self.box_hi / d,
            probe_lo=self.probe_lo / d,
            probe_hi=self.probe_hi / d,
        )

    @property
    def blocked(self) -> bool:
        """True when some stages share their rates (move blocking)."""
        return bool(self.config.move_blocks) and len(self.config.move_blocks) < self.horizon

    def block_plan(self, u_plan: np.ndarray) -> np.ndarray:
        """A plan (N, m) made constant over each move block (its blocks' means)."""
        if not self.blocked:
            return u_plan
        out = np.empty_like(u_plan)
        for b in range(int(self.blocks[-1]) + 1):
            rows = self.blocks == b
            out[rows] = u_plan[rows].mean(axis=0)
        return out

    def wait_excess(self, x_states: np.ndarray, u_plan: np.ndarray) -> np.ndarray:
        """Each wait row's w_{l+1} − (W / 3600) u_l (veh, shape (N, m); <= 0 where it holds),
        whether or not the row applies (``wait_on``).

        Parameters
        ----------
        x_states : ndarray, shape (N, n)
            States x_1..x_N (occupancies %, queues veh).
        u_plan : ndarray, shape (N, m)
            Rates u_0..u_{N-1} (veh/h).

        Raises
        ------
        ConfigError
            The problem has no wait limits.
        """
        if self.wait_h is None:
            raise ConfigError("this MPC problem has no wait limits (MPCConfig.wait_limits_s)")
        return x_states[:, self.n_occ :] - self.wait_h * u_plan

    def _wait_penalty(self, x_states: np.ndarray, u_plan: np.ndarray) -> tuple[float, float]:
        """Penalty of the wait rows' excess and the largest excess (veh), (0, 0) without."""
        if self.wait_h is None:
            return 0.0, 0.0
        over = np.maximum(0.0, self.wait_excess(x_states, u_plan))
        if self.wait_on is not None and not self.wait_on.all():
            over = over * self.wait_on
        if not over.any():
            return 0.0, 0.0
        pen = self.wait_rho1 * float(over.sum()) + self.wait_rho2 * float(np.vdot(over, over))
        return pen, float(over.max())

    def violation(self, x: np.ndarray) -> np.ndarray:
        """State-bound violation of states ``x`` (..., n), in each state's unit."""
        return np.maximum(0.0, np.maximum(x - self.x_hi, self.x_lo - x))

    @property
    def stage_residual(self) -> np.ndarray:
        """The linear weights beyond the tracking term, shape (N, n): the state cost is
        Σ stage_q (x − target)² + stage_residual · x + residual_const (zero for the study)."""
        return self.stage_c + 2.0 * self.stage_q * self.target

    @property
    def residual_const(self) -> float:
        """Constant of the state cost in the tracking form (see :attr:`stage_residual`)."""
        return self.stage_const - float(np.sum(self.stage_q * self.target**2))

    def state_cost(self, x_states: np.ndarray) -> float:
        """The state part of the objective over stages 1..N (``x_states`` shape (N, n))."""
        dev = x_states - self.target
        value = float(np.vdot(self.stage_q * dev, dev))
        if self.config.economic or self.config.ramp_queues:
            value += float(np.vdot(self.stage_residual, x_states)) + self.residual_const
        return value

    def state_gradient(self, x_states: np.ndarray) -> np.ndarray:
        """Its gradient with respect to ``x_states``, shape (N, n)."""
        return 2.0 * self.stage_q * x_states + self.stage_c

    def costs(self, x_pred: np.ndarray, u_plan: np.ndarray, u_prev: np.ndarray) -> Costs:
        """Costs of a plan.

        Parameters
        ----------
        x_pred : ndarray, shape (N+1, n)
            States x_0..x_N; x_0 carries no cost.
        u_plan : ndarray, shape (N, m)
            Rates (veh/h).
        u_prev : ndarray, shape (m,)
            Last applied rates (veh/h).

        Returns
        -------
        Costs
            ``inf`` merit and objective when the states are not finite.
        """
        x = x_pred[1:]
        if not np.all(np.isfinite(x)):
            return Costs(objective=np.inf, merit=np.inf, max_violation=np.inf)
        track = self.state_cost(x)
        du2 = self._du2(u_plan, u_prev)
        move = float(np.vdot(self.r, du2.sum(axis=0)))
        reg = self.config.du_regularisation / self.config.rate_scale**2 * float(du2.sum())
        pen, worst = self._penalty(x)
        wait_pen, wait_worst = self._wait_penalty(x, u_plan)
        return Costs(objective=track + move, merit=track + move + reg + pen + wait_pen,
                     max_violation=worst, max_wait_violation=wait_worst)  # fmt: skip

    def merit(self, x_states: np.ndarray, u_plan: np.ndarray, u_prev: np.ndarray) -> float:
        """The merit of a plan (``Costs.merit``, computed faster; ``inf`` if not finite).

        Parameters
        ----------
        x_states : ndarray, shape (N, n)
            States x_1..x_N, without x_0.
        u_plan : ndarray, shape (N, m)
            Rates (veh/h).
        u_prev : ndarray, shape (m,)
            Last applied rates (veh/h).
        """
        value = self.state_cost(x_states)
        value += float(np.vdot(self.w_du, self._du2(u_plan, u_prev).sum(axis=0)))
        if not np.isfinite(value):
            return np.inf
        return value + self._penalty(x_states)[0] + self._wait_penalty(x_states, u_plan)[0]

    @staticmethod
    def _du2(u_plan: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        du = u_plan.copy()
        du[1:] -= u_plan[:-1]
        du[0] -= u_prev
        return du * du

    def _penalty(self, x: np.ndarray) -> tuple[float, float]:
        """Slack penalty and largest violation of states ``x`` (N, n)."""
        if np.all(x <= self.x_hi) and np.all(x >= self.x_lo):
            return 0.0, 0.0
        viol = self.violation(x)
        pen = float(np.sum(viol @ self.rho1)) + float(np.sum((viol * viol) @ self.rho2))
        return pen, float(viol.max())

    def clip_rates(self, u: np.ndarray) -> np.ndarray:
        """Rates clipped into [r_min, r_max] (veh/h)."""
        return np.clip(u, self.config.r_min, self.config.r_max)

    def check_x0(self, x0: object) -> np.ndarray:
        """Validate a measured state: occupancies as :func:`check_x0`, queues finite, >= 0 veh.

        Raises
        ------
        MeasurementError
            Wrong shape or an unusable value, naming its index and value.
        """
        x = np.array(x0, dtype=float, copy=True)
        if x.shape != (self.n,):
            raise MeasurementError(f"x0 must have shape ({self.n},), got {x.shape}")
        check_x0(x[: self.n_occ], self.n_occ)
        queues = x[self.n_occ :]
        bad = np.flatnonzero(~(queues >= 0.0) | ~np.isfinite(queues))
        if bad.size:
            i = self.n_occ + int(bad[0])
            raise MeasurementError(
                f"x0[{i}] = {float(x[i])!r} veh is not a usable ramp queue (need finite, >= 0)"
            )
        return x


def check_x0(x0: object, n: int) -> np.ndarray:
    """Validate a measured state.

    Parameters
    ----------
    x0 : array_like, shape (n,)
        Occupancy (%), finite, in [0, 100].
    n : int
        Expected size.

    Returns
    -------
    ndarray, shape (n,)
        A float copy.

    Raises
    ------
    MeasurementError
        Wrong shape, a non-finite value, or a value outside [0, 100] %; the message names the
        offending station index and value.
    """
    x = np.array(x0, dtype=float, copy=True)
    if x.shape != (n,):
        raise MeasurementError(f"x0 must have shape ({n},), got {x.shape}")
    if 0.0 <= x.min() and x.max() <= 100.0:  # also False for NaN
        return x
    bad = np.flatnonzero(~np.isfinite(x) | (x < 0.0) | (x > 100.0))
    if bad.size:
        i = int(bad[0])
        raise MeasurementError(
            f"x0[{i}] = {float(x[i])!r} % is not a usable occupancy (need finite, 0..100 %)"
        )
    return x


def check_u_prev(u_prev: object, m: int, r_min: float, r_max: float) -> np.ndarray:
    """Validate the last applied rates.

    Parameters
    ----------
    u_prev : array_like, shape (m,)
        Rates (veh/h), finite, in [r_min, r_max] (up to :data:`RATE_TOLERANCE`).
    m : int
        Expected size.
    r_min, r_max : float
        Bounds (veh/h).

    Returns
    -------
    ndarray, shape (m,)
        A float copy, clipped into the bounds.

    Raises
    ------
    RateOutOfRangeError
        Wrong shape, a non-finite value or a value outside the bounds, naming it.
    """
    u = np.array(u_prev, dtype=float, copy=True)
    if u.shape != (m,):
        raise RateOutOfRangeError(f"u_prev must have shape ({m},), got {u.shape}")
    lo, hi = u.min(), u.max()
    if r_min <= lo and hi <= r_max:  # also False for NaN
        return u
    bad = np.flatnonzero(
        ~np.isfinite(u) | (u < r_min - RATE_TOLERANCE) | (u > r_max + RATE_TOLERANCE)
    )
    if bad.size:
        i = int(bad[0])
        raise RateOutOfRangeError(
            f"u_prev[{i}] = {float(u[i])!r} veh/h is outside [{r_min}, {r_max}] or not finite"
        )
    return np.clip(u, r_min, r_max)


def rollout(model: Predictor, x0: np.ndarray, u_plan: np.ndarray) -> np.ndarray:
    """Simulate the model under a rate plan.

    Parameters
    ----------
    model : Predictor
        The model F (a :class:`~rampnet.coordinator.model.DynamicsModel`, or anything with its
        ``predict``).
    x0 : ndarray, shape (n,)
        Initial occupancy (%).
    u_plan : ndarray, shape (N, m)
        Rates (veh/h).

    Returns
    -------
    ndarray, shape (N+1, n)
        x_0..x_N (%). Once a prediction is non-finite the rest is NaN.

    Raises
    ------
    ValueError
        The model returned an array that does not fit shape (n,).
    """
    n_h, n = u_plan.shape[0], x0.shape[0]
    x = np.empty((n_h + 1, n))
    x[0] = x0
    predict = model.predict
    for k in range(n_h):
        x[k + 1] = predict(x[k], u_plan[k])  # raises on a wrong shape (broadcast error)
    finite = np.isfinite(x).all(axis=1)
    if not finite.all():
        x[int(np.argmin(finite)) :] = np.nan
    return x
