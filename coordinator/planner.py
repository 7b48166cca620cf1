"""What the coordinator plans with each step: the MPC, or a network law the application injects.

The coordinator process answers every network state with the plan of a :class:`StepPlanner`. For the
MPC that is :class:`rampnet.coordinator.mpc.planning.Planner`, which the process builds from its
model. The network laws (HERO, METALINE) live in ``agents``, which the coordinator does not import;
the application layer (``rampnet coordinator``) builds them as planners and hands them in. A law's
step says per meter which law made each rate and what it noted (:class:`LawOutcome`); an MPC plan's
rates are all ``mpc``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from rampnet.common.errors import ConfigError
from rampnet.common.wire.protocol import SOURCES, Source
from rampnet.coordinator.identification.online import ModelEvent, OnlineLearner
from rampnet.coordinator.mpc.planning import Planner, PlanOutcome, RampReadings

__all__ = ["LawOutcome", "StepPlanner", "learn_step", "plan_sources"]


class StepPlanner(Protocol):
    """Turns what was measured after an interval into rates for the next one, or no plan.

    It keeps whatever state it needs between steps (a law's memory, the MPC's estimates).
    """

    def plan(
        self,
        occupancy_pct: np.ndarray,
        applied_veh_h: np.ndarray,
        ramps: RampReadings | None = None,
    ) -> PlanOutcome:
        """One step.

        Parameters
        ----------
        occupancy_pct : ndarray, shape (n,)
            Station occupancies of the interval just measured (%).
        applied_veh_h : ndarray, shape (m,)
            Rates applied during that interval (veh/h), whatever their source.
        ramps : RampReadings, optional
            Each ramp's queue (on the ramp plus waiting to be inserted, veh) and served flow
            (veh/h).

        Returns
        -------
        PlanOutcome
            Rates (m,) or None, and the step's record (``status`` first).
        """
        ...


@dataclass(frozen=True)
class LawOutcome(PlanOutcome):
    """A network law's step: the rates, and per meter the law that made each and its note.

    Attributes
    ----------
    sources : tuple of str, shape (m,)
        One of :data:`rampnet.common.wire.protocol.SOURCES` per meter (``hero-master``,
        ``metaline``, ``local`` for a ramp the law left to ALINEA …); empty without rates.
    notes : tuple of (str or None), shape (m,)
        What the law reported per meter (roles taken, queue control, fallbacks); empty
        without rates.

    Raises
    ------
    ConfigError
        If ``sources`` or ``notes`` does not have one entry per rate, or a source is unknown.
    """

    sources: tuple[Source, ...] = ()
    notes: tuple[str | None, ...] = ()

    def __post_init__(self) -> None:
        m = 0 if self.rates_veh_h is None else len(self.rates_veh_h)
        if len(self.sources) != m or len(self.notes) != m:
            raise ConfigError(
                f"a law's step needs one source and one note per rate ({m}), got "
                f"{len(self.sources)} and {len(self.notes)}"
            )
        unknown = sorted(set(self.sources) - set(SOURCES))
        if unknown:
            raise ConfigError(f"unknown rate sources {unknown}; sources: {list(SOURCES)}")


def plan_sources(outcome: PlanOutcome) -> tuple[Source, ...]:
    """Per meter, the law that made ``outcome``'s rates: a law's own, else ``mpc``; () if none."""
    if outcome.rates_veh_h is None:
        return ()
    if isinstance(outcome, LawOutcome):
        return outcome.sources
    mpc: tuple[Source, ...] = ("mpc",)
    return mpc * len(outcome.rates_veh_h)


def learn_step(
    learner: OnlineLearner,
    planner: Planner,
    k: int,
    occupancy_pct: np.ndarray,
    rate_veh_h: np.ndarray,
    served_veh_h: np.ndarray,
) -> tuple[ModelEvent | None, dict[str, object]]:
    """One step of learning in the loop, as the in-process MPC and the coordinator take it.

    The learner records step ``k``'s occupancies (%) with the input the planner feeds its model
    over the interval before (served flows or rates, veh/h), takes a finished candidate's verdict
    and, on a swap, the planner plans with the new model from this step on.

    Returns
    -------
    event : ModelEvent or None
        The gate's verdict at this step, if one.
    record : dict
        The step's solver-record part: ``model_version`` and, with a verdict, ``model_event``.
    """
    u_into = served_veh_h if planner.feeds_served_flow else rate_veh_h
    learner.observe(k, np.asarray(occupancy_pct, dtype=float), np.asarray(u_into, dtype=float))
    event = learner.take(k)
    if event is not None and event.accepted:
        planner.replace_model(learner.model)
    record: dict[str, object] = {"model_version": learner.version}
    if event is not None:
        record["model_event"] = event.to_dict()
    return event, record
