"""What the economic MPC needs to know of a scenario's road geometry.

* Each station stands for the mainline stretch from the station upstream of it (or the freeway's
  entry) down to its own loops: its *segment*. Vehicles on it, from the station's occupancy o (%)
  with a vehicle length ℓ, are ``lanes · L · o / (100 ℓ)``: occupancy is the share of time a loop
  is covered, so o / 100 = ρ ℓ at density ρ (veh/m per lane).
* Each meter's queue storage: the vehicles its queue edges hold at a standstill, lane length over
  a vehicle's space (length + minimum gap).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rampnet.common.errors import ScenarioError
from rampnet.common.scenario import Scenario
from rampnet.networks.check import read_induction_loops

__all__ = [
    "MAX_SEGMENT_M",
    "VEHICLE_LENGTH_M",
    "VEHICLE_SPACE_M",
    "Geometry",
    "scenario_geometry",
]

#: Vehicle length ℓ (m) converting occupancy to density (SUMO's default passenger car).
VEHICLE_LENGTH_M = 5.0
#: Space one standing vehicle takes (m): SUMO's default length plus its minimum gap.
VEHICLE_SPACE_M = 7.5
#: Longest segment (m) a station is taken to stand for.
MAX_SEGMENT_M = 5000.0


@dataclass(frozen=True)
class Geometry:
    """Per-station segments and per-meter storage of a scenario.

    Attributes
    ----------
    segment_m : ndarray, shape (n,)
        Length of each station's segment (m).
    lanes : ndarray, shape (n,)
        Its lanes (the station's loops).
    storage_veh : ndarray, shape (m,)
        Vehicles each meter's queue edges hold at a standstill.
    """

    segment_m: np.ndarray
    lanes: np.ndarray
    storage_veh: np.ndarray

    @property
    def vehicles_per_pct(self) -> np.ndarray:
        """κ (veh per % of occupancy) of each station's segment, shape (n,)."""
        return self.lanes * self.segment_m / (100.0 * VEHICLE_LENGTH_M)


def scenario_geometry(scenario: Scenario) -> Geometry:
    """Measure the stations' segments and the meters' storage on the scenario's network.

    A segment runs upstream from the station's loops, through the incoming edge with the most
    lanes at each junction (the mainline), to the next station's loops, the network's edge, or
    :data:`MAX_SEGMENT_M`.

    Raises
    ------
    ScenarioError
        An unreadable network, or a loop or queue edge that is not in it.
    """
    import sumolib

    try:
        net = sumolib.net.readNet(str(scenario.sumo.net))
    except Exception as exc:  # sumolib raises bare SAX / Key / Value errors on broken files
        raise ScenarioError(
            f"SUMO network {str(scenario.sumo.net)!r} cannot be read: {exc}"
        ) from exc
    loops = read_induction_loops(scenario.sumo.additional)

    def edge_of(loop_id: str, where: str):  # noqa: ANN202 - a sumolib edge
        if loop_id not in loops:
            raise ScenarioError(f"{where}: induction loop {loop_id!r} is not declared")
        try:
            return net.getLane(loops[loop_id].lane).getEdge()
        except KeyError:
            raise ScenarioError(
                f"{where}: lane {loops[loop_id].lane!r} is not in the network"
            ) from None

    # the furthest-downstream loop position of every station on each edge
    station_at: dict[str, float] = {}
    for station in scenario.stations:
        for lid in station.loops:
            edge = edge_of(lid, f"station {station.id!r}").getID()
            station_at[edge] = max(station_at.get(edge, 0.0), loops[lid].pos_m)
    segments, lanes = [], []
    for station in scenario.stations:
        first = station.loops[0]
        edge = edge_of(first, f"station {station.id!r}")
        length = min(loops[lid].pos_m for lid in station.loops)
        seen = {edge.getID()}
        while length < MAX_SEGMENT_M:
            incoming = [e for e in edge.getIncoming() if e.getID() not in seen]
            if not incoming:
                break
            edge = max(incoming, key=lambda e: (e.getLaneNumber(), e.getLength()))
            seen.add(edge.getID())
            if edge.getID() in station_at:
                length += edge.getLength() - station_at[edge.getID()]
                break
            length += edge.getLength()
        segments.append(min(length, MAX_SEGMENT_M))
        lanes.append(len(station.loops))
    storage = []
    for meter in scenario.meters:
        total = 0.0
        for eid in meter.queue_edges:
            try:
                e = net.getEdge(eid)
            except KeyError:
                raise ScenarioError(
                    f"meter {meter.id!r}: queue edge {eid!r} is not in the network"
                ) from None
            total += sum(lane.getLength() for lane in e.getLanes())
        storage.append(total / VEHICLE_SPACE_M)
    return Geometry(np.array(segments), np.array(lanes, dtype=float), np.array(storage))
