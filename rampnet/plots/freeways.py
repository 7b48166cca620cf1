"""The stations of a scenario grouped by freeway, in driving order, for the space-time views.

A freeway is a run of edges of one road class (:mod:`rampnet.control.road_places`).
"""

from __future__ import annotations

from rampnet.common.scenario import Scenario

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
    from rampnet.control.road_places import station_places

    located = station_places(scenario, range(len(scenario.stations)))
    n = len(located.places)
    successor: dict[int, int] = {}
    for i in range(n):
        j = located.next_downstream(i)
        if j is not None and j not in successor.values():
            successor[i] = j
    heads = [i for i in range(n) if i not in successor.values()]
    placed: set[int] = set()
    chains = []
    for head in [*heads, *range(n)]:  # then what is left: rings, from their first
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
