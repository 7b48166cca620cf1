"""HERO and METALINE as planners: one step of a network law from the network's readings.

A planner here satisfies :class:`rampnet.coordinator.planner.StepPlanner`, so the same object plans
in the coordinator process (``rampnet coordinator`` builds it from the scenario and hands it in,
since ``coordinator`` does not import ``agents``) and inside the in-process controllers of
:mod:`rampnet.control.step_controllers`: a distributed run takes exactly the in-process run's
decisions.

Each step reads the station occupancies, the rates applied and, per ramp, its queue (vehicles on
the ramp plus those waiting to be inserted) and the flow its stop line served. The rates' sources
are ``metaline``, or for HERO the ramp's role (:data:`HERO_SOURCES`); ``local`` where the law left
a ramp to ALINEA because its readings were unusable.
"""

from __future__ import annotations

import abc
import time

import numpy as np

from rampnet.agents.hero import Hero, RampReading
from rampnet.agents.laws import Decision
from rampnet.agents.metaline import Metaline
from rampnet.agents.queue_override import QueueControl
from rampnet.common.errors import ConfigError, MeasurementError, RateOutOfRangeError
from rampnet.common.scenario import Scenario
from rampnet.common.wire.protocol import Source
from rampnet.coordinator.mpc.planning import PlanOutcome, RampReadings
from rampnet.coordinator.planner import LawOutcome

__all__ = ["HERO_SOURCES", "HeroPlanner", "MetalinePlanner"]

#: HERO role -> the ``source`` of the rate.
HERO_SOURCES: dict[str, Source] = {
    "master": "hero-master",
    "slave": "hero-slave",
    "alinea": "hero",
    "fallback": "local",
}


def _ramp_values(ramps: RampReadings | None, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Queues (veh) and served flows (veh/h), shape (m,) each; NaN without ramp readings."""
    if ramps is None:
        return np.full(m, np.nan), np.full(m, np.nan)
    queue = np.asarray(ramps.queue_veh, dtype=float)
    served = np.asarray(ramps.served_veh_h, dtype=float)
    if queue.shape != (m,) or served.shape != (m,):
        raise MeasurementError(
            f"ramp readings must have shape ({m},), got queues {queue.shape} and served flows "
            f"{served.shape}"
        )
    return queue, served


def _record(
    started: float, notes: list[str | None], meter_ids: tuple[str, ...]
) -> dict[str, object]:
    """The step's record: status, compute time (s) and the law's notes by meter."""
    detail = "; ".join(f"{meter}: {note}" for meter, note in zip(meter_ids, notes, strict=True)
                       if note)  # fmt: skip
    return {"status": "ok", "solve_time_s": time.perf_counter() - started, "detail": detail}


class _LawPlanner(abc.ABC):
    """Shared by the planners: :meth:`plan` turns a bad input into no plan, naming it."""

    @abc.abstractmethod
    def step(
        self, occupancy_pct: np.ndarray, applied_veh_h: np.ndarray, ramps: RampReadings | None
    ) -> LawOutcome: ...

    def plan(
        self,
        occupancy_pct: np.ndarray,
        applied_veh_h: np.ndarray,
        ramps: RampReadings | None = None,
    ) -> PlanOutcome:
        """One step (see :meth:`step`); a bad input is no plan with status ``rejected_input``
        and the message, as the MPC's planner gives it."""
        try:
            return self.step(occupancy_pct, applied_veh_h, ramps)
        except (MeasurementError, RateOutOfRangeError) as exc:
            return PlanOutcome(None, {"status": "rejected_input", "message": str(exc)})


class HeroPlanner(_LawPlanner):
    """HERO over the scenario's meters (:mod:`rampnet.agents.hero`).

    Parameters
    ----------
    scenario : Scenario
    hero : Hero
        Its meters must be the scenario's, in order; it keeps HERO's memory.
    """

    def __init__(self, scenario: Scenario, hero: Hero) -> None:
        if hero.config.meter_ids != scenario.meter_ids:
            raise ConfigError(
                f"HERO's meters {list(hero.config.meter_ids)} are not the "
                f"scenario's {list(scenario.meter_ids)}"
            )
        self.hero = hero
        self._n = len(scenario.stations)
        self._stations = [scenario.station_index(m.station) for m in scenario.meters]

    def step(
        self, occupancy_pct: np.ndarray, applied_veh_h: np.ndarray, ramps: RampReadings | None
    ) -> LawOutcome:
        """One HERO step.

        Parameters
        ----------
        occupancy_pct : ndarray, shape (n,)
            Station occupancies (%).
        applied_veh_h : ndarray, shape (m,)
            Rates applied in the interval (veh/h).
        ramps : RampReadings or None
            Queues (on the ramp plus waiting, veh) and served flows (veh/h); None: no ramp
            readings, so every ramp falls back to ALINEA (HERO names the missing values).

        Raises
        ------
        MeasurementError
            On a wrong number of occupancies, rates or ramp readings.
        RateOutOfRangeError
            If an applied rate is not finite or outside the bounds.
        """
        started = time.perf_counter()
        ids = self.hero.config.meter_ids
        occupancy = np.asarray(occupancy_pct, dtype=float)
        if occupancy.shape != (self._n,):
            raise MeasurementError(
                f"HERO needs {self._n} station occupancies, got shape {occupancy.shape}"
            )
        queue, served = _ramp_values(ramps, len(ids))
        readings = [
            RampReading(float(occupancy[s]), float(queue[i]), float(served[i]))
            for i, s in enumerate(self._stations)
        ]
        decision = self.hero.decide(readings, np.asarray(applied_veh_h, dtype=float).tolist())
        sources = tuple(HERO_SOURCES[role] for role in decision.roles)
        notes = list(decision.notes)
        return LawOutcome(
            np.array(decision.rates_veh_h),
            _record(started, notes, ids),
            sources=sources,
            notes=tuple(notes),
        )


class MetalinePlanner(_LawPlanner):
    """METALINE over every meter and station (:mod:`rampnet.agents.metaline`).

    With ``queue_controls`` (one per meter), each METALINE rate is raised to the queue-control
    rate where the ramp's queue (on the ramp plus waiting to be inserted) would pass its limit,
    as the queue override does for a local law (``metaline+q``); the rate's source stays
    ``metaline`` and the note says so.

    Parameters
    ----------
    scenario : Scenario
    metaline : Metaline
        Its meters and stations must be the scenario's, in order.
    queue_controls : list of QueueControl, optional
    """

    def __init__(
        self,
        scenario: Scenario,
        metaline: Metaline,
        queue_controls: list[QueueControl] | None = None,
    ) -> None:
        c = metaline.config
        if c.meter_ids != scenario.meter_ids or c.station_ids != scenario.station_ids:
            raise ConfigError("METALINE's meters and stations are not the scenario's")
        if queue_controls is not None and len(queue_controls) != len(scenario.meters):
            raise ConfigError(
                f"METALINE needs one queue control per meter, got {len(queue_controls)}"
            )
        self.metaline = metaline
        self.queue_controls = queue_controls

    def step(
        self, occupancy_pct: np.ndarray, applied_veh_h: np.ndarray, ramps: RampReadings | None
    ) -> LawOutcome:
        """One METALINE step (arguments as :meth:`HeroPlanner.step`; ramp readings are used
        only with queue controls, where a missing queue holds the last rate and says so).

        Raises
        ------
        MeasurementError
            On a wrong number of occupancies, rates or ramp readings.
        RateOutOfRangeError
            If an applied rate is not finite or outside the bounds.
        """
        started = time.perf_counter()
        ids = self.metaline.config.meter_ids
        last = np.asarray(applied_veh_h, dtype=float).tolist()
        decision = self.metaline.decide(np.asarray(occupancy_pct, dtype=float).tolist(), last)
        rates, notes = list(decision.rates_veh_h), list(decision.notes)
        if self.queue_controls is not None:
            queue, _ = _ramp_values(ramps, len(ids))
            for i, control in enumerate(self.queue_controls):
                proposed = Decision(rates[i], notes[i])
                raised = control.apply(proposed, float(queue[i]), last[i], "metaline")
                rates[i], notes[i] = raised.rate_veh_h, raised.note
        sources: tuple[Source, ...] = tuple(decision.sources)  # type: ignore[arg-type]
        return LawOutcome(
            np.array(rates),
            _record(started, notes, ids),
            sources=sources,
            notes=tuple(notes),
        )
