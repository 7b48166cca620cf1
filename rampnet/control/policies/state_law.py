"""A trained policy as an agent's law in the distributed system (``policy:PATH`` in ``launch``).

Each agent process of a policy run loads the policy (:class:`rampnet.control.policies.controller.
PolicyController`, the very controller ``rampnet compare`` runs in-process) and decides its own
meter's rate from the bridge's :class:`~rampnet.common.wire.protocol.NetworkState` of the step: the
observation is built from the state exactly as the environment builds it from its measurement,
and a ``residual`` policy adds its correction to the ALINEA rate of the same state. Every agent
runs the whole policy on the whole state (a few microseconds of MLP for six meters) and applies
its own row, so the distributed run applies the same rates as the in-process one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rampnet.agents.state_law import StateDecision
from rampnet.common.errors import ConfigError
from rampnet.common.scenario import Scenario
from rampnet.common.wire.protocol import NetworkState
from rampnet.control.policies.controller import POLICY_SOURCE, PolicyController

__all__ = ["PolicyStateLaw", "StateReading"]


@dataclass(frozen=True)
class StateReading:
    """A network state as the arrays a policy observes.

    An :class:`~rampnet.sim.measurement.IntervalReading`.

    Attributes
    ----------
    k : int
    occupancy_pct, flow_veh_h, speed_m_s : ndarray, shape (n,)
        Per station (%, veh/h, m/s; speed NaN where the state has none).
    queue_veh, backlog_veh, rate_veh_h : ndarray, shape (m,)
        Per meter (veh, veh, veh/h): the queue and backlog as the bridge published them,
        which is as the controllers see them (the loops' estimate and no backlog where a
        meter declares queue loops).
    """

    k: int
    occupancy_pct: np.ndarray
    flow_veh_h: np.ndarray
    speed_m_s: np.ndarray
    queue_veh: np.ndarray
    backlog_veh: np.ndarray
    rate_veh_h: np.ndarray

    @property
    def seen_queue_veh(self) -> np.ndarray:
        """The queue as the controllers see it: the published one (veh), shape (m,)."""
        return self.queue_veh

    @property
    def seen_backlog_veh(self) -> np.ndarray:
        """The backlog as the controllers see it: the published one (veh), shape (m,)."""
        return self.backlog_veh

    @classmethod
    def of(cls, state: NetworkState, scenario: Scenario) -> StateReading:
        """The state's arrays, their lengths checked against the scenario.

        Raises
        ------
        ProtocolError
            A field whose length is not the scenario's (:meth:`NetworkState.check_sizes`).
        """
        state.check_sizes(len(scenario.stations), len(scenario.meters))
        speed = [np.nan if v is None else v for v in state.speed_m_s]
        return cls(
            k=state.k,
            occupancy_pct=np.asarray(state.occupancy_pct, dtype=float),
            flow_veh_h=np.asarray(state.flow_veh_h, dtype=float),
            speed_m_s=np.asarray(speed, dtype=float),
            queue_veh=np.asarray(state.queue_veh, dtype=float),
            backlog_veh=np.asarray(state.backlog_veh, dtype=float),
            rate_veh_h=np.asarray(state.rate_veh_h, dtype=float),
        )


class PolicyStateLaw:
    """One meter's rate from a trained policy on the network state.

    A :class:`~rampnet.agents.state_law.StateLaw`.

    Parameters
    ----------
    scenario : Scenario
    path : Path
        The policy (what ``policy:PATH`` takes: an SB3 zip or an RLlib checkpoint folder).
    meter_id : str
        The agent's meter.

    Raises
    ------
    ConfigError
        What :class:`~rampnet.control.policies.controller.PolicyController` raises for the policy,
        or a meter that is not the scenario's.
    """

    def __init__(self, scenario: Scenario, path: Path, meter_id: str) -> None:
        if meter_id not in scenario.meter_ids:
            raise ConfigError(f"meter {meter_id!r} is not in scenario {scenario.name!r}")
        self.label = f"policy:{path}"
        self.scenario = scenario
        self.meter_id = meter_id
        self._index = scenario.meter_ids.index(meter_id)
        self._controller = PolicyController(scenario, Path(path))

    def decide(self, state: NetworkState) -> StateDecision:
        """The policy's rate for this meter after ``state`` (veh/h), with its notes."""
        decision = self._controller.decide(StateReading.of(state, self.scenario))
        notes = "; ".join(note for meter, note in decision.notes if meter == self.meter_id)
        return StateDecision(float(decision.rates_veh_h[self._index]), POLICY_SOURCE, notes)
