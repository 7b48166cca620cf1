"""Local ramp-metering control laws: no control, fixed rate, ALINEA, PI-ALINEA, FL-ALINEA.

Every law maps the measurement one agent sees after control interval ``k`` and the rate that was
last *applied* at its ramp (veh/h) to the rate for interval ``k + 1``. Starting each step from the
applied rate rather than from the law's own previous output makes the laws windup-free and
bumpless: after a coordinator (MPC) plan, a law resumes from whatever the plan applied.

Rules shared by all laws:

* A bad value (NaN, infinite, negative, occupancy above 100 %) in a field the law uses holds the
  last applied rate; the :class:`Decision` note names the field and its value. The bad value is
  never propagated, never raised, and never stored in the law's state.
* A non-finite ``last_applied_veh_h`` or one outside the bounds is a caller bug and raises
  :class:`~rampnet.common.errors.RateOutOfRangeError`.
* The returned rate is always finite and within ``[r_min, r_max]``.

The ramp-queue override that wraps any of these laws lives in :mod:`rampnet.agents.queue_override`.
The module is pure Python (no SUMO, no ``sim`` import) so it runs inside each agent process.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from numbers import Real
from typing import Any, ClassVar

from rampnet.common.checks import config_integer, config_nonnegative, config_positive, config_real
from rampnet.common.errors import ConfigError, RateOutOfRangeError
from rampnet.common.rates import RateBounds

__all__ = [
    "LAW_NAMES",
    "MEASUREMENT_FIELDS",
    "Alinea",
    "AlineaParams",
    "ControlLaw",
    "Decision",
    "FLAlinea",
    "FLAlineaParams",
    "FixedRate",
    "LocalMeasurement",
    "NoControl",
    "PIAlinea",
    "PIAlineaParams",
    "check_applied_rate",
    "field_problem",
    "make_law",
]

#: Names of the fields of :class:`LocalMeasurement`, in declaration order.
MEASUREMENT_FIELDS: tuple[str, ...] = ("occupancy_pct", "flow_veh_h", "queue_veh")


# --------------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------------


def _config_occupancy_target(owner: str, name: str, value: object) -> float:
    """Return an occupancy set-point in (0, 100) % or raise :class:`ConfigError`."""
    result = config_real(owner, name, value)
    if not 0.0 < result < 100.0:
        raise ConfigError(f"{owner}.{name} must be in (0, 100) %, got {result!r}")
    return result


def field_problem(name: str, value: object) -> str | None:
    """Describe what is wrong with measurement field ``name``, or ``None`` if it is usable.

    A value is unusable when it is not a real number, is NaN or infinite, is negative, or (for
    ``occupancy_pct``) is above 100 %. The text names the field and its value.
    """
    if isinstance(value, bool) or not isinstance(value, Real):
        return f"{name}={value!r} is not a number"
    v = float(value)
    if math.isnan(v):
        return f"{name}=nan is not a number"
    if math.isinf(v):
        return f"{name}={v!r} is not finite"
    if v < 0.0:
        return f"{name}={v!r} is negative"
    if name == "occupancy_pct" and v > 100.0:
        return f"{name}={v!r} is above 100 %"
    return None


# --------------------------------------------------------------------------------------------
# Data types
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LocalMeasurement:
    """What one agent sees after control interval ``k``.

    The fields are deliberately *not* validated on construction: a NaN from a failed detector
    must reach the control law, which holds the last rate and reports it. Use :meth:`problems`
    to find out what is wrong.

    Parameters
    ----------
    occupancy_pct : float
        Downstream detector-station occupancy, mean over lanes and the interval (%, 0-100).
    flow_veh_h : float
        Downstream detector-station flow, sum over lanes (veh/h).
    queue_veh : float
        Vehicles on the ramp's queue edges at the end of the interval (veh).
    """

    occupancy_pct: float
    flow_veh_h: float
    queue_veh: float

    def problems(self, fields: Iterable[str] = MEASUREMENT_FIELDS) -> list[str]:
        """Name each unusable field and its value.

        A field is unusable when it is not a real number, is NaN or infinite, is negative, or
        (occupancy only) is above 100 %.

        Parameters
        ----------
        fields : iterable of str, optional
            Which fields to check (default: all of :data:`MEASUREMENT_FIELDS`).

        Returns
        -------
        list of str
            One message per bad field, e.g. ``"occupancy_pct=nan is not a number"``; empty if
            every checked field is usable.

        Raises
        ------
        ValueError
            If ``fields`` names something that is not a field of this class.
        """
        found: list[str] = []
        for name in fields:
            if name not in MEASUREMENT_FIELDS:
                raise ValueError(
                    f"unknown measurement field {name!r}; fields: {', '.join(MEASUREMENT_FIELDS)}"
                )
            problem = field_problem(name, getattr(self, name))
            if problem is not None:
                found.append(problem)
        return found


@dataclass(frozen=True)
class Decision:
    """A law's output for the next control interval.

    Parameters
    ----------
    rate_veh_h : float
        Metering rate to apply (veh/h).
    note : str or None, default None
        Set when the law held the last applied rate or an override acted, saying why (names the
        measurement field and its value); ``None`` on an ordinary step.

    Raises
    ------
    RateOutOfRangeError
        If ``rate_veh_h`` is not a finite real number.
    """

    rate_veh_h: float
    note: str | None = None

    def __post_init__(self) -> None:
        rate = config_real("Decision", "rate_veh_h", self.rate_veh_h, error=RateOutOfRangeError)
        object.__setattr__(self, "rate_veh_h", rate)


def check_applied_rate(last_applied_veh_h: float, bounds: RateBounds) -> float:
    """Validate the rate last applied at the ramp and return it as a float.

    Parameters
    ----------
    last_applied_veh_h : float
        Rate applied during the interval that just ended (veh/h).
    bounds : RateBounds
        The meter's admissible rates.

    Returns
    -------
    float
        ``last_applied_veh_h`` as a float (veh/h).

    Raises
    ------
    RateOutOfRangeError
        If the rate is not a finite real number or lies outside ``bounds`` (a caller bug: the
        agent only ever applies rates within bounds).
    """
    rate = config_real("law", "last_applied_veh_h", last_applied_veh_h, error=RateOutOfRangeError)
    if not bounds.contains(rate):
        raise RateOutOfRangeError(f"last applied rate {rate!r} veh/h is outside {bounds}")
    return rate


def _hold(last_applied_veh_h: float, problems: list[str]) -> Decision:
    """The decision that holds the last applied rate because of ``problems``."""
    return Decision(
        last_applied_veh_h,
        note=f"held last applied rate {last_applied_veh_h:g} veh/h: {'; '.join(problems)}",
    )


# --------------------------------------------------------------------------------------------
# Base class
# --------------------------------------------------------------------------------------------


class ControlLaw(abc.ABC):
    """A local ramp-metering law run by one agent every control interval.

    Parameters
    ----------
    bounds : RateBounds
        The meter's admissible rates; every decision is within them.

    Raises
    ------
    ConfigError
        If ``bounds`` is not a :class:`RateBounds`.
    """

    #: Registry name of the law (see :func:`make_law`).
    name: ClassVar[str]

    def __init__(self, bounds: RateBounds) -> None:
        if not isinstance(bounds, RateBounds):
            raise ConfigError(f"bounds must be a RateBounds, got {bounds!r}")
        self._bounds = bounds

    @property
    def bounds(self) -> RateBounds:
        """The meter's admissible rates (veh/h)."""
        return self._bounds

    @abc.abstractmethod
    def decide(self, m: LocalMeasurement, last_applied_veh_h: float) -> Decision:
        """Compute the rate for the next interval.

        Parameters
        ----------
        m : LocalMeasurement
            What the agent saw over the interval that just ended.
        last_applied_veh_h : float
            Rate actually applied during that interval (veh/h), whatever its source (this law,
            an MPC plan, a held rate).

        Returns
        -------
        Decision
            Rate in ``[r_min, r_max]`` (veh/h) and a note when the law held or overrode.

        Raises
        ------
        RateOutOfRangeError
            If ``last_applied_veh_h`` is not finite or outside the bounds.
        """

    @abc.abstractmethod
    def reset(self) -> None:
        """Forget all internal state (e.g. at the start of an episode)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(bounds={self._bounds!r})"


# --------------------------------------------------------------------------------------------
# Laws
# --------------------------------------------------------------------------------------------


class NoControl(ControlLaw):
    """Meters dark: always ``r_max`` (with a 2 s green, ``r_max`` = 1800 veh/h gives no red).

    Uses no measurement, so a bad measurement does not change its output.
    """

    name: ClassVar[str] = "none"

    def __init__(self, bounds: RateBounds | None = None) -> None:
        super().__init__(RateBounds() if bounds is None else bounds)

    def decide(self, m: LocalMeasurement, last_applied_veh_h: float) -> Decision:
        """Return ``r_max`` (veh/h); see :meth:`ControlLaw.decide`."""
        check_applied_rate(last_applied_veh_h, self.bounds)
        return Decision(self.bounds.r_max_veh_h)

    def reset(self) -> None:
        """Nothing to forget."""


class FixedRate(ControlLaw):
    """A constant metering rate.

    Parameters
    ----------
    rate_veh_h : float
        The rate (veh/h), within ``bounds``.
    bounds : RateBounds, optional
        Admissible rates (default ``RateBounds()``).

    Raises
    ------
    ConfigError
        If ``rate_veh_h`` is not a finite real number within ``bounds``.
    """

    name: ClassVar[str] = "fixed"

    def __init__(self, rate_veh_h: float, bounds: RateBounds | None = None) -> None:
        super().__init__(RateBounds() if bounds is None else bounds)
        rate = config_real("FixedRate", "rate_veh_h", rate_veh_h)
        if not self.bounds.contains(rate):
            raise ConfigError(f"FixedRate.rate_veh_h={rate!r} veh/h is outside {self.bounds}")
        self.rate_veh_h: float = rate

    def decide(self, m: LocalMeasurement, last_applied_veh_h: float) -> Decision:
        """Return the fixed rate (veh/h); see :meth:`ControlLaw.decide`."""
        check_applied_rate(last_applied_veh_h, self.bounds)
        return Decision(self.rate_veh_h)

    def reset(self) -> None:
        """Nothing to forget."""

    def __repr__(self) -> str:
        return f"FixedRate(rate_veh_h={self.rate_veh_h!r}, bounds={self.bounds!r})"


@dataclass(frozen=True)
class AlineaParams:
    """Gains of :class:`Alinea`.

    Parameters
    ----------
    k_r : float, default 70.0
        Integral gain K_R (veh/h per % occupancy), > 0.
    target_occupancy_pct : float, default 15.0
        Occupancy set-point ô (%), in (0, 100).

    Raises
    ------
    ConfigError
        If a value is not finite or out of its range.
    """

    k_r: float = 70.0
    target_occupancy_pct: float = 15.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "k_r", config_positive("AlineaParams", "k_r", self.k_r))
        object.__setattr__(
            self,
            "target_occupancy_pct",
            _config_occupancy_target(
                "AlineaParams", "target_occupancy_pct", self.target_occupancy_pct
            ),
        )


class Alinea(ControlLaw):
    """ALINEA: r(k) = r(k-1) + K_R (ô - o(k)), clipped to the bounds.

    r(k-1) is the rate last applied (``last_applied_veh_h``), so the law is windup-free and
    resumes bumplessly after any other source (e.g. an MPC plan). Stateless.

    Parameters
    ----------
    bounds : RateBounds, optional
        Admissible rates (default ``RateBounds()``).
    params : AlineaParams, optional
        Gain and set-point (default K_R = 70 veh/h/%, ô = 15 %).
    """

    name: ClassVar[str] = "alinea"

    def __init__(
        self, bounds: RateBounds | None = None, params: AlineaParams | None = None
    ) -> None:
        super().__init__(RateBounds() if bounds is None else bounds)
        self.params: AlineaParams = AlineaParams() if params is None else params
        if not isinstance(self.params, AlineaParams):
            raise ConfigError(f"params must be an AlineaParams, got {self.params!r}")

    def decide(self, m: LocalMeasurement, last_applied_veh_h: float) -> Decision:
        """ALINEA step from the downstream occupancy; see :meth:`ControlLaw.decide`."""
        last = check_applied_rate(last_applied_veh_h, self.bounds)
        bad = m.problems(("occupancy_pct",))
        if bad:
            return _hold(last, bad)
        p = self.params
        rate = last + p.k_r * (p.target_occupancy_pct - float(m.occupancy_pct))
        return Decision(self.bounds.clip(rate))

    def reset(self) -> None:
        """Nothing to forget (ALINEA is stateless)."""

    def __repr__(self) -> str:
        return f"Alinea(bounds={self.bounds!r}, params={self.params!r})"


@dataclass(frozen=True)
class PIAlineaParams:
    """Gains of :class:`PIAlinea`.

    Parameters
    ----------
    k_p : float, default 35.0
        Proportional gain K_P (veh/h per % occupancy), >= 0 (0 reduces to ALINEA).
    k_r : float, default 70.0
        Integral gain K_R (veh/h per % occupancy), > 0.
    target_occupancy_pct : float, default 15.0
        Occupancy set-point ô (%), in (0, 100).

    Raises
    ------
    ConfigError
        If a value is not finite or out of its range.
    """

    k_p: float = 35.0
    k_r: float = 70.0
    target_occupancy_pct: float = 15.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "k_p", config_nonnegative("PIAlineaParams", "k_p", self.k_p))
        object.__setattr__(self, "k_r", config_positive("PIAlineaParams", "k_r", self.k_r))
        object.__setattr__(
            self,
            "target_occupancy_pct",
            _config_occupancy_target(
                "PIAlineaParams", "target_occupancy_pct", self.target_occupancy_pct
            ),
        )


class PIAlinea(ControlLaw):
    """PI-ALINEA: r(k) = r(k-1) - K_P (o(k) - o(k-1)) + K_R (ô - o(k)), clipped to the bounds.

    r(k-1) is the rate last applied. The law keeps the last *good* occupancy as o(k-1); on the
    first step after construction or :meth:`reset` there is none and the P term is dropped. A
    bad occupancy holds the rate and leaves o(k-1) untouched, so the next good step differences
    against the last good occupancy.

    Parameters
    ----------
    bounds : RateBounds, optional
        Admissible rates (default ``RateBounds()``).
    params : PIAlineaParams, optional
        Gains and set-point (default K_P = 35, K_R = 70 veh/h/%, ô = 15 %).
    """

    name: ClassVar[str] = "pi-alinea"

    def __init__(
        self, bounds: RateBounds | None = None, params: PIAlineaParams | None = None
    ) -> None:
        super().__init__(RateBounds() if bounds is None else bounds)
        self.params: PIAlineaParams = PIAlineaParams() if params is None else params
        if not isinstance(self.params, PIAlineaParams):
            raise ConfigError(f"params must be a PIAlineaParams, got {self.params!r}")
        self._previous_occupancy_pct: float | None = None

    @property
    def previous_occupancy_pct(self) -> float | None:
        """The last good occupancy o(k-1) (%), or ``None`` before the first good step."""
        return self._previous_occupancy_pct

    def decide(self, m: LocalMeasurement, last_applied_veh_h: float) -> Decision:
        """PI-ALINEA step from the downstream occupancy; see :meth:`ControlLaw.decide`."""
        last = check_applied_rate(last_applied_veh_h, self.bounds)
        bad = m.problems(("occupancy_pct",))
        if bad:
            return _hold(last, bad)
        p = self.params
        occupancy = float(m.occupancy_pct)
        rate = last + p.k_r * (p.target_occupancy_pct - occupancy)
        if self._previous_occupancy_pct is not None:
            rate -= p.k_p * (occupancy - self._previous_occupancy_pct)
        self._previous_occupancy_pct = occupancy
        return Decision(self.bounds.clip(rate))

    def reset(self) -> None:
        """Forget o(k-1); the next step has no P term."""
        self._previous_occupancy_pct = None

    def __repr__(self) -> str:
        return f"PIAlinea(bounds={self.bounds!r}, params={self.params!r})"


@dataclass(frozen=True)
class FLAlineaParams:
    """Gains of :class:`FLAlinea`.

    Parameters
    ----------
    k_f : float, default 1.0
        Gain K_F (veh/h per veh/h, dimensionless), > 0.
    target_flow_veh_h_per_lane : float, default 1620.0
        Flow set-point per station lane (veh/h/lane), > 0; the study used 0.9 x 1800.

    Raises
    ------
    ConfigError
        If a value is not finite or out of its range.
    """

    k_f: float = 1.0
    target_flow_veh_h_per_lane: float = 0.9 * 1800.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "k_f", config_positive("FLAlineaParams", "k_f", self.k_f))
        object.__setattr__(
            self,
            "target_flow_veh_h_per_lane",
            config_positive(
                "FLAlineaParams", "target_flow_veh_h_per_lane", self.target_flow_veh_h_per_lane
            ),
        )


class FLAlinea(ControlLaw):
    """FL-ALINEA: r(k) = r(k-1) + K_F (q̂ - q_out(k)), clipped to the bounds.

    q̂ = ``target_flow_veh_h_per_lane`` x ``n_lanes`` (veh/h) and q_out is the downstream
    station flow summed over its lanes. Uses only the flow: a bad flow holds the rate. Stateless.

    Parameters
    ----------
    n_lanes : int
        Number of lanes of the downstream detector station, >= 1.
    bounds : RateBounds, optional
        Admissible rates (default ``RateBounds()``).
    params : FLAlineaParams, optional
        Gain and per-lane set-point (default K_F = 1, 1620 veh/h/lane).

    Raises
    ------
    ConfigError
        If ``n_lanes`` is not an integer >= 1.
    """

    name: ClassVar[str] = "fl-alinea"

    def __init__(
        self,
        n_lanes: int,
        bounds: RateBounds | None = None,
        params: FLAlineaParams | None = None,
    ) -> None:
        super().__init__(RateBounds() if bounds is None else bounds)
        self.n_lanes: int = config_integer("FLAlinea", "n_lanes", n_lanes, low=1)
        self.params: FLAlineaParams = FLAlineaParams() if params is None else params
        if not isinstance(self.params, FLAlineaParams):
            raise ConfigError(f"params must be an FLAlineaParams, got {self.params!r}")

    @property
    def target_flow_veh_h(self) -> float:
        """The station flow set-point q̂ (veh/h), summed over its lanes."""
        return self.params.target_flow_veh_h_per_lane * self.n_lanes

    def decide(self, m: LocalMeasurement, last_applied_veh_h: float) -> Decision:
        """FL-ALINEA step from the downstream flow; see :meth:`ControlLaw.decide`."""
        last = check_applied_rate(last_applied_veh_h, self.bounds)
        bad = m.problems(("flow_veh_h",))
        if bad:
            return _hold(last, bad)
        rate = last + self.params.k_f * (self.target_flow_veh_h - float(m.flow_veh_h))
        return Decision(self.bounds.clip(rate))

    def reset(self) -> None:
        """Nothing to forget (FL-ALINEA is stateless)."""

    def __repr__(self) -> str:
        return f"FLAlinea(n_lanes={self.n_lanes}, bounds={self.bounds!r}, params={self.params!r})"


# --------------------------------------------------------------------------------------------
# Registry
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _LawSpec:
    """How :func:`make_law` builds one law."""

    build: Callable[..., ControlLaw]
    params_cls: type | None
    required: tuple[str, ...] = ()  # constructor keywords besides ``bounds`` and ``params``

    def param_names(self) -> tuple[str, ...]:
        extra = (
            ()
            if self.params_cls is None
            else tuple(f.name for f in dataclasses.fields(self.params_cls))
        )
        return self.required + extra


_REGISTRY: dict[str, _LawSpec] = {
    NoControl.name: _LawSpec(lambda bounds, params: NoControl(bounds), None),
    FixedRate.name: _LawSpec(
        lambda bounds, params, rate_veh_h: FixedRate(rate_veh_h, bounds), None, ("rate_veh_h",)
    ),
    Alinea.name: _LawSpec(Alinea, AlineaParams),
    PIAlinea.name: _LawSpec(PIAlinea, PIAlineaParams),
    FLAlinea.name: _LawSpec(
        lambda bounds, params, n_lanes: FLAlinea(n_lanes, bounds, params),
        FLAlineaParams,
        ("n_lanes",),
    ),
}

#: Names accepted by :func:`make_law`.
LAW_NAMES: tuple[str, ...] = tuple(_REGISTRY)


def make_law(name: str, bounds: RateBounds, **params: Any) -> ControlLaw:
    """Build a control law by its registry name.

    Parameters
    ----------
    name : str
        One of :data:`LAW_NAMES`: ``"none"``, ``"fixed"``, ``"alinea"``, ``"pi-alinea"``,
        ``"fl-alinea"``.
    bounds : RateBounds
        The meter's admissible rates (veh/h).
    **params
        The law's parameters: the fields of its params dataclass (``k_r``,
        ``target_occupancy_pct`` for ALINEA; ``k_p``, ``k_r``, ``target_occupancy_pct`` for
        PI-ALINEA; ``k_f``, ``target_flow_veh_h_per_lane`` for FL-ALINEA), all optional, plus
        the required ``rate_veh_h`` (veh/h) for ``"fixed"`` and ``n_lanes`` for ``"fl-alinea"``.

    Returns
    -------
    ControlLaw
        A fresh law (no shared state).

    Raises
    ------
    ConfigError
        If ``name`` is unknown (the message lists the valid names), a parameter is unknown or
        missing (the message lists the valid ones), or a value is invalid.
    """
    spec = _REGISTRY.get(name) if isinstance(name, str) else None
    if spec is None:
        raise ConfigError(f"unknown control law {name!r}; valid laws: {', '.join(LAW_NAMES)}")
    if not isinstance(bounds, RateBounds):
        raise ConfigError(f"bounds must be a RateBounds, got {bounds!r}")
    valid = spec.param_names()
    valid_text = ", ".join(valid) if valid else "none (it takes no parameters)"
    unknown = sorted(set(params) - set(valid))
    if unknown:
        raise ConfigError(
            f"unknown parameter(s) {', '.join(unknown)} for control law {name!r}; "
            f"valid parameters: {valid_text}"
        )
    missing = [key for key in spec.required if key not in params]
    if missing:
        raise ConfigError(
            f"control law {name!r} needs parameter(s) {', '.join(missing)}; "
            f"valid parameters: {valid_text}"
        )
    required = {key: params[key] for key in spec.required}
    law_params = None
    if spec.params_cls is not None:
        law_params = spec.params_cls(
            **{key: value for key, value in params.items() if key not in spec.required}
        )
    return spec.build(bounds=bounds, params=law_params, **required)
