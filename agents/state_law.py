"""A law an agent runs on the whole network's state instead of its own measurement.

A trained policy (``policy:PATH``, built by :mod:`rampnet.control.policies.state_law`) observes more
than its own station: neighbouring stations and ramps, speeds, backlogs, the clock. Such an agent
subscribes to the bridge's :class:`~rampnet.common.wire.protocol.NetworkState` as the coordinator
does, and each step applies the rate its state law sets from the state of the step it is answering.
Its own local law (ALINEA) stays the fallback: a state that does not come within the plan timeout,
or a law that fails on it, gives the local rate, with the reason in the applied note.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from rampnet.common.wire.protocol import NetworkState, Source

__all__ = ["StateDecision", "StateLaw"]


@dataclass(frozen=True)
class StateDecision:
    """The rate a state law sets for the agent's meter.

    Attributes
    ----------
    rate_veh_h : float
        Rate for the next interval (veh/h).
    source : Source
        The law that made it, as the applied message reports it (``policy``).
    note : str
        What the law adjusted (a clip, its baseline's note), or empty.
    """

    rate_veh_h: float
    source: Source
    note: str = ""


class StateLaw(Protocol):
    """What an agent needs of a law on the network state."""

    #: What the agent logs at start (e.g. ``policy:results/rllib/policy``).
    label: str

    def decide(self, state: NetworkState) -> StateDecision:
        """The rate of the agent's meter for the interval after ``state``.

        Raises
        ------
        RampnetError
            If the state does not fit the scenario (its length, a missing value); the agent
            then applies its local rate and logs the error.
        """
        ...
