"""The stations of a scenario grouped by freeway, in driving order, for the space-time views.

A freeway is a run of edges of one road class (:mod:`rampnet.control.road_places`).
"""

from __future__ import annotations

from rampnet.common.scenario import Scenario

__all__ = ["freeway_layout", "station_distances_km", "station_freeways"]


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
    return tuple(tuple(ids) for ids, _ in _chains(scenario))


def station_distances_km(scenario: Scenario) -> dict[str, float]:
    """Each station's distance along its freeway from the freeway's first station (km).

    Measured between the stations' first loops along the road (SUMO edge lengths), in the
    order of :func:`station_freeways`; the first station of each freeway is at 0.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    dict of str to float
        Station id -> km.

    Raises
    ------
    ConfigError
        As :func:`station_freeways`.
    """
    return freeway_layout(scenario)[1]


def freeway_layout(
    scenario: Scenario,
) -> tuple[tuple[tuple[str, ...], ...], dict[str, float]]:
    """:func:`station_freeways` and :func:`station_distances_km` from one reading of the network.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    (tuple of tuple of str, dict of str to float)
    """
    chains = _chains(scenario)
    freeways = tuple(tuple(ids) for ids, _ in chains)
    return freeways, {s: km for ids, kms in chains for s, km in zip(ids, kms, strict=True)}


def _chains(scenario: Scenario) -> list[tuple[list[str], list[float]]]:
    """Per freeway its station ids, upstream first, and their distances from its first (km)."""
    from rampnet.control.road_places import station_places

    located = station_places(scenario, range(len(scenario.stations)))
    n = len(located.places)
    successor: dict[int, int] = {}
    gap_m: dict[int, float] = {}
    for i in range(n):
        found = located.downstream(i)
        if found is not None and found[0] not in successor.values():
            successor[i], gap_m[i] = found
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
    out = []
    for chain in chains:
        km = [0.0]
        for a in chain[:-1]:
            km.append(km[-1] + gap_m[a] / 1000.0)
        out.append(([ids[i] for i in chain], km))
    return out
