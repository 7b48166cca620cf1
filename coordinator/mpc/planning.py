"""One MPC step as both the in-process runner and the coordinator process take it.

A :class:`Planner` turns what was measured after an interval (station occupancies, the rates
applied, and for the ramp-aware formulation each ramp's queue and served flow) into either a
plan (rates for the next interval) or no plan, with the solver's record. It keeps the state the
formulation needs between steps: the ramp demand estimate, the offset-free disturbance estimate
and the previous plan (warm start). Keeping it in one place makes the distributed run take
exactly the in-process run's decisions.

Ramp demand (veh/h) is estimated from the counts: the vehicles that joined a ramp's queue in the
interval are its queue's change plus the vehicles served, d = Δw / h + q (h = T / 3600),
filtered exponentially (``DEMAND_FILTER``) to smooth the Poisson arrivals. It is held over the
horizon.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rampnet.common.errors import MeasurementError, ModelError, RateOutOfRangeError
from rampnet.coordinator.model import DynamicsModel
from rampnet.coordinator.mpc import SQPMPC, LinearMPC, MPCConfig, MPCResult
from rampnet.coordinator.mpc.augment import OffsetFreeModel, RampQueueModel
from rampnet.coordinator.mpc.problem import Problem

__all__ = ["DEMAND_FILTER", "WAIT_TOLERANCE_VEH", "PlanOutcome", "Planner", "RampReadings",
           "make_mpc", "wait_record"]  # fmt: skip

#: Weight of the newest interval in the ramp demand estimate (exponential filter), in (0, 1].
DEMAND_FILTER = 0.5

#: A plan's wait row counts as active within this of its limit, as violated beyond it (veh).
WAIT_TOLERANCE_VEH = 0.5


@dataclass(frozen=True)
class PlanOutcome:
    """The result of one MPC step.

    Attributes
    ----------
    rates_veh_h : ndarray, shape (m,), or None
        Rates for the next interval (veh/h); None when the step has no usable plan.
    solver : dict
        ``status``, ``solve_time_s``, ``iterations`` (SQP), ``qp_iterations`` (OSQP's ADMM
        iterations, all QPs), ``objective`` and ``x_pred`` (the plan's predicted states, (N+1)
        lists, occupancies first); with wait limits also :func:`wait_record`'s entries — or
        ``status`` = ``rejected_input`` and ``message`` for a measurement the MPC cannot use.
    """

    rates_veh_h: np.ndarray | None
    solver: dict[str, object] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.rates_veh_h is not None


@dataclass(frozen=True)
class RampReadings:
    """What the ramp-aware formulation needs from each metered ramp after an interval.

    Attributes
    ----------
    queue_veh : ndarray, shape (m,)
        Vehicles queued at the end of the interval: on the ramp plus waiting to be inserted.
    served_veh_h : ndarray, shape (m,)
        Flow past the meter's stop line during the interval (veh/h).
    """

    queue_veh: np.ndarray
    served_veh_h: np.ndarray

    def check(self, m: int) -> None:
        """Raise MeasurementError naming a bad value (wrong size, NaN, negative)."""
        for name in ("queue_veh", "served_veh_h"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (m,):
                raise MeasurementError(f"{name} must have shape ({m},), got {value.shape}")
            bad = np.flatnonzero(~np.isfinite(value) | (value < 0))
            if bad.size:
                i = int(bad[0])
                raise MeasurementError(f"{name}[{i}] = {float(value[i])!r} is not usable")


def wait_record(
    problem: Problem, x_pred: np.ndarray, u_plan: np.ndarray, soft: np.ndarray | None
) -> dict[str, object]:
    """What a plan does with its wait rows w_{l+1} <= (W / 3600) u_l (empty without them).

    Parameters
    ----------
    problem : Problem
        The MPC's problem (its ``wait_h``).
    x_pred : ndarray, shape (N+1, n)
        The plan's prediction (occupancies %, queues veh).
    u_plan : ndarray, shape (N, m)
        Its rates (veh/h).
    soft : ndarray of bool, shape (N, m), or None
        Which rows the last QP had soft (no rate in its box met them), if known.

    Returns
    -------
    dict
        ``wait_on`` (per meter: its wait rows apply, see ``MPCConfig.wait_limits_where``),
        ``wait_active`` (per meter with rows: at some stage the queue is within
        :data:`WAIT_TOLERANCE_VEH` of, or over, what the limit allows), ``wait_violated`` (per
        meter with rows: over it by more than that), ``wait_over_veh`` (their largest excess,
        veh, >= 0) and ``wait_soft`` (per meter: some row soft in the last QP; all False when
        unknown).
    """
    if problem.wait_h is None:
        return {}
    on = np.ones(problem.m, dtype=bool) if problem.wait_on is None else problem.wait_on.copy()
    with np.errstate(invalid="ignore"):
        excess = problem.wait_excess(np.asarray(x_pred, dtype=float)[1:], np.asarray(u_plan))
    excess = np.where(on, excess, -np.inf)
    finite = not bool(np.any(np.isnan(excess) | (excess == np.inf)))
    soft_any = np.zeros(problem.m, dtype=bool) if soft is None else np.any(soft, axis=0)
    return {
        "wait_on": on.tolist(),
        "wait_active": (excess >= -WAIT_TOLERANCE_VEH).any(axis=0).tolist(),
        "wait_violated": (excess > WAIT_TOLERANCE_VEH).any(axis=0).tolist(),
        "wait_over_veh": max(0.0, float(excess.max())) if finite else None,
        "wait_soft": soft_any.tolist(),
    }


def make_mpc(model: DynamicsModel, config: MPCConfig, *, linear: bool) -> SQPMPC | LinearMPC:
    """The one-QP :class:`LinearMPC` (DMD-MPC) or the :class:`SQPMPC` (SINDYc-MPC)."""
    return LinearMPC(model, config) if linear else SQPMPC(model, config)


class Planner:
    """The MPC of one controller with the state it carries between steps.

    Parameters
    ----------
    model : DynamicsModel
        The identified occupancy model (n stations, m meters).
    config : MPCConfig
        The formulation; with ``ramp_queues`` the model is augmented by the ramp queues
        (:class:`~rampnet.coordinator.mpc.augment.RampQueueModel`), with ``offset_free`` corrected
        by the last prediction error (:class:`~rampnet.coordinator.mpc.augment.OffsetFreeModel`).
    linear : bool
        One QP per step (DMD-MPC: the model must be affine; the queue cap then acts through
        the soft bound w >= 0) instead of the SQP.
    """

    def __init__(self, model: DynamicsModel, config: MPCConfig, *, linear: bool) -> None:
        self.config = config
        self.linear = linear
        self.n = len(model.station_ids)
        self.m = len(model.meter_ids)
        self._build(model)
        self._demand: np.ndarray | None = None
        self._last_state: np.ndarray | None = None
        self._bias = np.zeros(self.n)

    @property
    def model(self) -> DynamicsModel:
        """The occupancy model the plans are made on."""
        return self._model

    @property
    def feeds_served_flow(self) -> bool:
        """Whether the occupancy model is fed the served flows (the ramp-queue formulation with
        its cap) rather than the rates: what a model learnt in the loop must be fitted on."""
        return self._queues is not None and self._queues.cap

    def replace_model(self, model: DynamicsModel) -> None:
        """Plan with ``model`` from the next step on (same stations and meters), keeping the
        demand and disturbance estimates; the next solve starts cold."""
        if tuple(model.station_ids) != tuple(self._model.station_ids) or tuple(
            model.meter_ids
        ) != tuple(self._model.meter_ids):
            raise ModelError("a replacement model must have the same stations and meters")
        self._build(model)
        if self._queues is not None and self._demand is not None:
            self._queues.set_demand(self._demand)

    def _build(self, model: DynamicsModel) -> None:
        config, linear = self.config, self.linear
        self._model = model
        inner: DynamicsModel = model
        self._queues: RampQueueModel | None = None
        if config.ramp_queues:
            self._queues = RampQueueModel(
                model, config.interval_s, cap=config.queue_cap and not linear
            )
            inner = self._queues
        self._inner = inner
        self._offset: OffsetFreeModel | None = None
        if config.offset_free:
            self._offset = OffsetFreeModel(inner, self.n)
        self.mpc = make_mpc(self._offset or inner, config, linear=linear)

    @property
    def demand_veh_h(self) -> np.ndarray | None:
        """The current ramp demand estimate (veh/h), None before the first ramp readings."""
        return None if self._demand is None else self._demand.copy()

    @property
    def bias_pct(self) -> np.ndarray:
        """The current disturbance estimate of the occupancies (%)."""
        return self._bias.copy()

    def _update_demand(self, queues: RampQueueModel, ramps: RampReadings) -> None:
        queue = np.asarray(ramps.queue_veh, dtype=float)
        served = np.asarray(ramps.served_veh_h, dtype=float)
        hours = self.config.interval_s / 3600.0
        if self._last_state is None:
            sample = served
        else:
            sample = np.maximum(0.0, (queue - self._last_state[self.n :]) / hours + served)
        self._demand = (
            sample
            if self._demand is None
            else (1.0 - DEMAND_FILTER) * self._demand + DEMAND_FILTER * sample
        )
        queues.set_demand(self._demand)
        limits = self.config.queue_limits
        where = self.config.queue_limits_where
        if limits is not None and where != "always":
            storage = np.broadcast_to(np.asarray(limits, dtype=float), (self.m,))
            bounded = self._demand < self.config.r_max
            if where == "reachable":
                clearable = self.config.horizon * hours * (self.config.r_max - self._demand)
                bounded &= queue - storage <= clearable
            problem = self.mpc.problem
            problem.x_hi[self.n :] = np.where(bounded, storage, np.inf)
            self.mpc.update_state_bounds()
        wait_on = self.mpc.problem.wait_on
        if wait_on is not None and self.config.wait_limits_where == "reachable":
            wait_on[:] = self._wait_reachable(queues, queue)

    def _wait_reachable(self, queues: RampQueueModel, queue: np.ndarray) -> np.ndarray:
        """Per meter, whether r_max brings its queue within the wait limit by the end of the
        horizon (w_N <= (W / 3600) r_max, every rate at r_max, the demand held)."""
        wait_h = self.mpc.problem.wait_h
        assert wait_h is not None  # called only with wait limits
        top = np.full(self.m, self.config.r_max)
        w = np.asarray(queue, dtype=float)
        for _ in range(self.config.horizon):
            w = queues.queue_step(w, top)
        return np.asarray(w <= wait_h * top)

    def observe(
        self,
        occupancy_pct: np.ndarray,
        applied_veh_h: np.ndarray,
        ramps: RampReadings | None = None,
    ) -> None:
        """Update the estimators (ramp demand, disturbance) from a measurement another law's
        rates followed, without planning: the burn-in before the MPC takes over. A measurement
        the MPC could not use is skipped."""
        try:
            self._estimate(occupancy_pct, applied_veh_h, ramps)
        except (MeasurementError, RateOutOfRangeError):
            pass

    def _estimate(
        self,
        occupancy_pct: np.ndarray,
        applied_veh_h: np.ndarray,
        ramps: RampReadings | None,
    ) -> np.ndarray:
        """The checked state, after the demand and disturbance estimates took it in."""
        occupancy = np.asarray(occupancy_pct, dtype=float)
        applied = np.asarray(applied_veh_h, dtype=float)
        state = occupancy
        if self._queues is not None:
            if ramps is None:
                raise MeasurementError("the ramp-aware MPC needs the ramps' queues and flows")
            ramps.check(self.m)
            state = np.concatenate([occupancy, np.asarray(ramps.queue_veh, dtype=float)])
        state = self.mpc.problem.check_x0(state)
        if self._queues is not None and ramps is not None:
            self._update_demand(self._queues, ramps)
        if self._offset is not None and self._last_state is not None:
            with np.errstate(all="ignore"):
                predicted = np.asarray(self._inner.predict(self._last_state, applied))
            error = state[: self.n] - predicted[: self.n]
            if np.all(np.isfinite(error)):
                alpha = self.config.offset_filter
                self._bias = (1.0 - alpha) * self._bias + alpha * error
            self._offset.set_bias(self._bias)
        self._last_state = state
        return state

    def estimate(
        self,
        occupancy_pct: np.ndarray,
        applied_veh_h: np.ndarray,
        ramps: RampReadings | None = None,
    ) -> np.ndarray:
        """Take a measurement into the estimators (ramp demand, disturbance) and return the
        checked state the MPC starts from (occupancies, then with ramp queues the queues).

        :meth:`plan` is this, then :meth:`solve`; a caller that solves one step several times
        (the district MPC's iterations) estimates once and solves each time.

        Raises
        ------
        MeasurementError, RateOutOfRangeError
            A measurement the MPC cannot use.
        """
        return self._estimate(occupancy_pct, np.asarray(applied_veh_h, dtype=float), ramps)

    def solve(self, state: np.ndarray, applied_veh_h: np.ndarray) -> tuple[PlanOutcome, MPCResult]:
        """Solve the MPC from ``state`` (as :meth:`estimate` returned it) after ``applied_veh_h``.

        Returns
        -------
        outcome : PlanOutcome
        result : MPCResult
            The solver's own result (the whole plan and its prediction).

        Raises
        ------
        MeasurementError, RateOutOfRangeError
            A state or rate the MPC cannot use.
        """
        result = self.mpc.solve(state, np.asarray(applied_veh_h, dtype=float))
        solver: dict[str, object] = {
            "status": result.status.value,
            "solve_time_s": result.solve_time,
            "iterations": result.iterations,
            "qp_iterations": result.qp_iterations,
            "objective": result.objective,
            "x_pred": np.asarray(result.x_pred, dtype=float).tolist(),
        }
        solver.update(wait_record(self.mpc.problem, result.x_pred, result.u_plan,
                                  self.mpc.wait_soft))  # fmt: skip
        if not result.ok:
            return PlanOutcome(None, solver), result
        return PlanOutcome(np.asarray(result.rates, dtype=float).copy(), solver), result

    def plan(
        self,
        occupancy_pct: np.ndarray,
        applied_veh_h: np.ndarray,
        ramps: RampReadings | None = None,
    ) -> PlanOutcome:
        """Solve the MPC from the measured state.

        Parameters
        ----------
        occupancy_pct : ndarray, shape (n,)
            Station occupancies of the interval just measured (%).
        applied_veh_h : ndarray, shape (m,)
            Rates applied during that interval (veh/h).
        ramps : RampReadings, optional
            Queues and served flows; required with ``ramp_queues``.
        """
        try:
            applied = np.asarray(applied_veh_h, dtype=float)
            state = self._estimate(occupancy_pct, applied, ramps)
            return self.solve(state, applied)[0]
        except (MeasurementError, RateOutOfRangeError) as exc:
            return PlanOutcome(None, {"status": "rejected_input", "message": str(exc)})
