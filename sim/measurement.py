"""What the world measures over one control interval."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Protocol

import numpy as np

__all__ = ["IntervalMeasurement", "IntervalReading"]


class IntervalReading(Protocol):
    """What a policy's observation and its ALINEA baseline read of one interval.

    :class:`IntervalMeasurement` has it, and so has a network state an agent received on the bus
    (:class:`rampnet.control.policies.state_law.StateReading`); shapes and units as in
    :class:`IntervalMeasurement` (n stations, m meters).
    """

    @property
    def k(self) -> int: ...
    @property
    def occupancy_pct(self) -> np.ndarray: ...
    @property
    def flow_veh_h(self) -> np.ndarray: ...
    @property
    def speed_m_s(self) -> np.ndarray: ...
    @property
    def queue_veh(self) -> np.ndarray: ...
    @property
    def backlog_veh(self) -> np.ndarray: ...
    @property
    def rate_veh_h(self) -> np.ndarray: ...
    @property
    def seen_queue_veh(self) -> np.ndarray: ...
    @property
    def seen_backlog_veh(self) -> np.ndarray: ...


@dataclass(frozen=True)
class IntervalMeasurement:
    """Aggregates over one control interval [t_start_s, t_end_s).

    Station arrays have shape (n,) in scenario order; meter arrays shape (m,).

    Attributes
    ----------
    k : int
        Control step: 0 is the first interval of the analysis window, negative in the burn-in.
    t_start_s, t_end_s : float
        Simulation time bounds (s).
    occupancy_pct : ndarray, shape (n,)
        Station occupancy, mean over lanes and steps (%), from SUMO's E1 interval values.
    flow_veh_h : ndarray, shape (n,)
        Station flow, sum over lanes (veh/h).
    speed_m_s : ndarray, shape (n,)
        Station speed, vehicle-weighted over lanes (m/s); NaN when no vehicle passed.
    rate_veh_h : ndarray, shape (m,)
        Metering rate applied during the interval (veh/h); r_max when dark.
    dark : ndarray of bool, shape (m,)
        True where the meter was switched off (all green) for the interval.
    green_share_pct : ndarray, shape (m,)
        Share of the interval the ramp links showed green (%).
    queue_veh : ndarray, shape (m,)
        Vehicles on the meter's queue edges at the end of the interval.
    max_queue_veh : ndarray, shape (m,)
        Largest number of vehicles on the queue edges at any step of the interval.
    backlog_veh : ndarray, shape (m,)
        Vehicles waiting to be inserted on the queue edges at the end of the interval.
    discharged_veh : ndarray, shape (m,)
        Vehicles that reached the meter's stop line during the interval.
    ramp_time_veh_s : ndarray, shape (m,)
        Integral of (queue + backlog) over the interval (veh·s).
    tts_veh_h : float
        Total time spent in the interval: vehicles in the network plus those waiting to be
        inserted, integrated over time (veh·h).
    arrived_veh : int
        Vehicles that finished their trips during the interval.
    running_veh, waiting_veh : int
        Vehicles in the network and waiting for insertion at the end of the interval.
    teleports : int
        Vehicles SUMO teleported (jam resolution) during the interval.
    max_queue_incl_backlog_veh : ndarray, shape (m,)
        Largest number of vehicles on the queue edges plus those waiting to be inserted there,
        at any step of the interval (NaN in records written before it was measured).
    ramp_waits_s : tuple of ndarray, shape (m,) of (v_i,)
        Per meter, the wait (s) of every vehicle that passed the meter during the interval, from
        when it wanted to join the ramp's queue (:mod:`rampnet.sim.ramp_waits`); empty arrays in
        records written before waits were measured.
    oldest_wait_s : ndarray, shape (m,)
        How long the longest-standing vehicle still on each meter's queue edges at the end of
        the interval has stood there (s); NaN in older records.
    queue_estimate_veh : ndarray, shape (m,)
        The queue the meter's queue and passage loops give at the end of the interval
        (:mod:`rampnet.sim.queue_estimate`; veh); NaN for a meter without them.
    queue_between_loops_veh : ndarray, shape (m,)
        The true number of vehicles between those two loops at the end of the interval (veh),
        what the estimate estimates; NaN for a meter without them.

    Notes
    -----
    ``queue_veh``, ``backlog_veh`` and the other ramp fields are SUMO's exact counts, what the
    metrics use. The controllers read :attr:`seen_queue_veh`, :attr:`seen_backlog_veh` and
    :attr:`ramp_queue_veh`: the loops' estimate where a meter declares queue loops.
    """

    k: int
    t_start_s: float
    t_end_s: float
    occupancy_pct: np.ndarray
    flow_veh_h: np.ndarray
    speed_m_s: np.ndarray
    rate_veh_h: np.ndarray
    dark: np.ndarray
    green_share_pct: np.ndarray
    queue_veh: np.ndarray
    max_queue_veh: np.ndarray
    backlog_veh: np.ndarray
    discharged_veh: np.ndarray
    ramp_time_veh_s: np.ndarray
    tts_veh_h: float
    arrived_veh: int
    running_veh: int
    waiting_veh: int
    teleports: int
    max_queue_incl_backlog_veh: np.ndarray = field(default_factory=lambda: np.array([]))
    ramp_waits_s: tuple[np.ndarray, ...] = ()
    oldest_wait_s: np.ndarray = field(default_factory=lambda: np.array([]))
    queue_estimate_veh: np.ndarray = field(default_factory=lambda: np.array([]))
    queue_between_loops_veh: np.ndarray = field(default_factory=lambda: np.array([]))

    def __post_init__(self) -> None:
        m = len(self.rate_veh_h)
        # records from before these were measured (or a world without queue loops): NaN and no
        # waits, one per meter
        for name in ("max_queue_incl_backlog_veh", "oldest_wait_s", "queue_estimate_veh",
                     "queue_between_loops_veh"):  # fmt: skip
            if len(getattr(self, name)) != m:
                object.__setattr__(self, name, np.full(m, np.nan))
        if len(self.ramp_waits_s) != m:
            object.__setattr__(self, "ramp_waits_s", tuple(np.array([]) for _ in range(m)))

    @property
    def interval_s(self) -> float:
        """Length of the interval (s)."""
        return self.t_end_s - self.t_start_s

    @property
    def estimated(self) -> np.ndarray:
        """Where the controllers' queue is the loops' estimate, shape (m,) of bool."""
        return np.isfinite(self.queue_estimate_veh)

    @property
    def seen_queue_veh(self) -> np.ndarray:
        """The queue on each ramp as the controllers see it at the end of the interval (veh),
        shape (m,): the loops' estimate where a meter declares queue loops, else the exact
        count on its queue edges (``queue_veh``)."""
        return np.where(self.estimated, self.queue_estimate_veh, self.queue_veh)

    @property
    def seen_backlog_veh(self) -> np.ndarray:
        """The insertion backlog as the controllers see it (veh), shape (m,): SUMO's where a
        meter has no queue loops, 0 where it has (no loop sees a vehicle not yet inserted)."""
        return np.where(self.estimated, 0.0, self.backlog_veh)

    @property
    def ramp_queue_veh(self) -> np.ndarray:
        """Vehicles queued at each meter at the end of the interval as the controllers see it
        (veh), shape (m,): on the ramp plus waiting to be inserted, or the loops' estimate where
        a meter declares queue loops (:attr:`seen_queue_veh` + :attr:`seen_backlog_veh`)."""
        return self.seen_queue_veh + self.seen_backlog_veh

    @property
    def true_ramp_queue_veh(self) -> np.ndarray:
        """SUMO's exact count of what queues at each meter: on its queue edges plus waiting to
        be inserted (veh), shape (m,)."""
        return self.queue_veh + self.backlog_veh

    @property
    def served_veh_h(self) -> np.ndarray:
        """Flow each meter served during the interval (veh/h), shape (m,)."""
        return self.discharged_veh * 3600.0 / self.interval_s

    def to_record(self) -> dict[str, Any]:
        """A JSON-ready dict (arrays as lists, NaN as None); :meth:`from_record` inverts it."""
        record: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "ramp_waits_s":
                value = [w.tolist() for w in value]
            elif isinstance(value, np.ndarray):
                value = [None if isinstance(v, float) and np.isnan(v) else v
                         for v in value.tolist()]  # fmt: skip
            record[f.name] = value
        return record

    @classmethod
    def from_record(cls, record: dict[str, Any]) -> IntervalMeasurement:
        """Rebuild a measurement written by :meth:`to_record`."""
        values: dict[str, Any] = {}
        for f in fields(cls):
            if f.name not in record and f.name in _LATER_FIELDS:
                continue  # a record from before the field was measured: its default
            value = record[f.name]
            if f.name == "ramp_waits_s":
                value = tuple(np.asarray(w, dtype=float) for w in value)
            elif isinstance(value, list):
                dtype = bool if f.name == "dark" else float
                value = np.array([np.nan if v is None else v for v in value], dtype=dtype)
            values[f.name] = value
        return cls(**values)


#: Fields added after run records were first written; older records rebuild without them.
_LATER_FIELDS = frozenset({"max_queue_incl_backlog_veh", "ramp_waits_s", "oldest_wait_s",
                           "queue_estimate_veh", "queue_between_loops_veh"})  # fmt: skip
