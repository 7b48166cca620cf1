"""A scenario's district split: its freeways read from the network, then the split.

Each freeway's stations in driving order come from the network as HERO's chains do
(:mod:`rampnet.control.road_places`: the next station downstream along edges of the station
edge's road class, so a freeway-to-freeway connector ends a freeway); the station graph and the
boundaries from :func:`rampnet.coordinator.identification.topology.topology_from_scenario`. The
split itself is :func:`rampnet.coordinator.districts.split.split_districts`.

Where two stations of one road class lead to the same next station (a merge of two roads of one
class) the first of them (scenario order) keeps the link and the other's freeway ends there; a
ring of one road class is cut before its first station (scenario order).
"""

from __future__ import annotations

from collections import defaultdict
from typing import TYPE_CHECKING

from rampnet.common.scenario import Scenario
from rampnet.coordinator.districts.split import DistrictSplit, split_districts

if TYPE_CHECKING:
    from rampnet.coordinator.identification.sindyc import SINDYcModel

__all__ = ["freeway_stations", "model_districts", "scenario_districts"]


def freeway_stations(scenario: Scenario) -> tuple[tuple[str, ...], ...]:
    """Each freeway's station ids in driving order, upstream first, every station on one.

    Raises
    ------
    ConfigError
        If the network cannot be read or a station's loop or lane is unknown.
    """
    from rampnet.control.road_places import station_places

    n = len(scenario.stations)
    located = station_places(scenario, list(range(n)))
    successor: dict[int, int] = {}
    taken: dict[int, int] = {}
    for i in range(n):
        j = located.next_downstream(i)
        if j is not None and j not in taken:
            successor[i] = j
            taken[j] = i
    predecessors: dict[int, list[int]] = defaultdict(list)
    for i, j in successor.items():
        predecessors[j].append(i)
    chains: list[list[int]] = []
    placed: set[int] = set()

    def follow(head: int) -> None:
        chain = [head]
        placed.add(head)
        while chain[-1] in successor and successor[chain[-1]] not in placed:
            chain.append(successor[chain[-1]])
            placed.add(chain[-1])
        chains.append(chain)

    for head in range(n):
        if head not in predecessors:
            follow(head)
    for head in range(n):  # rings: cut before the first station left
        if head not in placed:
            follow(head)
    ids = scenario.station_ids
    return tuple(tuple(ids[i] for i in chain) for chain in sorted(chains, key=min))


def scenario_districts(scenario: Scenario, k: int, *, distance: int = 2) -> DistrictSplit:
    """Split ``scenario``'s meters and stations into ``k`` districts (see
    :func:`~rampnet.coordinator.districts.split.split_districts`).

    Parameters
    ----------
    scenario : Scenario
    k : int
        Districts, 1 <= k <= the scenario's meters.
    distance : int
        Station hops of the boundaries (>= 0).

    Raises
    ------
    ConfigError
        A bad ``k`` or distance, or a network that cannot be read.
    """
    from rampnet.coordinator.identification.topology import topology_from_scenario

    meter_stations = {meter.id: meter.station for meter in scenario.meters}
    return split_districts(
        freeway_stations(scenario),
        meter_stations,
        topology_from_scenario(scenario),
        k,
        distance=distance,
    )


def model_districts(
    scenario: Scenario, model: SINDYcModel, k: int, *, cooperative: bool = True
) -> DistrictSplit:
    """``scenario`` in ``k`` districts with boundaries as far as the districts' models read: the
    local library's neighbourhood of ``model``, twice it for the cooperative scheme (a district
    then also predicts the stations its plan acts on, which read that far again).

    Raises
    ------
    ConfigError
        A bad ``k``, or a network that cannot be read.
    """
    hops = model.config.neighbourhood * (2 if cooperative else 1)
    return scenario_districts(scenario, k, distance=hops)
