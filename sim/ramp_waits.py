"""Per-vehicle ramp waits, from the vehicles on each meter's queue edges SUMO step by step.

A vehicle's wait at a meter runs from when it wanted to join the ramp's queue to when it passed
the meter (left the meter's queue edges, whose last edge ends at the stop line):

* a vehicle that departs on a queue edge wanted to from its planned departure, so the time it
  waited to be inserted counts (``depart − departDelay``, SUMO's own figures for it);
* a vehicle that drives onto the queue edges from elsewhere joins in the step it drove onto
  them (SUMO's exit time of the edge before).

The end is the SUMO step in which it left the last of the meter's queue edges on its route (a
junction's internal lane between two queue edges still counts as queued): the begin of the
first step after which it is on none of them and past the last, which is SUMO's exit time of that
edge in ``--vehroute-output`` with ``exit-times``. Vehicles still queued
at the end of a run have no wait yet; :meth:`RampWaitTracker.oldest_s` gives how long the
longest-standing of them has stood on the edges.
"""

from __future__ import annotations

from collections.abc import Container, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["RampWaitTracker", "VEHICLE_ID_LIST"]

#: TraCI variable id of an edge's vehicle ids (traci.constants.LAST_STEP_VEHICLE_ID_LIST).
VEHICLE_ID_LIST = 0x12


class RampWaitTracker:
    """Follows the vehicles on each meter's queue edges and records each one's wait.

    Parameters
    ----------
    queue_edges : sequence of sequence of str, shape (m,)
        Each meter's queue edges.
    step_s : float
        SUMO's step length (s): a vehicle that departed within the last step was inserted onto
        the queue edge it stands on.
    """

    def __init__(self, queue_edges: Sequence[Sequence[str]], step_s: float) -> None:
        self._step_s = float(step_s)
        self._edges = [tuple(edges) for edges in queue_edges]
        self._since: list[dict[str, float]] = [{} for _ in self._edges]
        self._last: list[dict[str, int]] = [{} for _ in self._edges]
        self._done: list[list[tuple[str, float, float]]] = [[] for _ in self._edges]

    def after_step(
        self,
        results: Mapping[str, Mapping[int, Any]],
        vehicle: Any,
        arrived: Container[str],
        t_s: float,
    ) -> None:
        """Take one SUMO step's edge subscription results (with ``VEHICLE_ID_LIST``).

        Parameters
        ----------
        results : mapping of edge id to subscription values
            ``edge.getAllSubscriptionResults()`` after the step.
        vehicle : the SUMO API's ``vehicle`` domain
            For a new vehicle's route, departure and insertion delay.
        arrived : container of str
            The ids of the vehicles that left the network during the step (SUMO's arrived
            list); any other vehicle gone from the queue edges but not past its last queue
            edge stands on a junction between two of them.
        t_s : float
            Simulation time after the step (s).
        """
        for i, edges in enumerate(self._edges):
            here: set[str] = set()
            for edge in edges:
                here.update(results[edge][VEHICLE_ID_LIST])
            since = self._since[i]
            for vid in here.difference(since):
                depart = float(vehicle.getDeparture(vid))
                route = tuple(vehicle.getRoute(vid))
                self._last[i][vid] = max(j for j, e in enumerate(route) if e in edges)
                if depart > t_s - self._step_s - 1e-9 and route[0] in edges:
                    # inserted onto the queue this step: its wait began at its planned departure
                    since[vid] = depart - float(vehicle.getDepartDelay(vid))
                else:  # drove on during the step that began at t_s - step_s (SUMO's entry time)
                    since[vid] = t_s - self._step_s
            for vid in [v for v in since if v not in here]:
                if vid not in arrived and vehicle.getRouteIndex(vid) < self._last[i][vid]:
                    continue  # on a junction's internal lane between two queue edges
                start = since.pop(vid)
                del self._last[i][vid]
                # it left during the step that began at t_s - step_s, SUMO's exit time
                self._done[i].append((vid, start, t_s - self._step_s))

    def take(self) -> list[list[tuple[str, float, float]]]:
        """The waits completed since the last call, per meter (shape (m,)): each vehicle's
        ``(id, start_s, end_s)``, its wait ``end_s − start_s`` (s)."""
        out, self._done = self._done, [[] for _ in self._edges]
        return out

    def oldest_s(self, t_s: float) -> np.ndarray:
        """How long the longest-waiting vehicle still on each meter's queue edges has waited (s),
        shape (m,); 0 where none is."""
        return np.array([max((t_s - s for s in since.values()), default=0.0)
                         for since in self._since])  # fmt: skip
