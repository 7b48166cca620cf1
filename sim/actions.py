"""What an agent's action means: a rate, or a residual on a baseline law's rate.

Two action modes (:data:`ACTION_MODES`):

* ``rate``: the action is the rate for the next interval (veh/h), in [r_min, r_max];
* ``residual``: the action ``a`` lies in [−1, 1] and the rate applied is
  ``clip(b + a · residual_scale_veh_h, r_min, r_max)``, where ``b`` is what the meter's baseline
  law (ALINEA) would set for the next interval from this meter's station and the rate applied
  last. A zero action is the baseline, rate for rate.

The baseline's laws live in :mod:`agents` (``rampnet.agents.baseline.alinea_baseline``), which
``sim`` does not import: the caller builds them and hands them in as a :class:`BaselineLaws`.
:class:`ResidualActions` is the one code path from a measurement and actions to rates, used by
:class:`~rampnet.sim.ramp_env.RampMeteringEnv` and by :mod:`rampnet.control.policies.controller`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from rampnet.common.checks import config_positive
from rampnet.common.errors import ConfigError, RateOutOfRangeError
from rampnet.common.scenario import Scenario
from rampnet.sim.measurement import IntervalReading

__all__ = [
    "ACTION_MODES",
    "DEFAULT_RESIDUAL_SCALE_VEH_H",
    "ActionSettings",
    "BaselineLaws",
    "BaselineRates",
    "ResidualActions",
    "residual_rates",
]

#: The action modes of :class:`ActionSettings`.
ACTION_MODES: tuple[str, ...] = ("rate", "residual")
#: Default residual scale (veh/h): an action of ±1 moves the rate this far from the baseline.
DEFAULT_RESIDUAL_SCALE_VEH_H = 400.0


@dataclass(frozen=True)
class ActionSettings:
    """How an agent's action becomes its meter's rate.

    Parameters
    ----------
    mode : {"rate", "residual"}
        ``rate``: the action is the rate (veh/h); ``residual``: an offset in [−1, 1] on the
        baseline law's rate, scaled by ``residual_scale_veh_h``.
    residual_scale_veh_h : float
        Rate offset of an action of 1 in ``residual`` mode (veh/h), > 0; unused in ``rate`` mode.

    Raises
    ------
    ConfigError
        An unknown mode, or a scale that is not a finite number > 0, named with its value.
    """

    mode: str = "rate"
    residual_scale_veh_h: float = DEFAULT_RESIDUAL_SCALE_VEH_H

    def __post_init__(self) -> None:
        if not isinstance(self.mode, str) or self.mode not in ACTION_MODES:
            raise ConfigError(f"action must be one of {list(ACTION_MODES)}, got {self.mode!r}")
        scale = config_positive("action", "residual_scale_veh_h", self.residual_scale_veh_h)
        object.__setattr__(self, "residual_scale_veh_h", scale)

    @property
    def residual(self) -> bool:
        """True in ``residual`` mode."""
        return self.mode == "residual"


@dataclass(frozen=True)
class BaselineRates:
    """The baseline laws' rates for the next interval.

    Attributes
    ----------
    rates_veh_h : ndarray, shape (m,)
        One rate per meter, in [r_min, r_max] (veh/h).
    notes : tuple of (str or None), shape (m,)
        What each law reported (e.g. a rate held on a bad measurement); None on an ordinary step.
    """

    rates_veh_h: np.ndarray
    notes: tuple[str | None, ...]


class BaselineLaws(Protocol):
    """One local law per meter, in scenario order, that a residual is added to.

    ``rampnet.agents.baseline.LocalLawBaseline`` is one (ALINEA's laws, built as the in-process
    ALINEA controller builds them).
    """

    def __len__(self) -> int:
        """Number of meters (laws)."""
        ...

    def reset(self) -> None:
        """Forget the laws' memory (start of an episode)."""
        ...

    def decide(
        self,
        occupancy_pct: np.ndarray,
        flow_veh_h: np.ndarray,
        queue_veh: np.ndarray,
        last_applied_veh_h: np.ndarray,
    ) -> tuple[np.ndarray, tuple[str | None, ...]]:
        """Every law's rate for the next interval and its note.

        Parameters
        ----------
        occupancy_pct, flow_veh_h : ndarray, shape (m,)
            Occupancy (%) and flow (veh/h) of the station each meter reads.
        queue_veh : ndarray, shape (m,)
            Vehicles on each meter's queue edges (veh).
        last_applied_veh_h : ndarray, shape (m,)
            The rates applied in the interval just measured (veh/h).

        Returns
        -------
        rates : ndarray, shape (m,)
            Rates for the next interval (veh/h).
        notes : tuple of (str or None)
        """
        ...


def residual_rates(
    baseline_veh_h: np.ndarray,
    actions: np.ndarray,
    scale_veh_h: float,
    r_min_veh_h: float,
    r_max_veh_h: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Rates ``clip(b + clip(a, −1, 1) · scale, r_min, r_max)``.

    Parameters
    ----------
    baseline_veh_h : ndarray, shape (m,)
        The baseline's rates ``b`` (veh/h).
    actions : ndarray, shape (m,)
        Residual actions ``a`` (dimensionless); outside [−1, 1] they are clipped into it.
    scale_veh_h : float
        Rate offset of an action of 1 (veh/h).
    r_min_veh_h, r_max_veh_h : float
        Rate bounds (veh/h).

    Returns
    -------
    rates : ndarray, shape (m,)
        Rates to apply (veh/h).
    clipped : ndarray of bool, shape (m,)
        Where the action lay outside [−1, 1].

    Raises
    ------
    RateOutOfRangeError
        If an action is NaN, or the shapes differ.
    """
    base = np.asarray(baseline_veh_h, dtype=float)
    a = np.asarray(actions, dtype=float)
    if a.shape != base.shape:
        raise RateOutOfRangeError(
            f"expected {base.shape} residual actions (one per meter), got shape {a.shape}"
        )
    if np.isnan(a).any():
        raise RateOutOfRangeError(f"residual action is NaN: {a.tolist()}")
    bounded = np.clip(a, -1.0, 1.0)
    rates = np.clip(base + bounded * scale_veh_h, r_min_veh_h, r_max_veh_h)
    return rates, bounded != a


class ResidualActions:
    """Baseline law plus scaled residual, from one interval's measurement to the next rates.

    Parameters
    ----------
    scenario : Scenario
        Its meters, stations and rate bounds.
    baseline : BaselineLaws
        One law per meter of ``scenario``, in order.
    scale_veh_h : float
        Rate offset of an action of 1 (veh/h), > 0.

    Raises
    ------
    ConfigError
        If ``baseline`` does not have one law per meter, or the scale is not > 0.
    """

    def __init__(self, scenario: Scenario, baseline: BaselineLaws, scale_veh_h: float) -> None:
        m = len(scenario.meters)
        if len(baseline) != m:
            raise ConfigError(
                f"baseline has {len(baseline)} laws, scenario {scenario.name!r} has {m} meters"
            )
        self.scale_veh_h = config_positive("action", "residual_scale_veh_h", scale_veh_h)
        self.baseline = baseline
        self._station_of = np.array([scenario.station_index(x.station) for x in scenario.meters])
        self._bounds = (scenario.control.r_min_veh_h, scenario.control.r_max_veh_h)

    def reset(self) -> None:
        """Reset the baseline's laws (start of an episode)."""
        self.baseline.reset()

    def baseline_rates(self, measurement: IntervalReading) -> BaselineRates:
        """The baseline's rates for the interval after ``measurement``.

        Each law reads its meter's station (occupancy, flow), its ramp's queue and the rate
        applied in the interval measured, exactly as the in-process local-law controller
        (``rampnet.control.step_controllers.LocalLawsController``) hands them to it. Call once per
        measurement: a law with memory (PI-ALINEA) steps at every call.
        """
        s = self._station_of
        rates, notes = self.baseline.decide(
            measurement.occupancy_pct[s],
            measurement.flow_veh_h[s],
            measurement.seen_queue_veh,
            measurement.rate_veh_h,
        )
        return BaselineRates(np.asarray(rates, dtype=float), tuple(notes))

    def rates(self, baseline: BaselineRates, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rates for the next interval and where the actions were clipped (see
        :func:`residual_rates`), shape (m,) each."""
        return residual_rates(baseline.rates_veh_h, actions, self.scale_veh_h, *self._bounds)
