"""Each freeway's metered ramps in order, upstream first: the chains HERO recruits along.

A freeway is a run of edges of one road class, SUMO's edge ``priority`` (netconvert's road
importance; the bundled networks give mainlines 3, freeway-to-freeway connectors 2 and ramps 1).
A meter sits where its station's first loop is. The meter next downstream of meter a on its
freeway is the nearest meter station reached driving downstream from a's station along edges of
the class of a's station edge only; a connector to another freeway is of another class, so a
chain never crosses one, even where the freeways form a ring (``glendale``'s triangle).

Computed here, in the application layer, from the scenario's network file, rather than stored
in the scenario: the network already says it, so a second copy could only disagree with it.
"""

from __future__ import annotations

from collections import defaultdict

from rampnet.common.errors import ConfigError
from rampnet.common.scenario import Scenario

__all__ = ["ramp_chains"]


def ramp_chains(scenario: Scenario) -> tuple[tuple[int, ...], ...]:
    """The meters of ``scenario`` grouped by freeway, each group in driving order.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    tuple of tuple of int
        Meter indices (scenario order), one tuple per freeway, upstream first; every meter in
        exactly one, a meter alone on its freeway in a tuple of one. Ordered by the first
        meter's index.

    Raises
    ------
    ConfigError
        If the network cannot be read, a station's loop or lane is unknown, two meters lead to
        the same next meter (a merge of two roads of one class), or meters lie on a ring of one
        road class (no upstream end).
    """
    from rampnet.control.road_places import station_places

    located = station_places(
        scenario, [scenario.station_index(meter.station) for meter in scenario.meters]
    )
    successor = {}
    for i in range(len(scenario.meters)):
        j = located.next_downstream(i)
        if j is not None:
            successor[i] = j
    ids = scenario.meter_ids
    predecessors: dict[int, list[int]] = defaultdict(list)
    for i, j in successor.items():
        predecessors[j].append(i)
    for j, before in predecessors.items():
        if len(before) > 1:
            raise ConfigError(
                f"meters {[ids[i] for i in before]} all lead to meter {ids[j]!r} on one road "
                f"class: HERO needs each freeway's meters in a single chain"
            )
    chains = []
    for head in (i for i in range(len(ids)) if i not in predecessors):
        chain = [head]
        while chain[-1] in successor:
            chain.append(successor[chain[-1]])
        chains.append(tuple(chain))
    ring = sorted(set(range(len(ids))) - {i for chain in chains for i in chain})
    if ring:
        raise ConfigError(
            f"meters {[ids[i] for i in ring]} lie on a ring of one road class (SUMO edge "
            f"priority): HERO needs each freeway's chain to have an upstream end"
        )
    return tuple(chains)
