"""Controllers the in-process runner drives: local laws per meter, HERO or METALINE over the
network, or an MPC.

A step controller maps the measurement of interval k to the rates of interval k + 1 and says,
per meter, where each rate came from: ``local`` (the meter's local law, or the ALINEA fallback of
a network law), ``mpc``, ``metaline``, or for HERO the ramp's role (``hero-master``,
``hero-slave``, ``hero`` for a ramp with no role, on HERO's ALINEA-with-queue-control layer).
The MPC controller keeps every meter's local law running beside it (as the agents do) and falls
back to the local rates for a step whose solve did not return a usable plan.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field

import numpy as np

from rampnet.agents.baseline import LocalLawBaseline
from rampnet.agents.hero import Hero
from rampnet.agents.laws import ControlLaw
from rampnet.agents.metaline import Metaline
from rampnet.agents.queue_override import QueueControl
from rampnet.common.errors import ConfigError
from rampnet.common.scenario import Scenario
from rampnet.control.network_laws import HeroPlanner, MetalinePlanner
from rampnet.coordinator.districts.scheme import DistrictMPC, DistrictSettings
from rampnet.coordinator.districts.split import DistrictSplit
from rampnet.coordinator.identification.online import OnlineConfig, OnlineLearner
from rampnet.coordinator.model import DynamicsModel
from rampnet.coordinator.mpc import MPCConfig
from rampnet.coordinator.mpc.planning import Planner, RampReadings
from rampnet.coordinator.planner import learn_step
from rampnet.sim.measurement import IntervalMeasurement

__all__ = [
    "DistrictMPCController",
    "HeroController",
    "LocalLawsController",
    "MPCController",
    "MetalineController",
    "StepController",
    "StepDecision",
]


@dataclass(frozen=True)
class StepDecision:
    """Rates for the next interval and how they were obtained.

    Attributes
    ----------
    rates_veh_h : ndarray, shape (m,)
    sources : tuple of str, shape (m,)
        Where each meter's rate came from (see the module docstring).
    notes : tuple of (meter id, note)
        What the laws reported (held rates, queue overrides, HERO's roles, fallbacks).
    solver : dict
        For MPC steps: ``status``, ``solve_time_s``, ``iterations``, ``objective``.
    """

    rates_veh_h: np.ndarray
    sources: tuple[str, ...]
    notes: tuple[tuple[str, str], ...] = ()
    solver: dict[str, object] = field(default_factory=dict)


class StepController(abc.ABC):
    """Maps interval k's measurement to interval k + 1's rates.

    Attributes
    ----------
    station_targets_pct : ndarray of shape (n,) or None
        The per-station target occupancies the controller tracks (%), resolved once when
        :meth:`rampnet.control.specs.ControllerSpec.build` built it, for the run's result to
        measure from; None for the scenario's one target (``target = "fixed"``) or a controller
        built by hand.
    """

    station_targets_pct: np.ndarray | None = None

    @abc.abstractmethod
    def decide(self, measurement: IntervalMeasurement) -> StepDecision: ...

    def observe(self, measurement: IntervalMeasurement) -> dict[str, object]:
        """See a measurement whose next rates another controller sets (the burn-in under
        ``[control] burn_in = "alinea"``); a controller that learns records it, others ignore
        it. Returns what goes into that step's solver record (nothing here)."""
        return {}


class LocalLawsController(StepController):
    """One local law per meter, each reading its own station and ramp (the laws stepped by
    :class:`rampnet.agents.baseline.LocalLawBaseline`, the residual policies' baseline).

    A law reads its ramp's queue as the measurement's ``seen_queue_veh``: the loops' estimate
    where the meter declares queue loops."""

    def __init__(self, scenario: Scenario, laws: list[ControlLaw]) -> None:
        self.scenario = scenario
        self.laws = laws
        self._baseline = LocalLawBaseline(laws)
        self._station_of = np.array([scenario.station_index(m.station) for m in scenario.meters])

    def decide(self, measurement: IntervalMeasurement) -> StepDecision:
        s = self._station_of
        rates, notes = self._baseline.decide(
            measurement.occupancy_pct[s],
            measurement.flow_veh_h[s],
            measurement.seen_queue_veh,
            measurement.rate_veh_h,
        )
        meters = self.scenario.meters
        named = tuple((m.id, note) for m, note in zip(meters, notes, strict=True) if note)
        return StepDecision(rates, ("local",) * len(self.laws), named)


class MPCController(StepController):
    """Centralized MPC on an identified model, with the local laws as fallback.

    Parameters
    ----------
    scenario : Scenario
    model : DynamicsModel
        Its stations and meters must be the scenario's, in order.
    fallback : LocalLawsController
        Run every step (so a fallback is bumpless); its rates are used when a solve fails.
    config : MPCConfig
    linear : bool
        Use the one-QP :class:`~rampnet.coordinator.mpc.LinearMPC` (DMD-MPC) instead of the SQP.
    online : OnlineConfig, optional
        Keep learning in the loop (:mod:`rampnet.coordinator.identification.online`): each
        step's solver record says which model version planned (``model_version``) and carries
        the gate's verdict on a candidate (``model_event``) at the step it was judged.
    """

    def __init__(
        self,
        scenario: Scenario,
        model: DynamicsModel,
        fallback: LocalLawsController,
        config: MPCConfig,
        *,
        linear: bool = False,
        online: OnlineConfig | None = None,
    ) -> None:
        if tuple(model.station_ids) != scenario.station_ids:
            raise ConfigError(
                f"model stations {list(model.station_ids)} are not the scenario's "
                f"{list(scenario.station_ids)}"
            )
        if tuple(model.meter_ids) != scenario.meter_ids:
            raise ConfigError(
                f"model meters {list(model.meter_ids)} are not the scenario's "
                f"{list(scenario.meter_ids)}"
            )
        self.scenario = scenario
        self.fallback = fallback
        self.planner = Planner(model, config, linear=linear)
        self.learner = None if online is None else OnlineLearner(model, online, wait_s=None)

    def decide(self, measurement: IntervalMeasurement) -> StepDecision:
        local = self.fallback.decide(measurement)
        ramps = RampReadings(measurement.ramp_queue_veh, measurement.served_veh_h)
        learning = self._learn(measurement)
        outcome = self.planner.plan(measurement.occupancy_pct, measurement.rate_veh_h, ramps)
        solver = {**outcome.solver, **learning}
        if self.learner is not None:
            self.learner.start_if_due(measurement.k)
        if outcome.rates_veh_h is None:
            return StepDecision(local.rates_veh_h, local.sources, local.notes, solver)
        return StepDecision(outcome.rates_veh_h, ("mpc",) * len(local.sources), local.notes, solver)

    def observe(self, measurement: IntervalMeasurement) -> dict[str, object]:
        """A burn-in measurement: the planner's estimators and the learner take it in; the MPC
        does not plan on it."""
        ramps = RampReadings(measurement.ramp_queue_veh, measurement.served_veh_h)
        self.planner.observe(measurement.occupancy_pct, measurement.rate_veh_h, ramps)
        if self.learner is None:
            return {}
        record = self._learn(measurement)
        self.learner.start_if_due(measurement.k)
        return record

    def _learn(self, measurement: IntervalMeasurement) -> dict[str, object]:
        """Record the step for the learner and take its candidate; the solver record's part."""
        if self.learner is None:
            return {}
        m = measurement
        return learn_step(self.learner, self.planner, m.k, m.occupancy_pct, m.rate_veh_h,
                          m.served_veh_h)[1]  # fmt: skip


class DistrictMPCController(StepController):
    """The MPC split into districts (:mod:`rampnet.coordinator.districts`), with the local laws as
    fallback: a district whose solve gave no usable plan runs its meters' local rates.

    Parameters
    ----------
    scenario : Scenario
    model : DynamicsModel
        The network's SINDYc model (local library); its stations and meters the scenario's.
    fallback : LocalLawsController
    config : MPCConfig
        The network MPC's configuration, applied to every district.
    split : DistrictSplit
    settings : DistrictSettings, optional
    """

    def __init__(
        self,
        scenario: Scenario,
        model: DynamicsModel,
        fallback: LocalLawsController,
        config: MPCConfig,
        split: DistrictSplit,
        settings: DistrictSettings | None = None,
    ) -> None:
        if (tuple(model.station_ids), tuple(model.meter_ids)) != (
            scenario.station_ids,
            scenario.meter_ids,
        ):
            raise ConfigError("the model's stations and meters are not the scenario's")
        self.scenario = scenario
        self.fallback = fallback
        self.mpc = DistrictMPC(model, config, split, settings)

    def decide(self, measurement: IntervalMeasurement) -> StepDecision:
        local = self.fallback.decide(measurement)
        ramps = RampReadings(measurement.ramp_queue_veh, measurement.served_veh_h)
        step = self.mpc.plan(measurement.occupancy_pct, measurement.rate_veh_h, ramps,
                             k=measurement.k, t_s=measurement.t_end_s)  # fmt: skip
        rates = np.where(step.planned, step.rates_veh_h, local.rates_veh_h)
        sources = tuple(
            "mpc" if planned else source
            for planned, source in zip(step.planned, local.sources, strict=True)
        )
        return StepDecision(rates, sources, local.notes, step.solver)

    def observe(self, measurement: IntervalMeasurement) -> dict[str, object]:
        """A burn-in measurement: every district's estimators take it in."""
        ramps = RampReadings(measurement.ramp_queue_veh, measurement.served_veh_h)
        self.mpc.observe(measurement.occupancy_pct, measurement.rate_veh_h, ramps)
        return {}


def _meter_notes(scenario: Scenario, notes: tuple[str | None, ...]) -> tuple[tuple[str, str], ...]:
    return tuple(
        (meter.id, note) for meter, note in zip(scenario.meters, notes, strict=True) if note
    )


class _NetworkLawController(StepController):
    """A network law's planner (:mod:`~rampnet.control.network_laws`) on the world's measurements.

    The same planner the coordinator process runs."""

    def __init__(self, scenario: Scenario, planner: HeroPlanner | MetalinePlanner) -> None:
        self.scenario = scenario
        self.planner = planner

    def decide(self, measurement: IntervalMeasurement) -> StepDecision:
        ramps = RampReadings(measurement.ramp_queue_veh, measurement.served_veh_h)
        outcome = self.planner.step(measurement.occupancy_pct, measurement.rate_veh_h, ramps)
        return StepDecision(
            np.array(outcome.rates_veh_h),
            outcome.sources,
            _meter_notes(self.scenario, outcome.notes),
        )


class HeroController(_NetworkLawController):
    """HERO over the whole network (:mod:`rampnet.agents.hero`).

    Each ramp's queue is what is on it plus what waits to be inserted (``queue_veh +
    backlog_veh``), or the loops' estimate where the meter declares queue loops
    (``ramp_queue_veh``); its served flow is the vehicles past its stop line over the interval.
    """

    def __init__(self, scenario: Scenario, hero: Hero) -> None:
        super().__init__(scenario, HeroPlanner(scenario, hero))
        self.hero = hero


class MetalineController(_NetworkLawController):
    """METALINE over every meter and station (:mod:`rampnet.agents.metaline`).

    With ``queue_controls`` (one per meter), each METALINE rate is raised to the queue-control
    rate where the ramp's queue (on the ramp plus waiting to be inserted) would pass its limit
    (``metaline+q``); the rate's source stays ``metaline`` and the note says so.
    """

    def __init__(
        self,
        scenario: Scenario,
        metaline: Metaline,
        queue_controls: list[QueueControl] | None = None,
    ) -> None:
        super().__init__(scenario, MetalinePlanner(scenario, metaline, queue_controls))
        self.metaline = metaline
