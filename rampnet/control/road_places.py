"""Where a scenario's stations sit on the road network, and which station is next downstream.

A freeway is a run of edges of one road class (SUMO's edge ``priority``): the station next
downstream of a station is the nearest other station reached driving downstream along edges of
its own edge's class, so a freeway-to-freeway connector (another class) ends a freeway. Used to
chain HERO's meters (:mod:`rampnet.control.ramp_chains`) and to order the space-time views
(:mod:`rampnet.plots.freeways`).
"""

from __future__ import annotations

import heapq
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from rampnet.common.errors import ConfigError
from rampnet.common.scenario import Scenario

__all__ = ["StationPlaces", "station_places"]


@dataclass(frozen=True)
class StationPlaces:
    """The located stations: per item (edge id, position m) of the station's first loop."""

    net: Any
    places: tuple[tuple[str, float], ...]
    at_edge: dict[str, list[tuple[float, int]]]

    def next_downstream(self, i: int) -> int | None:
        """The item nearest downstream of item ``i`` on its road class (Dijkstra over edge
        lengths), or None."""
        found = self.downstream(i)
        return None if found is None else found[0]

    def downstream(self, i: int) -> tuple[int, float] | None:
        """The item nearest downstream of item ``i`` on its road class and its distance along
        the road from item ``i`` (m), or None (:meth:`next_downstream`)."""
        edge, pos = self.places[i]
        ahead = [(p - pos, j) for p, j in self.at_edge.get(edge, []) if p > pos and j != i]
        if ahead:
            distance_m, j = min(ahead)
            return j, float(distance_m)
        start = self.net.getEdge(edge)
        road = start.getPriority()
        heap: list[tuple[float, int, str]] = []  # (distance m, item or -1 for an edge, edge)

        def push_next(from_edge: Any, distance: float) -> None:
            for nxt in from_edge.getOutgoing():
                if nxt.getPriority() == road:
                    heapq.heappush(heap, (distance, -1, nxt.getID()))

        push_next(start, start.getLength() - pos)
        seen: set[str] = set()
        while heap:
            distance, item, eid = heapq.heappop(heap)
            if item >= 0:  # items enter the heap at their distance: the first popped is nearest
                return item, float(distance)
            if eid in seen:
                continue
            seen.add(eid)
            here = [(p, j) for p, j in self.at_edge.get(eid, []) if j != i]
            if here:
                p, j = min(here)
                heapq.heappush(heap, (distance + p, j, eid))
                continue
            edge_obj = self.net.getEdge(eid)
            push_next(edge_obj, distance + edge_obj.getLength())
        return None


def station_places(scenario: Scenario, stations: Sequence[int]) -> StationPlaces:
    """Locate the stations ``stations`` (indices into ``scenario.stations``; items in that order).

    Raises
    ------
    ConfigError
        If the network cannot be read or a station's first loop or its lane is unknown.
    """
    import sumolib

    from rampnet.networks.check import read_induction_loops

    try:
        net = sumolib.net.readNet(str(scenario.sumo.net))
    except Exception as exc:  # sumolib raises bare SAX / Key / Value errors on broken files
        raise ConfigError(f"SUMO network {str(scenario.sumo.net)!r} cannot be read: {exc}") from exc
    loops = read_induction_loops(scenario.sumo.additional)
    at_edge: dict[str, list[tuple[float, int]]] = defaultdict(list)
    places: list[tuple[str, float]] = []
    for i, s in enumerate(stations):
        station = scenario.stations[s]
        loop = loops.get(station.loops[0])
        if loop is None:
            raise ConfigError(f"station {station.id!r}: loop {station.loops[0]!r} is not declared")
        try:
            edge = net.getLane(loop.lane).getEdge().getID()
        except KeyError:
            raise ConfigError(
                f"station {station.id!r}: lane {loop.lane!r} is not in the network"
            ) from None
        places.append((edge, loop.pos_m))
        at_edge[edge].append((loop.pos_m, i))
    return StationPlaces(net, tuple(places), dict(at_edge))
