"""The stations of a scenario grouped by freeway, in driving order, for the space-time views.

A freeway is a run of edges of one road class (SUMO's edge ``priority``), as in
:mod:`rampnet.ramp_chains`: the station next downstream of a station is the nearest other station
reached driving downstream along edges of its own edge's class, so a freeway-to-freeway
connector (another class) ends a freeway.
"""

from __future__ import annotations

import heapq
from collections import defaultdict
from typing import Any

from common.errors import ConfigError
from common.scenario import Scenario

__all__ = ["station_freeways"]


def station_freeways(scenario: Scenario) -> tuple[tuple[str, ...], ...]:
    """Station ids per freeway, upstream first.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    tuple of tuple of str
        One tuple per freeway, every station in exactly one; freeways ordered by their first
        station's place in the scenario. Stations on a ring of one road class (no upstream end)
        start from the first of them in scenario order.

    Raises
    ------
    ConfigError
        If the network cannot be read or a station's first loop or its lane is unknown.
    """
    import sumolib

    from networks.check import read_induction_loops

    try:
        net = sumolib.net.readNet(str(scenario.sumo.net))
    except Exception as exc:  # sumolib raises bare SAX / Key / Value errors on broken files
        raise ConfigError(f"SUMO network {str(scenario.sumo.net)!r} cannot be read: {exc}") from exc
    loops = read_induction_loops(scenario.sumo.additional)
    at_edge: dict[str, list[tuple[float, int]]] = defaultdict(list)
    places: list[tuple[str, float]] = []
    for i, station in enumerate(scenario.stations):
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
    successor: dict[int, int] = {}
    for i, (edge, pos) in enumerate(places):
        j = _next_station(net, at_edge, edge, pos, i)
        if j is not None and j not in successor.values():
            successor[i] = j
    heads = [i for i in range(len(places)) if i not in successor.values()]
    placed: set[int] = set()
    chains = []
    for head in [*heads, *range(len(places))]:  # then what is left: rings, from their first
        if head in placed:
            continue
        chain = [head]
        while chain[-1] in successor and successor[chain[-1]] not in placed | set(chain):
            chain.append(successor[chain[-1]])
        placed.update(chain)
        chains.append(chain)
    chains.sort(key=min)
    ids = scenario.station_ids
    return tuple(tuple(ids[i] for i in chain) for chain in chains)


def _next_station(
    net: Any, at_edge: dict[str, list[tuple[float, int]]], edge: str, pos: float, me: int
) -> int | None:
    """The nearest other station downstream of (``edge``, ``pos``) on the same road class
    (Dijkstra over edge lengths)."""
    ahead = [(p - pos, j) for p, j in at_edge.get(edge, []) if p > pos and j != me]
    if ahead:
        return min(ahead)[1]
    start = net.getEdge(edge)
    road = start.getPriority()
    heap: list[tuple[float, str]] = []

    def push_next(from_edge: Any, distance: float) -> None:
        for nxt in from_edge.getOutgoing():
            if nxt.getPriority() == road:
                heapq.heappush(heap, (distance, nxt.getID()))

    push_next(start, start.getLength() - pos)
    seen: set[str] = set()
    best: tuple[float, int] | None = None
    while heap:
        distance, eid = heapq.heappop(heap)
        if best is not None and distance >= best[0]:
            break
        if eid in seen:
            continue
        seen.add(eid)
        here = [(p, j) for p, j in at_edge.get(eid, []) if j != me]
        if here:
            p, j = min(here)
            if best is None or distance + p < best[0]:
                best = (distance + p, j)
            continue
        edge_obj = net.getEdge(eid)
        push_next(edge_obj, distance + edge_obj.getLength())
    return None if best is None else best[1]
