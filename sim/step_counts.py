"""Per-step vehicle counts the world needs, kept from SUMO's per-step change lists.

Two counts used to cost a scan of every loaded vehicle per SUMO step, which in a run with a long
insertion backlog (glendale: about 10 000 vehicles waiting by the end) was a tenth of the run's
time:

* the vehicles waiting to be inserted on each queue edge (TraCI's ``edge.getPendingVehicles``
  scans SUMO's whole pending list once per edge and hands back every id);
* the vehicles in the network (``vehicle.getIDCount`` builds the list of every vehicle id).

:class:`InsertionBacklog` keeps the first count from the vehicles SUMO built and inserted in each
step (the simulation's loaded and departed id lists, one subscription), and checks it every step
against SUMO's own totals: the vehicles SUMO has built (``stats.vehicles.loaded``) must all have
been seen, and the seen-not-departed vehicles must number SUMO's waiting ones
(``stats.vehicles.waiting``). Every vehicle SUMO holds for insertion has been built and not
inserted, so it is among the seen-not-departed vehicles of its edge; the totals being equal, no
edge can hold a seen vehicle that is not pending, and each edge's count is SUMO's. Where the
check fails (a vehicle built before the first step, one loaded ahead of its departure from a
route file's ``<vehicle>``, one SUMO discarded), that step's counts are asked of SUMO directly,
so they are SUMO's either way. Route files that give a vehicle a ``departEdge`` (which SUMO
counts on that edge, not on its route's first one) make every step ask SUMO.

:class:`NetworkCount` gives SUMO's running vehicles (``stats.vehicles.running``) less those
teleporting, which ``vehicle.getIDCount`` leaves out: while the teleport lists say a vehicle is
teleporting, the step asks SUMO's ``getIDCount`` itself.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["InsertionBacklog", "NetworkCount", "uses_depart_edge"]


def uses_depart_edge(paths: Iterable[Path]) -> bool:
    """Whether any of these SUMO input files gives a vehicle a ``departEdge``."""
    return any(b"departEdge" in Path(p).read_bytes() for p in paths)


class InsertionBacklog:
    """Vehicles waiting to be inserted on each of some edges, after every SUMO step.

    Parameters
    ----------
    edges : sequence of str
        The edges whose backlog is counted, in the order of :meth:`after_step`'s array.
    ask_every_step : bool
        Ask SUMO every step (``edge.getPendingVehicles``) instead of keeping the counts, e.g.
        for route files with ``departEdge`` (:func:`uses_depart_edge`).
    """

    def __init__(self, edges: Sequence[str], *, ask_every_step: bool = False) -> None:
        self._edges = tuple(edges)
        self._index = {e: j for j, e in enumerate(self._edges)}
        self._ask = bool(ask_every_step)
        self._counts = np.zeros(len(self._edges))
        self._on_edge: dict[str, int] = {}  # seen, not departed, on one of the edges
        self._seen = 0  # vehicles built since the start
        self._unplaced = 0  # seen and not departed, on any edge
        #: Steps whose counts were asked of SUMO (the check failed or ``ask_every_step``).
        self.asked_steps = 0

    def after_step(
        self,
        api: Any,
        loaded: Sequence[str],
        departed: Sequence[str],
        loaded_total: int,
        waiting_total: int,
    ) -> np.ndarray:
        """The step's backlog per edge (veh), shape (len(edges),); do not keep the array.

        Parameters
        ----------
        api : libsumo or traci module
        loaded, departed : sequence of str
            The ids SUMO built and inserted in the step (the simulation's loaded and departed
            id lists).
        loaded_total, waiting_total : int
            SUMO's ``stats.vehicles.loaded`` and ``stats.vehicles.waiting`` after the step.
        """
        vehicle = api.vehicle
        for vid in loaded:
            try:
                first = vehicle.getRoute(vid)[0]
            except Exception:  # noqa: BLE001 - discarded in the step it was built: not pending
                continue  # (the totals then differ, and the steps ask SUMO)
            j = self._index.get(first)
            if j is not None:
                self._on_edge[vid] = j
                self._counts[j] += 1
        for vid in departed:
            j = self._on_edge.pop(vid, None)
            if j is not None:
                self._counts[j] -= 1
        self._seen += len(loaded)
        self._unplaced += len(loaded) - len(departed)
        if self._ask or self._seen != loaded_total or self._unplaced != waiting_total:
            self.asked_steps += 1
            return np.array([len(api.edge.getPendingVehicles(e)) for e in self._edges], float)
        return self._counts


class NetworkCount:
    """The vehicles in the network after every SUMO step, as ``vehicle.getIDCount`` counts them."""

    def __init__(self) -> None:
        self._teleporting: set[str] = set()
        #: Steps that asked SUMO's ``vehicle.getIDCount`` (a vehicle was teleporting).
        self.asked_steps = 0

    def after_step(
        self,
        api: Any,
        running_total: int,
        teleport_starts: Iterable[str],
        teleport_ends: Iterable[str],
        arrived: Iterable[str],
    ) -> int:
        """Vehicles in the network after the step.

        Parameters
        ----------
        api : libsumo or traci module
        running_total : int
            SUMO's ``stats.vehicles.running`` after the step (teleporting vehicles included).
        teleport_starts, teleport_ends, arrived : iterable of str
            The step's ids of vehicles that began and ended a teleport, and that arrived.
        """
        teleporting = self._teleporting
        teleporting.update(teleport_starts)
        if teleporting:
            teleporting.difference_update(teleport_ends)
            teleporting.difference_update(arrived)
        if not teleporting:
            return running_total
        self.asked_steps += 1
        count = int(api.vehicle.getIDCount())
        if count == running_total:
            teleporting.clear()
        return count
