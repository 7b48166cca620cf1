"""Learning in the loop: a model that keeps being corrected on the data its own plans produce.

One mechanism for the in-process MPC (``rampnet compare``) and the coordinator process
(``rampnet launch``). An :class:`OnlineLearner` starts from a model (a model file's), keeps a
window of the latest transitions (x(k), u(k+1)) → x(k+1) the controller sees, and every
``refit_every`` steps fits in a background thread a *candidate*: the starting model plus an
affine correction of its one-step residuals,

    x(k+1) = F0(x(k), u) + A x(k) + B u + c,

by ridge regression (scikit-learn) on the window with forgetting weights λ^age, the latest
``gate_steps`` transitions held out. The candidate replaces the current model only through a
gate: on those held-out steps (which neither fit saw) it must predict better than the current
model by ``gate_margin`` one step and ``gate_horizon`` steps ahead (RMSE over every station, %),
and beat persistence, the forecast that nothing changes, on both too (``must_beat_persistence``):
a candidate better than a poor current model but worse than holding the last measurement would
steer by a worse forecast than no model at all. Every swap and every
rejected candidate is logged with the figures that decided it (:class:`ModelEvent`); a fit that
raises or gives a rejected candidate leaves the current model in place, so control never stops.

The correction form keeps the candidate well posed on the few dozen transitions one hour of
control gives (n (n + m + 1) coefficients under a ridge penalty, against the polynomial
library's hundreds), and needs none of the starting model's training data.

The in-process runner waits for a candidate at the step after it was started (``wait_s=None``,
deterministic); the coordinator process waits at most ``wait_s`` for it there (a fit takes
milliseconds: the same step as in-process) and otherwise takes it at a later step, so no plan is
held past its deadline by a fit.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rampnet.common.errors import ConfigError, ModelError
from rampnet.coordinator.model import DynamicsModel

__all__ = [
    "CorrectedModel",
    "ModelEvent",
    "OnlineConfig",
    "OnlineLearner",
    "gate_figures",
    "gate_verdict",
]


@dataclass(frozen=True)
class OnlineConfig:
    """Settings of learning in the loop (one recipe for every network).

    Attributes
    ----------
    refit_every : int
        Steps between the starts of two candidate fits (K, >= 1).
    window_steps : int
        Transitions kept (the latest; older ones are dropped), >= gate_steps + min_fit_steps.
    forgetting : float
        Weight factor per step of age in (0, 1]: a transition ``a`` steps old weighs λ^a in the
        fit (1: a plain sliding window).
    gate_steps : int
        Latest transitions held out of a candidate's fit to judge it (>= gate_horizon).
    gate_horizon : int
        The N of the gate's N-step check (>= 1).
    min_fit_steps : int
        Fewer transitions to fit on than this: no candidate yet.
    ridge : float
        Ridge penalty (scikit-learn ``alpha``, > 0) on standardised regressors.
    gate_margin : float
        Relative improvement on the current model a candidate must show, one step and N steps
        ahead, in [0, 1): a few held-out steps let a candidate that fits noise win by chance.
    must_beat_persistence : bool
        A candidate must also predict better than persistence one step and N steps ahead on the
        held-out steps (True); False asks that only where the current model beats persistence
        one step ahead (the rule measured first, which let in candidates worse than persistence).
    """

    refit_every: int = 5
    window_steps: int = 60
    forgetting: float = 0.97
    gate_steps: int = 6
    gate_horizon: int = 3
    min_fit_steps: int = 12
    ridge: float = 10.0
    gate_margin: float = 0.1
    must_beat_persistence: bool = True

    def __post_init__(self) -> None:
        where = "online learning"
        for name in ("refit_every", "gate_steps", "gate_horizon", "min_fit_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"{where}: {name} must be an integer >= 1, got {value!r}")
        if self.gate_horizon > self.gate_steps:
            raise ConfigError(
                f"{where}: gate_horizon ({self.gate_horizon}) must not exceed gate_steps "
                f"({self.gate_steps})"
            )
        if self.window_steps < self.gate_steps + self.min_fit_steps:
            raise ConfigError(
                f"{where}: window_steps ({self.window_steps!r}) must hold gate_steps + "
                f"min_fit_steps ({self.gate_steps + self.min_fit_steps})"
            )
        if not 0.0 < float(self.forgetting) <= 1.0:
            raise ConfigError(f"{where}: forgetting must be in (0, 1], got {self.forgetting!r}")
        if not 0.0 <= float(self.gate_margin) < 1.0:
            raise ConfigError(f"{where}: gate_margin must be in [0, 1), got {self.gate_margin!r}")
        if not isinstance(self.must_beat_persistence, bool):
            raise ConfigError(
                f"{where}: must_beat_persistence must be true or false, got "
                f"{self.must_beat_persistence!r}"
            )
        if not float(self.ridge) > 0.0 or not np.isfinite(self.ridge):
            raise ConfigError(f"{where}: ridge must be a finite number > 0, got {self.ridge!r}")


@dataclass(frozen=True)
class CorrectedModel:
    """A model plus an affine correction: F(x, u) = F0(x, u) + A x + B u + c.

    Satisfies :class:`~rampnet.coordinator.model.DynamicsModel`; x in %, u in veh/h.

    Attributes
    ----------
    base : DynamicsModel
        F0, the model the learning started from.
    a : ndarray, shape (n, n)
    b : ndarray, shape (n, m)
        Per veh/h.
    c : ndarray, shape (n,)
        %.
    """

    base: DynamicsModel
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray

    @property
    def station_ids(self) -> tuple[str, ...]:
        return tuple(self.base.station_ids)

    @property
    def meter_ids(self) -> tuple[str, ...]:
        return tuple(self.base.meter_ids)

    @property
    def kind(self) -> str:
        return str(getattr(self.base, "kind", "model"))

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        return np.asarray(self.base.predict(x, u)) + self.a @ x + self.b @ u + self.c

    def jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a0, b0 = self.base.jacobians(x, u)
        return np.asarray(a0) + self.a, np.asarray(b0) + self.b


@dataclass(frozen=True)
class ModelEvent:
    """A candidate the gate judged: swapped in (``accepted``) or rejected, with its figures.

    Attributes
    ----------
    k : int
        Step at which the gate decided (the candidate plans from this step on if accepted).
    version : int
        The model version planning from ``k`` on (the new one if accepted).
    accepted : bool
    reason : str
        Why (which figure decided), or the fit's error.
    figures : dict
        ``rmse_1_pct`` and ``rmse_n_pct`` of ``candidate``, ``current`` and ``persistence``
        on the gate's held-out steps (RMSE over every station, %), ``fit_steps``,
        ``gate_steps``, ``fit_time_s``.
    """

    k: int
    version: int
    accepted: bool
    reason: str
    figures: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"k": self.k, "version": self.version, "accepted": self.accepted,
                "reason": self.reason, **self.figures}  # fmt: skip


def _rollout_errors(
    model: DynamicsModel | None, x: np.ndarray, u: np.ndarray, horizon: int
) -> tuple[float, float]:
    """RMSE (%) one step and ``horizon`` steps ahead over transitions x[j], u[j] → x[j + 1].

    ``x`` has shape (T + 1, n), ``u`` (T, m); ``model`` None is persistence. The N-step error
    rolls the model out from every start j with T - j >= horizon on the recorded inputs.
    """
    steps = len(u)
    one: list[np.ndarray] = []
    far: list[np.ndarray] = []
    for j in range(steps):
        xj = x[j]
        for h in range(min(horizon, steps - j)):
            xj = xj if model is None else np.asarray(model.predict(xj, u[j + h]), dtype=float)
            if h == 0:
                one.append(xj - x[j + 1])
            if h == horizon - 1:
                far.append(xj - x[j + horizon])
    rmse_1 = float(np.sqrt(np.mean(np.square(one)))) if one else float("nan")
    rmse_n = float(np.sqrt(np.mean(np.square(far)))) if far else float("nan")
    return rmse_1, rmse_n


def gate_figures(
    candidate: DynamicsModel,
    current: DynamicsModel,
    x: np.ndarray,
    u: np.ndarray,
    horizon: int,
) -> dict[str, float]:
    """The gate's figures on held-out transitions (see :func:`_rollout_errors` for shapes)."""
    figures: dict[str, float] = {}
    for name, model in (("candidate", candidate), ("current", current), ("persistence", None)):
        with np.errstate(all="ignore"):
            rmse_1, rmse_n = _rollout_errors(model, x, u, horizon)
        figures[f"{name}_rmse_1_pct"] = rmse_1
        figures[f"{name}_rmse_n_pct"] = rmse_n
    return figures


def gate_verdict(
    figures: dict[str, float], margin: float, must_beat_persistence: bool = True
) -> tuple[bool, str]:
    """Whether the gate lets a candidate in, and which figure decided (see the module docstring)."""
    c1, cn = figures["candidate_rmse_1_pct"], figures["candidate_rmse_n_pct"]
    k1, kn = figures["current_rmse_1_pct"], figures["current_rmse_n_pct"]
    p1, pn = figures["persistence_rmse_1_pct"], figures["persistence_rmse_n_pct"]
    keep = 1.0 - margin
    if not (np.isfinite(c1) and np.isfinite(cn)):
        return False, "the candidate's predictions are not finite"
    if not c1 < keep * k1:
        return False, f"1-step {c1:.3f} % not below {keep:g} x the current model's {k1:.3f} %"
    if not cn < keep * kn:
        return False, f"N-step {cn:.3f} % not below {keep:g} x the current model's {kn:.3f} %"
    if must_beat_persistence:
        if not c1 < p1:
            return False, f"1-step {c1:.3f} % not below persistence's {p1:.3f} %"
        if not cn < pn:
            return False, f"N-step {cn:.3f} % not below persistence's {pn:.3f} %"
    elif not c1 < p1 and k1 < p1:
        # a current model worse than persistence may be replaced by a better one that is still
        # worse; a current model better than persistence only by one that stays better
        return False, f"1-step {c1:.3f} % not below persistence's {p1:.3f} %"
    return (
        True,
        f"1-step {c1:.3f} < {k1:.3f} %, N-step {cn:.3f} < {kn:.3f} %, persistence {p1:.3f} / "
        f"{pn:.3f} %",
    )


def fit_correction(
    base: DynamicsModel,
    x: np.ndarray,
    u: np.ndarray,
    weights: np.ndarray,
    ridge: float,
) -> CorrectedModel:
    """The base model corrected by a ridge fit of its one-step residuals.

    Parameters
    ----------
    base : DynamicsModel
    x : ndarray, shape (T + 1, n)
        Occupancies (%), consecutive.
    u : ndarray, shape (T, m)
        The model's inputs between them (veh/h).
    weights : ndarray, shape (T,)
        Sample weights (> 0).
    ridge : float
        scikit-learn ``Ridge`` alpha on standardised regressors.

    Raises
    ------
    ModelError
        If the data or the fit are not finite.
    """
    from sklearn.linear_model import Ridge
    from sklearn.preprocessing import StandardScaler

    x0, x1 = x[:-1], x[1:]
    with np.errstate(all="ignore"):
        predicted = np.array([base.predict(xi, ui) for xi, ui in zip(x0, u, strict=True)])
    residual = x1 - predicted
    z = np.hstack([x0, u])
    if not (np.all(np.isfinite(z)) and np.all(np.isfinite(residual))):
        raise ModelError("online fit: recorded data or the model's residuals are not finite")
    scaler = StandardScaler().fit(z, sample_weight=weights)
    scale = np.where(scaler.scale_ > 0, scaler.scale_, 1.0)
    ridge_fit = Ridge(alpha=ridge).fit((z - scaler.mean_) / scale, residual, sample_weight=weights)
    n = x.shape[1]
    coef = np.reshape(ridge_fit.coef_, (n, -1)) / scale  # (n, n + m) on the raw regressors
    intercept = np.reshape(ridge_fit.intercept_, (n,)) - coef @ scaler.mean_
    if not (np.all(np.isfinite(coef)) and np.all(np.isfinite(intercept))):
        raise ModelError("online fit: the correction is not finite")
    return CorrectedModel(base, coef[:, :n].copy(), coef[:, n:].copy(), np.asarray(intercept))


class _CandidateFit(threading.Thread):
    """One candidate fit on a snapshot of the window, in the background."""

    def __init__(
        self,
        k: int,
        base: DynamicsModel,
        x: np.ndarray,
        u: np.ndarray,
        weights: np.ndarray,
        ridge: float,
        fail: BaseException | None,
    ) -> None:
        super().__init__(name=f"online-fit-{k}", daemon=True)
        self.k, self.base, self.x, self.u = k, base, x, u
        self.weights, self.ridge, self.fail = weights, ridge, fail
        self.model: CorrectedModel | None = None
        self.error: BaseException | None = None
        self.fit_time_s = 0.0

    def run(self) -> None:
        import time

        started = time.perf_counter()
        try:
            if self.fail is not None:
                raise self.fail
            self.model = fit_correction(self.base, self.x, self.u, self.weights, self.ridge)
        except Exception as exc:  # noqa: BLE001 - any failure keeps the current model
            self.error = exc
        self.fit_time_s = time.perf_counter() - started


class OnlineLearner:
    """The current model, its window of data and its candidate fits (see the module docstring).

    Parameters
    ----------
    model : DynamicsModel
        The starting model (version 0).
    config : OnlineConfig
    wait_s : float or None
        How long the step after a candidate's start waits for its fit (s): None waits until it
        is done (in-process, deterministic); a number bounds the wait (the process).
    """

    def __init__(self, model: DynamicsModel, config: OnlineConfig, *, wait_s: float | None) -> None:
        import sklearn.linear_model  # noqa: F401 - now, not in the first fit's time

        self.base = model
        self.model: DynamicsModel = model
        self.config = config
        self.wait_s = wait_s
        self.version = 0
        self.events: list[ModelEvent] = []
        self._x: deque[np.ndarray] = deque(maxlen=config.window_steps + 1)
        self._u: deque[np.ndarray] = deque(maxlen=config.window_steps)
        self._k: int | None = None
        self._since_fit = 0
        self._fit: _CandidateFit | None = None
        #: For tests: the next fit raises this instead of fitting.
        self.inject_failure: BaseException | None = None

    @property
    def steps(self) -> int:
        """Transitions in the window."""
        return len(self._u)

    def observe(self, k: int, occupancy_pct: np.ndarray, u_into: np.ndarray | None) -> None:
        """Record the occupancies measured at step ``k`` (%, shape (n,)) and the model's input
        over the interval that led to them (veh/h, shape (m,); None for the first step).

        A measurement that is not finite breaks the window's chain: it is not recorded and the
        next transition starts afresh (the data already there is kept).
        """
        x = np.asarray(occupancy_pct, dtype=float)
        contiguous = self._k is not None and k == self._k + 1
        if not np.all(np.isfinite(x)) or (u_into is not None and not np.all(np.isfinite(u_into))):
            self._k = None
            return
        if u_into is not None and contiguous and self._x:
            self._u.append(np.asarray(u_into, dtype=float).copy())
            self._x.append(x.copy())
            self._since_fit += 1
        else:
            self._x.clear()
            self._u.clear()
            self._x.append(x.copy())
        self._k = k

    def start_if_due(self, k: int) -> bool:
        """Start a candidate fit if ``refit_every`` steps passed and there is data; True if so."""
        cfg = self.config
        if self._fit is not None or self._since_fit < cfg.refit_every:
            return False
        if self.steps < cfg.gate_steps + cfg.min_fit_steps:
            return False
        x = np.array(self._x)
        u = np.array(self._u)
        fit_x, fit_u = x[: -cfg.gate_steps], u[: -cfg.gate_steps]
        age = np.arange(len(fit_u))[::-1] + cfg.gate_steps
        weights = float(cfg.forgetting) ** age
        self._gate = (x[-cfg.gate_steps - 1 :], u[-cfg.gate_steps :])
        self._fit = _CandidateFit(k, self.base, fit_x, fit_u, weights, float(cfg.ridge),
                                  self.inject_failure)  # fmt: skip
        self._fit.start()
        self._since_fit = 0
        return True

    def take(self, k: int) -> ModelEvent | None:
        """Gate a finished candidate (waiting for it with ``wait``); the event, if one."""
        fit = self._fit
        if fit is None:
            return None
        fit.join(self.wait_s)
        if fit.is_alive():
            return None
        self._fit = None
        steps = {"fit_steps": len(fit.u), "gate_steps": self.config.gate_steps,
                 "fit_time_s": fit.fit_time_s, "started_k": fit.k}  # fmt: skip
        if fit.error is not None or fit.model is None:
            event = ModelEvent(k, self.version, False, f"fit failed: {fit.error!r}", steps)
        else:
            gate_x, gate_u = self._gate
            figures = gate_figures(fit.model, self.model, gate_x, gate_u, self.config.gate_horizon)
            accepted, reason = gate_verdict(
                figures, float(self.config.gate_margin), self.config.must_beat_persistence
            )
            if accepted:
                self.model = fit.model
                self.version += 1
            event = ModelEvent(k, self.version, accepted, reason, {**figures, **steps})
        self.events.append(event)
        return event
