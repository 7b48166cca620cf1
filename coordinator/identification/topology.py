"""Which stations and meters are near each other along the network: for the local library.

Distance is counted in *station hops* along the directed road graph. Two graphs define it:

* the station graph: an arc a -> b when b is a first station reached driving downstream from a
  (no other station in between; a diverge gives several, a merge several predecessors);
* meter attachment: a meter is attached to the first station(s) reached downstream of its ramp.

Station j is within distance k of station i when j is reachable from i in at most k arcs, or i
from j (upstream and downstream neighbours, k = 1 the next station either way). The meters in
station i's neighbourhood are those attached to a station in it. k = 0 leaves each station with
itself and the meters feeding it. Hops rather than metres: the local law already pairs each
meter with its station, and hop counts do not depend on how far apart the detectors are.

A :class:`Topology` comes from a scenario's SUMO network (:func:`topology_from_scenario`, via
sumolib) or directly from adjacency lists (:meth:`Topology.from_adjacency`,
:meth:`Topology.chain`), for synthetic data and scenarios without a network.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rampnet.common.checks import config_integer
from rampnet.common.errors import ConfigError

if TYPE_CHECKING:
    from rampnet.common.scenario import Scenario

__all__ = ["Neighbourhood", "Topology", "topology_from_scenario"]


@dataclass(frozen=True, eq=False)
class Neighbourhood:
    """Per-station masks of the stations and meters a station's derivative may use.

    Attributes
    ----------
    station_ids : tuple of str, shape (n,)
    meter_ids : tuple of str, shape (m,)
    stations : ndarray of bool, shape (n, n)
        ``stations[i, j]``: station j is in station i's neighbourhood (diagonal always True).
    meters : ndarray of bool, shape (n, m)
        ``meters[i, l]``: meter l is in station i's neighbourhood.
    distance : int
        The hop distance used.
    """

    station_ids: tuple[str, ...]
    meter_ids: tuple[str, ...]
    stations: np.ndarray
    meters: np.ndarray
    distance: int

    def variables(self, i: int) -> np.ndarray:
        """Indices into z = [x (n), u (m)] that station i may use, sorted; shape (<= n + m,)."""
        n = len(self.station_ids)
        return np.concatenate(
            [np.flatnonzero(self.stations[i]), n + np.flatnonzero(self.meters[i])]
        )


@dataclass(frozen=True)
class Topology:
    """Stations, meters and their downstream order.

    Parameters
    ----------
    station_ids : tuple of str
    meter_ids : tuple of str
    downstream : mapping of station id to tuple of station ids
        The first station(s) downstream of each station (missing: none).
    meter_stations : mapping of meter id to tuple of station ids
        The first station(s) downstream of each meter's ramp (each meter needs at least one).

    Raises
    ------
    ConfigError
        On an unknown id, a duplicate id, or a meter attached to no station.
    """

    station_ids: tuple[str, ...]
    meter_ids: tuple[str, ...]
    downstream: Mapping[str, tuple[str, ...]]
    meter_stations: Mapping[str, tuple[str, ...]]

    def __post_init__(self) -> None:
        stations = tuple(self.station_ids)
        meters = tuple(self.meter_ids)
        for kind, ids in (("station", stations), ("meter", meters)):
            if len(set(ids)) != len(ids):
                raise ConfigError(f"topology: a {kind} id is listed twice in {list(ids)}")
        known = set(stations)
        down = {}
        for sid, nxt in dict(self.downstream).items():
            if sid not in known:
                raise ConfigError(f"topology: downstream given for unknown station {sid!r}")
            nxt = tuple(nxt)
            for other in nxt:
                if other not in known:
                    raise ConfigError(
                        f"topology: station {sid!r} lists unknown downstream station {other!r}"
                    )
            down[sid] = tuple(o for o in dict.fromkeys(nxt) if o != sid)
        attach = {}
        for mid in meters:
            targets = tuple(dict(self.meter_stations).get(mid, ()))
            if not targets:
                raise ConfigError(f"topology: meter {mid!r} is attached to no station")
            for other in targets:
                if other not in known:
                    raise ConfigError(f"topology: meter {mid!r} feeds unknown station {other!r}")
            attach[mid] = tuple(dict.fromkeys(targets))
        unknown_meters = set(dict(self.meter_stations)) - set(meters)
        if unknown_meters:
            raise ConfigError(
                f"topology: attachment given for unknown meter(s) {sorted(unknown_meters)}"
            )
        object.__setattr__(self, "station_ids", stations)
        object.__setattr__(self, "meter_ids", meters)
        object.__setattr__(self, "downstream", down)
        object.__setattr__(self, "meter_stations", attach)

    @classmethod
    def from_adjacency(
        cls,
        station_ids: Sequence[str],
        meter_ids: Sequence[str],
        downstream: Mapping[str, Iterable[str]],
        meter_stations: Mapping[str, Iterable[str] | str],
    ) -> Topology:
        """Build from adjacency lists (a meter may map to a single station id)."""
        attach = {k: (v,) if isinstance(v, str) else tuple(v) for k, v in meter_stations.items()}
        return cls(
            tuple(station_ids),
            tuple(meter_ids),
            {k: tuple(v) for k, v in downstream.items()},
            attach,
        )

    @classmethod
    def chain(cls, station_ids: Sequence[str], meter_ids: Sequence[str] | None = None) -> Topology:
        """A single corridor: station i feeds station i+1; meter i feeds station i.

        ``meter_ids`` defaults to one meter per station, named like the stations with
        ``S`` replaced by ``M``; if given, it must not be longer than ``station_ids``.
        """
        stations = tuple(station_ids)
        meters = (
            tuple(meter_ids)
            if meter_ids is not None
            else tuple("M" + s[1:] if s.startswith("S") else f"M_{s}" for s in stations)
        )
        if len(meters) > len(stations):
            raise ConfigError("chain topology: more meters than stations")
        down = {a: (b,) for a, b in zip(stations, stations[1:], strict=False)}
        return cls(stations, meters, down, {mid: (stations[i],) for i, mid in enumerate(meters)})

    def hops(self) -> np.ndarray:
        """Directed hop distances between stations.

        Returns
        -------
        ndarray of float, shape (n, n)
            ``d[i, j]``: fewest station-graph arcs from station i down to station j (0 on the
            diagonal, inf when unreachable).
        """
        n = len(self.station_ids)
        index = {s: i for i, s in enumerate(self.station_ids)}
        succ = [[index[o] for o in self.downstream.get(s, ())] for s in self.station_ids]
        dist = np.full((n, n), np.inf)
        for i in range(n):
            dist[i, i] = 0.0
            queue = deque([i])
            while queue:
                a = queue.popleft()
                for b in succ[a]:
                    if dist[i, b] == np.inf:
                        dist[i, b] = dist[i, a] + 1
                        queue.append(b)
        return dist

    def neighbourhood(
        self,
        distance: int,
        station_ids: Sequence[str] | None = None,
        meter_ids: Sequence[str] | None = None,
    ) -> Neighbourhood:
        """Stations and meters within ``distance`` hops of each station.

        Parameters
        ----------
        distance : int
            Hops (>= 0), upstream or downstream.
        station_ids, meter_ids : sequence of str, optional
            Order (and subset) of the masks; default: the topology's own. Every id must be in
            the topology.

        Returns
        -------
        Neighbourhood

        Raises
        ------
        ConfigError
            On a negative distance or an id the topology does not know.
        """
        distance = config_integer("neighbourhood", "distance (hops)", distance, low=0)
        stations = tuple(station_ids) if station_ids is not None else self.station_ids
        meters = tuple(meter_ids) if meter_ids is not None else self.meter_ids
        for kind, ids, known in (
            ("station", stations, self.station_ids),
            ("meter", meters, self.meter_ids),
        ):
            missing = [s for s in ids if s not in known]
            if missing:
                raise ConfigError(f"topology has no {kind}(s) {missing} (it has {list(known)})")
        hops = self.hops()
        near = (hops <= distance) | (hops.T <= distance)
        order = [self.station_ids.index(s) for s in stations]
        near_stations = near[np.ix_(order, order)]
        index = {s: i for i, s in enumerate(self.station_ids)}
        near_meters = np.zeros((len(stations), len(meters)), dtype=bool)
        for col, mid in enumerate(meters):
            fed = [index[s] for s in self.meter_stations[mid]]
            near_meters[:, col] = near[np.ix_(order, fed)].any(axis=1)
        return Neighbourhood(stations, meters, near_stations, near_meters, int(distance))


def topology_from_scenario(scenario: Scenario) -> Topology:
    """The station graph and meter attachment of a scenario's SUMO network.

    Stations sit at their loops' lanes and positions; a meter at the end of its stop-line
    lanes. From each, a breadth-first search along outgoing edges stops at the first station
    on every branch (the nearest one further along the same edge, else the nearest on an edge
    reached).

    Parameters
    ----------
    scenario : rampnet.common.scenario.Scenario

    Returns
    -------
    Topology

    Raises
    ------
    ConfigError
        If the network cannot be read, a loop or lane is unknown, or a meter reaches no
        station.
    """
    import sumolib

    from rampnet.networks.check import read_induction_loops

    try:
        net = sumolib.net.readNet(str(scenario.sumo.net))
    except Exception as exc:  # sumolib raises bare SAX / Key / Value errors on broken files
        raise ConfigError(f"SUMO network {str(scenario.sumo.net)!r} cannot be read: {exc}") from exc
    loops = read_induction_loops(scenario.sumo.additional)

    def lane_edge(lane_id: str, where: str) -> str:
        try:
            return net.getLane(lane_id).getEdge().getID()
        except KeyError:
            raise ConfigError(f"{where}: lane {lane_id!r} is not in the network") from None

    # station positions: edge -> list of (pos, station id)
    on_edge: dict[str, list[tuple[float, str]]] = {}
    station_at: dict[str, list[tuple[str, float]]] = {}
    for station in scenario.stations:
        places: dict[str, float] = {}
        for lid in station.loops:
            if lid not in loops:
                raise ConfigError(f"station {station.id!r}: loop {lid!r} is not declared")
            edge = lane_edge(loops[lid].lane, f"station {station.id!r}")
            places[edge] = max(places.get(edge, -np.inf), loops[lid].pos_m)
        station_at[station.id] = list(places.items())
        for edge, pos in places.items():
            on_edge.setdefault(edge, []).append((pos, station.id))

    def first_stations(edge_id: str, pos: float, exclude: str | None) -> tuple[str, ...]:
        found: list[str] = []
        ahead = sorted(p for p in on_edge.get(edge_id, []) if p[0] > pos and p[1] != exclude)
        if ahead:
            return (ahead[0][1],)
        seen = {edge_id}
        queue = deque(e.getID() for e in net.getEdge(edge_id).getOutgoing())
        while queue:
            eid = queue.popleft()
            if eid in seen:
                continue
            seen.add(eid)
            here = sorted(p for p in on_edge.get(eid, []) if p[1] != exclude)
            if here:
                found.append(here[0][1])
                continue
            queue.extend(e.getID() for e in net.getEdge(eid).getOutgoing())
        return tuple(dict.fromkeys(found))

    downstream = {}
    for sid, at in station_at.items():
        nxt: list[str] = []
        for edge, pos in at:
            nxt.extend(first_stations(edge, pos, sid))
        downstream[sid] = tuple(dict.fromkeys(nxt))
    attach = {}
    for meter in scenario.meters:
        fed: list[str] = []
        for lane in meter.lanes:
            fed.extend(first_stations(lane_edge(lane, f"meter {meter.id!r}"), -np.inf, None))
        if not fed:
            raise ConfigError(
                f"meter {meter.id!r}: no station is reachable downstream of its "
                f"lanes {list(meter.lanes)}"
            )
        attach[meter.id] = tuple(dict.fromkeys(fed))
    return Topology(scenario.station_ids, scenario.meter_ids, downstream, attach)
