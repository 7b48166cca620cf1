"""Ramp-queue override: raise any law's rate so the ramp queue does not spill back.

Field practice, not part of the study. The override is the standard queue-control law
(Smaragdis & Papageorgiou): with control interval T (s), queue w (veh) and limit w_max (veh),

    r_q(k) = (w(k) - w_max) * 3600 / T + d̂(k),
    d̂(k)  = (w(k) - w(k-1)) * 3600 / T + r(k-1),

where d̂ is the ramp demand (veh/h) estimated by vehicle conservation over the last interval and
r(k-1) the rate last applied. r_q is the rate that brings the queue to exactly w_max by the end
of the next interval if demand stays at d̂. With a wait limit W (s) as well, the rate that
serves every vehicle queued now within W (first in, first out),

    r_w(k) = w(k) * 3600 / W,

is a second floor. The applied rate is max(inner rate, r_q, r_w), clipped to the bounds; the
override is *active* when a floor exceeds the inner law's rate, i.e. when the queue would pass
its limit, or its last vehicle wait longer than W, at the inner rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from rampnet.agents.laws import (
    ControlLaw,
    Decision,
    LocalMeasurement,
    check_applied_rate,
    field_problem,
)
from rampnet.common.checks import config_nonnegative, config_positive
from rampnet.common.errors import ConfigError
from rampnet.common.rates import RateBounds

__all__ = [
    "QueueControl",
    "QueueOverride",
    "QueueOverrideParams",
    "queue_control_rate",
    "wait_limit_rate",
]


def queue_control_rate(
    queue_veh: float, target_veh: float, demand_veh_h: float, interval_s: float
) -> float:
    """The rate that brings the ramp queue to ``target_veh`` by the end of the next interval.

    r_q = (w - w_target) * 3600 / T + d̂: if the demand stays at d̂, serving r_q for one
    interval T leaves w_target vehicles. Not clipped (callers clip to their bounds).

    Parameters
    ----------
    queue_veh : float
        Queue w now (veh).
    target_veh : float
        Queue w_target wanted at the end of the next interval (veh).
    demand_veh_h : float
        Estimated ramp demand d̂ (veh/h).
    interval_s : float
        Control interval T (s), > 0.

    Returns
    -------
    float
        The rate (veh/h); below the demand when the queue is to grow, above it to shrink.
    """
    return (queue_veh - target_veh) * 3600.0 / interval_s + demand_veh_h


def wait_limit_rate(queue_veh: float, max_wait_s: float) -> float:
    """The rate that serves the ``queue_veh`` vehicles queued now within ``max_wait_s``.

    r_w = w * 3600 / W: the last of them passes the meter after w / r_w h = W s. Not clipped.

    Parameters
    ----------
    queue_veh : float
        Queue w now (veh).
    max_wait_s : float
        Wait limit W (s), > 0.

    Returns
    -------
    float
        The rate (veh/h).
    """
    return queue_veh * 3600.0 / max_wait_s


@dataclass(frozen=True)
class QueueOverrideParams:
    """Settings of :class:`QueueOverride`.

    Parameters
    ----------
    queue_limit_veh : float
        Largest admissible ramp queue w_max (veh), >= 0.
    interval_s : float
        Control interval T (s), > 0; must match the interval the world aggregates over.
    max_wait_s : float or None
        Wait limit W (s), > 0, or None for none.

    Raises
    ------
    ConfigError
        If a value is not finite or out of its range.
    """

    queue_limit_veh: float
    interval_s: float
    max_wait_s: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(
            self,
            "queue_limit_veh",
            config_nonnegative("QueueOverrideParams", "queue_limit_veh", self.queue_limit_veh),
        )
        object.__setattr__(
            self,
            "interval_s",
            config_positive("QueueOverrideParams", "interval_s", self.interval_s),
        )
        if self.max_wait_s is not None:
            object.__setattr__(
                self,
                "max_wait_s",
                config_positive("QueueOverrideParams", "max_wait_s", self.max_wait_s),
            )


class QueueControl:
    """The queue-control step of :class:`QueueOverride`, for a rate proposed by any law.

    Keeps the queue history its demand estimate needs. Each step, :meth:`apply` raises the
    proposed rate to the queue-control rate r_q (see the module docstring) when r_q is higher,
    clipped to the bounds; the note then says the override was active, with the queue, its
    limit, the demand estimate and both rates.

    A bad queue (NaN, infinite, negative) holds the last applied rate and is reported; it is not
    stored. The queue kept for the demand estimate is then the last good one, and the estimate
    spreads the change over the intervals since, assuming the applied rate was held meanwhile:
    d̂ = (w(k) - w_last) * 3600 / (n T) + r(k-1) after n intervals. On the first step (or the
    first after :meth:`reset`) there is no previous queue and d̂ = r(k-1).

    Parameters
    ----------
    queue_limit_veh : float
        Largest admissible ramp queue w_max (veh), >= 0.
    interval_s : float
        Control interval T (s), > 0.
    bounds : RateBounds
        The meter's admissible rates.
    max_wait_s : float or None
        Wait limit W (s): the rate is also raised to r_w; None for none.

    Raises
    ------
    ConfigError
        If a setting is invalid.
    """

    def __init__(
        self,
        queue_limit_veh: float,
        interval_s: float,
        bounds: RateBounds,
        max_wait_s: float | None = None,
    ) -> None:
        if not isinstance(bounds, RateBounds):
            raise ConfigError(f"QueueControl.bounds must be a RateBounds, got {bounds!r}")
        self.bounds = bounds
        self.params: QueueOverrideParams = QueueOverrideParams(
            queue_limit_veh, interval_s, max_wait_s
        )
        self._previous_queue_veh: float | None = None
        self._intervals_since_previous: int = 0

    @property
    def previous_queue_veh(self) -> float | None:
        """The last good queue reading (veh), or ``None`` before the first one."""
        return self._previous_queue_veh

    def apply(self, proposed: Decision, queue_veh: object, last: float, by: str) -> Decision:
        """``proposed``, raised to the queue-control rate if needed.

        Parameters
        ----------
        proposed : Decision
            The rate a law proposes for the next interval (veh/h).
        queue_veh : float
            The ramp queue at the end of the interval (veh); a bad value is reported.
        last : float
            The rate applied during the interval (veh/h), already checked against the bounds.
        by : str
            Name of the proposing law, for the notes.

        Returns
        -------
        Decision
        """
        suffix = "" if proposed.note is None else f"; {by}: {proposed.note}"
        problem = field_problem("queue_veh", queue_veh)
        if problem is not None:
            if self._previous_queue_veh is not None:
                self._intervals_since_previous += 1
            return Decision(last, note=f"held last applied rate {last:g} veh/h: {problem}{suffix}")

        queue = float(queue_veh)  # type: ignore[arg-type]  # a real number: checked above
        limit = self.params.queue_limit_veh
        per_hour = 3600.0 / self.params.interval_s  # (veh/interval) -> veh/h
        if self._previous_queue_veh is None:
            demand = last
        else:
            n = self._intervals_since_previous
            demand = (queue - self._previous_queue_veh) * per_hour / n + last
        self._previous_queue_veh = queue
        self._intervals_since_previous = 1

        queue_rate = queue_control_rate(queue, limit, demand, self.params.interval_s)
        wait = self.params.max_wait_s
        wait_rate = -math.inf if wait is None else wait_limit_rate(queue, wait)
        floor = max(queue_rate, wait_rate)
        if math.isnan(floor) or not floor > proposed.rate_veh_h:
            return proposed
        rate = self.bounds.clip(floor)
        capped = " (capped at r_max)" if floor > self.bounds.r_max_veh_h else ""
        if queue_rate >= wait_rate:
            predicted = queue + (demand - proposed.rate_veh_h) / per_hour
            why = (
                f"queue_veh={queue:g} veh would reach {predicted:.1f} veh (limit {limit:g} veh) "
                f"at the {by} rate {proposed.rate_veh_h:g} veh/h; estimated ramp demand "
                f"{demand:.1f} veh/h, queue-control rate {queue_rate:.1f} veh/h"
            )
        else:
            waited = queue * 3600.0 / proposed.rate_veh_h
            why = (
                f"the last of queue_veh={queue:g} veh would wait {waited:.0f} s (limit {wait:g} s) "
                f"at the {by} rate {proposed.rate_veh_h:g} veh/h; wait-limit rate "
                f"{wait_rate:.1f} veh/h"
            )
        note = f"queue override active: {why}, applied {rate:g} veh/h{capped}{suffix}"
        return Decision(rate, note=note)

    def reset(self) -> None:
        """Forget the previous queue."""
        self._previous_queue_veh = None
        self._intervals_since_previous = 0


class QueueOverride(ControlLaw):
    """Wrap ``inner`` so the ramp queue is kept below ``queue_limit_veh`` (and each vehicle's
    wait within ``max_wait_s``, if given).

    Each step the inner law is run first (always, so its state tracks every good measurement),
    then :class:`QueueControl` raises its rate to the queue-control rate r_q when needed; see
    there for the demand estimate and the handling of a bad queue.

    Parameters
    ----------
    inner : ControlLaw
        The law whose rate may be raised; its bounds are the override's bounds.
    queue_limit_veh : float
        Largest admissible ramp queue w_max (veh), >= 0.
    interval_s : float
        Control interval T (s), > 0.
    max_wait_s : float or None
        Wait limit W (s), or None for none.

    Raises
    ------
    ConfigError
        If ``inner`` is not a :class:`~rampnet.agents.laws.ControlLaw` or a setting is invalid.
    """

    name: ClassVar[str] = "queue-override"

    def __init__(
        self,
        inner: ControlLaw,
        queue_limit_veh: float,
        interval_s: float,
        max_wait_s: float | None = None,
    ) -> None:
        if not isinstance(inner, ControlLaw):
            raise ConfigError(f"QueueOverride.inner must be a ControlLaw, got {inner!r}")
        super().__init__(inner.bounds)
        self.inner: ControlLaw = inner
        self._control = QueueControl(queue_limit_veh, interval_s, inner.bounds, max_wait_s)
        self.params: QueueOverrideParams = self._control.params

    @property
    def previous_queue_veh(self) -> float | None:
        """The last good queue reading (veh), or ``None`` before the first one."""
        return self._control.previous_queue_veh

    def decide(self, m: LocalMeasurement, last_applied_veh_h: float) -> Decision:
        """Inner law's decision, raised to the queue-control rate if needed.

        See :meth:`ControlLaw.decide`.
        """
        last = check_applied_rate(last_applied_veh_h, self.bounds)
        return self._control.apply(self.inner.decide(m, last), m.queue_veh, last, self.inner.name)

    def reset(self) -> None:
        """Forget the previous queue and reset the inner law."""
        self._control.reset()
        self.inner.reset()

    def __repr__(self) -> str:
        return f"QueueOverride(inner={self.inner!r}, params={self.params!r})"
