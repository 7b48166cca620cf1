"""The district split: a network's meters and stations in K contiguous districts, with boundaries.

A district is what one district coordinator plans: its own stations and meters. Its *boundary*
is what of its neighbours enters its model: the stations and meters of other districts within
``distance`` hops of one of its stations, counted along the station graph's arcs taken either
way at every hop (a path may turn at a merge or a diverge), and the meters attached to those
stations. That holds every station the network-local SINDYc library of ``distance`` hops reads
(:meth:`Topology.neighbourhood`: within that many directed hops, downstream or upstream) and,
what the cooperative scheme needs, every station read by a station that reads the district at
half that distance: downstream two hops to a merge and upstream two on the road joining there
is four hops either way, but on no directed path. A district's model then reads its own
stations, its own meters and its boundary, nothing else; the boundary's trajectories over the
horizon come from the neighbours that own them (:mod:`rampnet.coordinator.districts.scheme`).

How the split is made (:func:`split_districts`), from each freeway's stations in driving order
(``chains``, upstream first; every station on exactly one) and the station each meter reads:

* ``K`` at least the number of freeways with meters: every such freeway gets at least one
  district, the rest in proportion to its meters (largest remainder), and each freeway is cut
  into that many runs of consecutive meters, as equal as the counts allow. A cut falls just
  upstream of a run's first meter station: a station belongs to the run of the nearest meter
  station at or upstream of it (the first run for those upstream of every meter), so each
  district is one contiguous stretch of one freeway.
* ``K`` below it: whole freeways are grouped, each district grown from the first freeway left
  (in the order given) by adding the freeways joined to it in the station graph (an
  interchange's connector) until it holds its share of the meters left (meters left / districts
  left), keeping one freeway for each district still to come.
* Freeways without a meter join the district of their nearest station (fewest hops either way;
  ties to the lower district).

Every meter and every station ends in exactly one district; the boundary relation is symmetric
(if district a's boundary holds a station of district b, b's holds one of a's), since hops count
either way.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from rampnet.common.checks import config_integer
from rampnet.common.errors import ConfigError
from rampnet.coordinator.identification.topology import Topology

__all__ = ["District", "DistrictSplit", "split_districts"]


def _ids(owner: str, name: str, value: Sequence[str]) -> tuple[str, ...]:
    ids = tuple(value)
    if any(not isinstance(i, str) or not i for i in ids):
        raise ConfigError(f"{owner}: {name} must be non-empty strings, got {list(ids)}")
    if len(set(ids)) != len(ids):
        raise ConfigError(f"{owner}: {name} lists an id twice: {list(ids)}")
    return ids


@dataclass(frozen=True)
class District:
    """One district: its own stations and meters, its boundary and its neighbours.

    Attributes
    ----------
    id : str
        ``D1``, ``D2`` … (upstream first along the first freeway).
    station_ids, meter_ids : tuple of str
        Its own, in the network's order.
    boundary_station_ids, boundary_meter_ids : tuple of str
        Other districts' stations and meters whose states (rates) enter its model, in the
        network's order.
    neighbours : tuple of str
        The districts that own its boundary or have some of its stations and meters on theirs
        (the relation is symmetric), in district order.

    Raises
    ------
    ConfigError
        No meter, an id twice, or a boundary id that is also its own.
    """

    id: str
    station_ids: tuple[str, ...]
    meter_ids: tuple[str, ...]
    boundary_station_ids: tuple[str, ...] = ()
    boundary_meter_ids: tuple[str, ...] = ()
    neighbours: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        owner = f"district {self.id!r}"
        if not isinstance(self.id, str) or not self.id:
            raise ConfigError(f"a district needs a non-empty id, got {self.id!r}")
        for name in ("station_ids", "meter_ids", "boundary_station_ids", "boundary_meter_ids",
                     "neighbours"):  # fmt: skip
            object.__setattr__(self, name, _ids(owner, name, getattr(self, name)))
        if not self.meter_ids:
            raise ConfigError(f"{owner} has no meter")
        if not self.station_ids:
            raise ConfigError(f"{owner} has no station")
        for own, edge in (("station_ids", "boundary_station_ids"),
                          ("meter_ids", "boundary_meter_ids")):  # fmt: skip
            both = sorted(set(getattr(self, own)) & set(getattr(self, edge)))
            if both:
                raise ConfigError(f"{owner}: {both} are both its own and on its boundary")
        if self.id in self.neighbours:
            raise ConfigError(f"{owner} lists itself as a neighbour")


@dataclass(frozen=True)
class DistrictSplit:
    """A network split into districts.

    Parameters
    ----------
    station_ids, meter_ids : tuple of str
        The network's, in its order.
    districts : tuple of District
    distance : int
        The station hops the boundaries were drawn with.

    Raises
    ------
    ConfigError
        A station or meter in no district or in two, an unknown id, a boundary id owned by no
        neighbour listed, or neighbours that do not name each other.
    """

    station_ids: tuple[str, ...]
    meter_ids: tuple[str, ...]
    districts: tuple[District, ...]
    distance: int = 2

    def __post_init__(self) -> None:
        owner = "district split"
        object.__setattr__(self, "station_ids", _ids(owner, "station_ids", self.station_ids))
        object.__setattr__(self, "meter_ids", _ids(owner, "meter_ids", self.meter_ids))
        object.__setattr__(self, "districts", tuple(self.districts))
        distance = config_integer(owner, "distance", self.distance, low=0)
        object.__setattr__(self, "distance", distance)
        if not self.districts:
            raise ConfigError("a district split needs at least one district")
        _ids(owner, "district ids", [d.id for d in self.districts])
        for kind, ids, own in (("station", self.station_ids, "station_ids"),
                               ("meter", self.meter_ids, "meter_ids")):  # fmt: skip
            seen: dict[str, str] = {}
            for d in self.districts:
                for i in getattr(d, own):
                    if i not in ids:
                        raise ConfigError(f"district {d.id!r}: unknown {kind} {i!r}")
                    if i in seen:
                        raise ConfigError(f"{kind} {i!r} is in districts {seen[i]!r} and {d.id!r}")
                    seen[i] = d.id
            missing = [i for i in ids if i not in seen]
            if missing:
                raise ConfigError(f"{kind}(s) {missing} are in no district")
        by_id = {d.id: d for d in self.districts}
        for d in self.districts:
            owners = {self.station_owner(s) for s in d.boundary_station_ids}
            owners |= {self.meter_owner(m) for m in d.boundary_meter_ids}
            if not owners <= set(d.neighbours):
                raise ConfigError(
                    f"district {d.id!r}: its boundary is owned by {sorted(owners)}, its "
                    f"neighbours are {list(d.neighbours)}"
                )
            for other in d.neighbours:
                if d.id not in by_id[other].neighbours:
                    raise ConfigError(
                        f"district {d.id!r} names {other!r} a neighbour, but not {other!r} it"
                    )

    @property
    def k(self) -> int:
        """Number of districts."""
        return len(self.districts)

    def district(self, district_id: str) -> District:
        """The district named ``district_id``."""
        for d in self.districts:
            if d.id == district_id:
                return d
        raise ConfigError(
            f"no district {district_id!r} (districts: {[d.id for d in self.districts]})"
        )

    def station_owner(self, station_id: str) -> str:
        """The id of the district that owns station ``station_id``."""
        for d in self.districts:
            if station_id in d.station_ids:
                return d.id
        raise ConfigError(f"station {station_id!r} is in no district")

    def meter_owner(self, meter_id: str) -> str:
        """The id of the district that owns meter ``meter_id``."""
        for d in self.districts:
            if meter_id in d.meter_ids:
                return d.id
        raise ConfigError(f"meter {meter_id!r} is in no district")

    def exported(self, district_id: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """The stations and meters of ``district_id`` on some neighbour's boundary (what its
        boundary message carries), in the network's order."""
        own = self.district(district_id)
        wanted_s = {s for d in self.districts for s in d.boundary_station_ids}
        wanted_m = {m for d in self.districts for m in d.boundary_meter_ids}
        return (
            tuple(s for s in own.station_ids if s in wanted_s),
            tuple(m for m in own.meter_ids if m in wanted_m),
        )

    def to_dict(self) -> dict[str, object]:
        """JSON-ready: the distance and per district its ids."""
        return {
            "distance": self.distance,
            "districts": [
                {
                    "id": d.id,
                    "stations": list(d.station_ids),
                    "meters": list(d.meter_ids),
                    "boundary_stations": list(d.boundary_station_ids),
                    "boundary_meters": list(d.boundary_meter_ids),
                    "neighbours": list(d.neighbours),
                }
                for d in self.districts
            ],
        }


def _even_runs(count: int, parts: int) -> list[int]:
    """Sizes of ``parts`` runs of ``count`` items, as equal as possible (larger ones first)."""
    base, extra = divmod(count, parts)
    return [base + (1 if i < extra else 0) for i in range(parts)]


def _apportion(counts: Sequence[int], k: int) -> list[int]:
    """Districts per freeway: >= 1 and <= its meters each, summing to ``k``, otherwise in
    proportion to the meters (largest remainder; ties to the earlier freeway)."""
    total = sum(counts)
    spare = k - len(counts)
    quota = [spare * c / total for c in counts]
    parts = [1 + min(int(q), c - 1) for q, c in zip(quota, counts, strict=True)]
    while sum(parts) < k:
        room = [i for i, c in enumerate(counts) if parts[i] < c]
        # the largest shortfall against the proportional share first
        best = max(room, key=lambda i: (k * counts[i] / total - parts[i], -i))
        parts[best] += 1
    return parts


def _either_way(topology: Topology, distance: int) -> tuple[np.ndarray, np.ndarray]:
    """Stations (n, n) and meters (n, m) within ``distance`` hops of each station, every hop
    along a station-graph arc taken either way; a meter is near where a station it is attached
    to is."""
    hops = topology.hops()
    adjacent = (hops == 1) | (hops.T == 1)
    near = np.eye(len(topology.station_ids), dtype=bool)
    for _ in range(distance):
        near = near | ((near.astype(np.int32) @ adjacent.astype(np.int32)) > 0)
    index = {s: i for i, s in enumerate(topology.station_ids)}
    near_meters = np.zeros((len(topology.station_ids), len(topology.meter_ids)), dtype=bool)
    for col, mid in enumerate(topology.meter_ids):
        near_meters[:, col] = near[:, [index[s] for s in topology.meter_stations[mid]]].any(axis=1)
    return near, near_meters


def split_districts(
    chains: Sequence[Sequence[str]],
    meter_stations: Mapping[str, str],
    topology: Topology,
    k: int,
    *,
    distance: int = 2,
) -> DistrictSplit:
    """Split a network into ``k`` districts (see the module docstring).

    Parameters
    ----------
    chains : sequence of sequence of str
        Each freeway's station ids in driving order, upstream first; every station of
        ``topology`` on exactly one.
    meter_stations : mapping of str to str
        Each meter's station (the one its local law reads), for every meter of ``topology``.
    topology : Topology
        The station graph and meter attachment (for contiguity and the boundaries).
    k : int
        Number of districts, 1 <= k <= number of meters.
    distance : int
        Hops of the boundaries (>= 0), each arc either way (module docstring): at least the
        model's local library's neighbourhood, twice it for the cooperative scheme.

    Returns
    -------
    DistrictSplit

    Raises
    ------
    ConfigError
        ``k`` < 1 or above the number of meters, a negative distance, a station on no chain or
        on two, or a meter whose station is unknown.
    """
    stations, meters = topology.station_ids, topology.meter_ids
    k = config_integer("district split", "k (districts)", k, low=1)
    distance = config_integer("district split", "distance (hops)", distance, low=0)
    if k > len(meters):
        raise ConfigError(
            f"district split: {k} districts but only {len(meters)} meters (every district "
            f"needs a meter of its own)"
        )
    chains = [tuple(c) for c in chains if len(c)]
    on_chain: dict[str, int] = {}
    for c, chain in enumerate(chains):
        for s in chain:
            if s not in stations:
                raise ConfigError(f"district split: chain {c} has unknown station {s!r}")
            if s in on_chain:
                raise ConfigError(
                    f"district split: station {s!r} is on chains {on_chain[s]} and {c}"
                )
            on_chain[s] = c
    missing = [s for s in stations if s not in on_chain]
    if missing:
        raise ConfigError(f"district split: station(s) {missing} are on no chain")
    for mid in meters:
        if meter_stations.get(mid) not in on_chain:
            raise ConfigError(
                f"district split: meter {mid!r} reads unknown station {meter_stations.get(mid)!r}"
            )
    # meters per chain, in driving order (ties in the network's meter order)
    position = {s: (on_chain[s], i) for c in chains for i, s in enumerate(c)}
    chain_meters: list[list[str]] = [[] for _ in chains]
    for mid in sorted(meters, key=lambda m: (position[meter_stations[m]], meters.index(m))):
        chain_meters[position[meter_stations[mid]][0]].append(mid)
    metered = [c for c, ms in enumerate(chain_meters) if ms]
    hops = topology.hops()
    index = {s: i for i, s in enumerate(stations)}
    groups: list[tuple[list[str], list[str]]] = []  # (stations, meters) per district
    if k >= len(metered):
        parts = _apportion([len(chain_meters[c]) for c in metered], k)
        for c, p in zip(metered, parts, strict=True):
            runs = _even_runs(len(chain_meters[c]), p)
            start_of: dict[str, int] = {}  # first meter station of each run -> run
            run_meters: list[list[str]] = []
            at = 0
            for r, size in enumerate(runs):
                ms = chain_meters[c][at : at + size]
                at += size
                run_meters.append(ms)
                start_of.setdefault(meter_stations[ms[0]], r)
            run_stations: list[list[str]] = [[] for _ in runs]
            current = 0
            for s in chains[c]:
                current = max(current, start_of.get(s, current))
                run_stations[current].append(s)
            groups += list(zip(run_stations, run_meters, strict=True))
    else:
        linked = np.isfinite(hops) & (hops == 1)
        link = {
            (position[a][0], position[b][0])
            for a in stations
            for b in stations
            if linked[index[a], index[b]] or linked[index[b], index[a]]
        }
        left = list(metered)
        for g in range(k):
            remaining = sum(len(chain_meters[c]) for c in left)
            share = remaining / (k - g)
            mine = [left.pop(0)]
            size = len(chain_meters[mine[0]])
            frontier = deque(mine)
            while size < share and len(left) > k - g - 1 and frontier:
                here = frontier[0]
                nxt = [c for c in left if (here, c) in link or (c, here) in link]
                if not nxt:
                    frontier.popleft()
                    continue
                c = nxt[0]
                left.remove(c)
                mine.append(c)
                frontier.append(c)
                size += len(chain_meters[c])
            if g == k - 1:
                mine += left
                left = []
            groups.append(
                ([s for c in mine for s in chains[c]], [m for c in mine for m in chain_meters[c]])
            )
    # freeways without meters: to the district of their nearest station
    owner = {s: g for g, (ss, _) in enumerate(groups) for s in ss}
    for c, chain in enumerate(chains):
        if chain_meters[c]:
            continue
        for s in chain:
            best = min(
                ((min(hops[index[s], index[t]], hops[index[t], index[s]]), g)
                 for t, g in owner.items()),
                default=(np.inf, 0),
            )  # fmt: skip
            groups[best[1]][0].append(s)
        for s in chain:
            owner[s] = next(g for g, (ss, _) in enumerate(groups) if s in ss)
    near_stations, near_meters = _either_way(topology, distance)
    meter_index = {m: i for i, m in enumerate(meters)}
    names = [f"D{g + 1}" for g in range(len(groups))]
    station_of = {s: names[g] for g, (ss, _) in enumerate(groups) for s in ss}
    meter_of = {m: names[g] for g, (_, ms) in enumerate(groups) for m in ms}
    boundaries = []
    for ss, ms in groups:
        rows = [index[s] for s in ss]
        near_s = np.asarray(near_stations[rows].any(axis=0), dtype=bool)
        near_m = np.asarray(near_meters[rows].any(axis=0), dtype=bool)
        b_s = tuple(s for s in stations if near_s[index[s]] and s not in ss)
        b_m = tuple(m for m in meters if near_m[meter_index[m]] and m not in ms)
        boundaries.append((b_s, b_m))
    near: list[set[str]] = [set() for _ in groups]
    for g, (b_s, b_m) in enumerate(boundaries):
        for other in {station_of[s] for s in b_s} | {meter_of[m] for m in b_m}:
            near[g].add(other)
            near[names.index(other)].add(names[g])
    districts = [
        District(
            id=names[g],
            station_ids=tuple(s for s in stations if s in set(ss)),
            meter_ids=tuple(m for m in meters if m in set(ms)),
            boundary_station_ids=boundaries[g][0],
            boundary_meter_ids=boundaries[g][1],
            neighbours=tuple(n for n in names if n in near[g]),
        )
        for g, (ss, ms) in enumerate(groups)
    ]
    return DistrictSplit(stations, meters, tuple(districts), distance)
