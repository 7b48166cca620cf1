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
from rampnet.coordinator.mpc.planning import PlanOutcome, RampReadings

__all__ = ["LawOutcome", "StepPlanner", "plan_sources"]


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
