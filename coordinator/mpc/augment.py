"""Models the ramp-aware MPC predicts with: ramp queue states and an offset-free correction.

Both wrap an identified :class:`~rampnet.coordinator.model.DynamicsModel` of the station occupancies
and are themselves DynamicsModels, so the SQP and the linear MPC solve them unchanged.

:class:`RampQueueModel`
    State z = [x (n, %), w (m, veh)], w the vehicles queued at each metered ramp (on the ramp
    plus those waiting to be inserted). With h = T / 3600 (h) and d the ramp demand (veh/h, set
    before each solve from the counts):

        w⁺ = w + h (d − q),   x⁺ = F(x, q),

    q the served flow (veh/h). With ``cap`` (the SQP's default) q is the rate capped by what the
    queue holds, min(u, d + w / h), taken smoothly: w⁺ = β softplus((w + h (d − u)) / β), so
    w⁺ >= 0 and q = d + (w − w⁺) / h; β = ``smoothing_veh``. Without it q = u and the model stays
    affine for an affine F (DMD-MPC); the cap then acts through the soft bound w >= 0 instead.
:class:`OffsetFreeModel`
    Adds a disturbance estimate b to the occupancy part of every prediction (offset-free MPC
    with a constant output disturbance): b is the last one-step prediction error, filtered.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from rampnet.common.errors import MeasurementError
from rampnet.coordinator.model import DynamicsModel

__all__ = ["OffsetFreeModel", "RampQueueModel"]


def _base_masks(model: DynamicsModel) -> tuple[np.ndarray, np.ndarray]:
    """The model's Jacobian sparsity: its own ``jacobian_sparsity()``, else the union of the
    nonzeros at a few points of the typical box (occupancy 0..80 %, rates 200..1800 veh/h)."""
    own = getattr(model, "jacobian_sparsity", None)
    if callable(own):
        mask_a, mask_b = own()
        return np.asarray(mask_a, dtype=bool), np.asarray(mask_b, dtype=bool)
    n, m = len(model.station_ids), len(model.meter_ids)
    rng = np.random.default_rng(0)
    mask_a, mask_b = np.zeros((n, n), dtype=bool), np.zeros((n, m), dtype=bool)
    for _ in range(8):
        a, b = model.jacobians(rng.uniform(0.0, 80.0, n), rng.uniform(200.0, 1800.0, m))
        mask_a |= np.asarray(a) != 0
        mask_b |= np.asarray(b) != 0
    return mask_a, mask_b


def _softplus(z: np.ndarray) -> np.ndarray:
    return np.logaddexp(0.0, z)


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * z))


class RampQueueModel:
    """An occupancy model F augmented by one queue state per meter (see the module docstring).

    Parameters
    ----------
    base : DynamicsModel
        F over n stations and m meters.
    interval_s : float
        Control interval T (s).
    cap : bool
        Served flow capped by what the queue holds (smooth), else the rate.
    smoothing_veh : float
        β of the smooth cap (veh).
    """

    def __init__(
        self,
        base: DynamicsModel,
        interval_s: float,
        *,
        cap: bool = True,
        smoothing_veh: float = 1.0,
    ) -> None:
        self.base = base
        self.n = len(base.station_ids)
        self.m = len(base.meter_ids)
        self.station_ids = (*base.station_ids, *(f"queue:{mid}" for mid in base.meter_ids))
        self.meter_ids = tuple(base.meter_ids)
        self.hours = float(interval_s) / 3600.0
        self.cap = cap
        self.beta = float(smoothing_veh)
        self.demand_veh_h = np.zeros(self.m)

    def set_demand(self, demand_veh_h: Sequence[float] | np.ndarray) -> None:
        """Set the ramp demand d (veh/h, shape (m,)) for the next predictions."""
        d = np.asarray(demand_veh_h, dtype=float)
        if d.shape != (self.m,) or not np.all(np.isfinite(d)) or np.any(d < 0):
            raise MeasurementError(f"ramp demand must be {self.m} finite rates >= 0, got {d!r}")
        self.demand_veh_h = d.copy()

    def _served(self, w: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(w⁺, q, s) with s = ∂w⁺/∂w (the share of the queue's change the rate governs)."""
        pre = w + self.hours * (self.demand_veh_h - u)
        if not self.cap:
            return pre, np.array(u, dtype=float), np.ones(self.m)
        z = pre / self.beta
        w_next = self.beta * _softplus(z)
        served = self.demand_veh_h + (w - w_next) / self.hours
        return w_next, served, _sigmoid(z)

    def queue_step(self, w: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The queues w⁺ (veh, shape (m,)) one step on from queues ``w`` (veh) under rates
        ``u`` (veh/h), the demand as set (the queue part of :meth:`predict`)."""
        return self._served(np.asarray(w, dtype=float), np.asarray(u, dtype=float))[0]

    def served_plan(self, x0: np.ndarray, u_plan: np.ndarray) -> np.ndarray:
        """The flow each stage of a rate plan serves (veh/h, shape (N, m)) from state ``x0``.

        A rate above what its queue can supply serves no more than that supply, so the
        prediction is (nearly) the same with the served flow in its place, while the cap's
        gradient with respect to the rate is zero there: an SQP linearised at such a plan sees
        no effect of metering. :class:`rampnet.coordinator.mpc.sqp.SQPMPC` starts from this plan
        instead.
        """
        w = np.asarray(x0, dtype=float)[self.n :]
        served = np.empty_like(np.asarray(u_plan, dtype=float))
        for k, u in enumerate(np.asarray(u_plan, dtype=float)):
            w, served[k], _ = self._served(w, u)
        return served

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """z(k+1) from z = [occupancy (%), queues (veh)] and rates u (veh/h)."""
        occ, w = x[: self.n], x[self.n :]
        w_next, served, _ = self._served(w, u)
        return np.concatenate([np.asarray(self.base.predict(occ, served), dtype=float), w_next])

    def jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """∂z(k+1)/∂z (n+m, n+m) and ∂z(k+1)/∂u (n+m, m)."""
        n, m = self.n, self.m
        occ, w = x[:n], x[n:]
        _, served, s = self._served(w, u)
        a_b, b_b = (np.asarray(j, dtype=float) for j in self.base.jacobians(occ, served))
        a = np.zeros((n + m, n + m))
        b = np.zeros((n + m, m))
        a[:n, :n] = a_b
        a[n:, n:] = np.diag(s)
        b[n:, :] = np.diag(-self.hours * s)
        if self.cap:
            # q = d + (w − w⁺)/h: ∂q/∂w = (1 − s)/h, ∂q/∂u = s
            a[:n, n:] = b_b * ((1.0 - s) / self.hours)
            b[:n, :] = b_b * s
        else:
            b[:n, :] = b_b
        return a, b

    def jacobian_sparsity(self) -> tuple[np.ndarray, np.ndarray]:
        """Where the Jacobians may be nonzero, from the base model's pattern."""
        n, m = self.n, self.m
        mask_a_b, mask_b_b = _base_masks(self.base)
        mask_a = np.zeros((n + m, n + m), dtype=bool)
        mask_b = np.zeros((n + m, m), dtype=bool)
        mask_a[:n, :n] = mask_a_b
        mask_a[n:, n:] = np.eye(m, dtype=bool)
        mask_b[:n, :] = mask_b_b
        mask_b[n:, :] = np.eye(m, dtype=bool)
        if self.cap:
            mask_a[:n, n:] = mask_b_b
        return mask_a, mask_b

    def casadi_parameters(self) -> np.ndarray:
        """The values the CasADi step takes as parameters (the ramp demand d, veh/h, shape (m,)),
        so that a reference solver built once follows :meth:`set_demand`."""
        return self.demand_veh_h.copy()

    def casadi_step(self, x: Any, u: Any, p: Any = None) -> Any:
        """The same step as a CasADi expression (for the IPOPT reference), if the base has one.

        ``p`` (m, 1), if given, is the demand (veh/h) as a symbol (:meth:`casadi_parameters`
        gives its value); without it the demand as set is a constant of the expression. The
        softplus is written so that it does not overflow for long queues:
        β (max(z, 0) + log1p(exp(−|z|))).
        """
        import casadi as ca

        n = self.n
        d = ca.DM(self.demand_veh_h) if p is None else p
        pre = x[n:] + self.hours * (d - u)
        if self.cap:
            z = pre / self.beta
            w_next = self.beta * (ca.fmax(z, 0) + ca.log1p(ca.exp(-ca.fabs(z))))
            served = d + (x[n:] - w_next) / self.hours
        else:
            w_next, served = pre, u
        return ca.vertcat(self.base.casadi_step(x[:n], served), w_next)  # type: ignore[attr-defined]


class OffsetFreeModel:
    """A model plus a constant disturbance on its first ``n_corrected`` states.

    Parameters
    ----------
    base : DynamicsModel
        The model (possibly a :class:`RampQueueModel`).
    n_corrected : int
        How many leading states (the occupancies) the disturbance acts on.
    """

    def __init__(self, base: DynamicsModel, n_corrected: int) -> None:
        self.base = base
        self.station_ids = tuple(base.station_ids)
        self.meter_ids = tuple(base.meter_ids)
        self.n_corrected = int(n_corrected)
        self.bias = np.zeros(len(self.station_ids))

    def set_bias(self, bias_occ: np.ndarray) -> None:
        """Set the disturbance of the corrected states (%, shape (n_corrected,))."""
        b = np.asarray(bias_occ, dtype=float)
        if b.shape != (self.n_corrected,) or not np.all(np.isfinite(b)):
            raise MeasurementError(f"disturbance must be {self.n_corrected} finite values")
        self.bias[: self.n_corrected] = b

    def served_plan(self, x0: np.ndarray, u_plan: np.ndarray) -> np.ndarray:
        """The base model's served flows (:meth:`RampQueueModel.served_plan`); the plan itself
        when the base has no queues."""
        base_plan = getattr(self.base, "served_plan", None)
        return np.asarray(u_plan, dtype=float) if base_plan is None else base_plan(x0, u_plan)

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.asarray(self.base.predict(x, u), dtype=float) + self.bias

    def jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.base.jacobians(x, u)

    def jacobian_sparsity(self) -> tuple[np.ndarray, np.ndarray]:
        return _base_masks(self.base)

    def casadi_step(self, x: Any, u: Any) -> Any:
        import casadi as ca

        return self.base.casadi_step(x, u) + ca.DM(self.bias)  # type: ignore[attr-defined]
