"""Read a SUMO network for what a scenario file needs: lights, ramps, queues and stations.

:func:`inspect_network` lists

* every traffic light with its controlled links (incoming lane → outgoing lane, link index);
* the ramp candidates: at a node where two roads flow into one edge, the narrower one (fewer
  lanes) joining the wider; for each, the traffic light on it or upstream of it (walking up
  a chain of single predecessors), its queue edges (the metered edge and its chain of single
  predecessors) and the first loop group downstream on the wider road;
* the induction loops of the additional files, grouped by a common prefix (``S1_0``, ``S1_1``
  → ``S1``) and edge: the station candidates;
* for each metered ramp, its queue and passage loops (the scenario's ``queue_detector`` and
  ``passage_detector``): a loop at the ramp's entrance (its first single-lane queue edge that
  carries only the ramp's traffic) and one at the meter (its stop-line lane's last 10 m or the
  first 10 m past it), taken from the additional files where they have them, else proposed
  (:class:`ProposedLoop`) for the user to add.

:mod:`rampnet.networks.draft` lists it as text and turns it into a scenario TOML for the user to
edit.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rampnet.common.errors import ScenarioError
from rampnet.common.scenario import Scenario
from rampnet.common.sumocfg import read_sumo_config
from rampnet.common.sumofiles import require_sumo_file

from .check import read_induction_loops
from .geometry import VEHICLE_SPACE_M

__all__ = [
    "ControlledLink",
    "DraftSumo",
    "LoopGroup",
    "NetworkInspection",
    "ProposedLoop",
    "RampCandidate",
    "TrafficLight",
    "inspect_files",
    "inspect_network",
]

#: How far up a ramp the meter's light may be, and how far down the road its station (m).
MAX_METER_UPSTREAM_M = 1000.0
MAX_STATION_DOWNSTREAM_M = 2000.0
#: Longest chain of queue edges (m).
MAX_QUEUE_M = 3000.0
_LANE_SUFFIX = re.compile(r"[_.:-]?\d+$")
#: How near the stop line a passage loop may be (m), and where a proposed queue loop goes on
#: the ramp's entrance edge (m from its start, past the front of a vehicle inserted there).
PASSAGE_WITHIN_M = 10.0
QUEUE_LOOP_POS_M = 8.0


@dataclass(frozen=True)
class ControlledLink:
    """One link of a traffic light: ``index`` in its signal string."""

    index: int
    from_lane: str
    to_lane: str


@dataclass(frozen=True)
class TrafficLight:
    """A traffic light and its links, by link index."""

    id: str
    links: tuple[ControlledLink, ...]


@dataclass(frozen=True)
class LoopGroup:
    """Induction loops that share an id prefix and an edge: a station candidate.

    Attributes
    ----------
    id : str
        The prefix (``S1``), or ``prefix@edge`` when the prefix spans several edges.
    edge : str
    loops : tuple of str
        Loop ids in lane order.
    pos_m : float
        Mean position of the loops on their lanes (m).
    """

    id: str
    edge: str
    loops: tuple[str, ...]
    pos_m: float


@dataclass(frozen=True)
class ProposedLoop:
    """An E1 loop the network's additional files lack: ``id`` on ``lane`` at ``pos_m`` (m)."""

    id: str
    lane: str
    pos_m: float

    def xml(self, period_s: float = 120.0) -> str:
        """The loop as an additional file's ``<inductionLoop>`` element."""
        return (
            f'<inductionLoop id="{self.id}" lane="{self.lane}" pos="{self.pos_m:.2f}" '
            f'period="{period_s:g}" file="NUL"/>'
        )


@dataclass(frozen=True)
class RampCandidate:
    """A narrower road joining a wider one.

    Attributes
    ----------
    edge : str
        The joining edge.
    lanes : int
        Its lane count.
    joins : str
        The wider edge it joins.
    into : str
        The edge both flow into.
    node : str
        The node where they meet.
    tls : str or None
        The traffic light on the ramp (at ``node`` or up to :data:`MAX_METER_UPSTREAM_M`
        upstream), if any.
    meter_lanes : tuple of str
        Lanes of the ramp whose links ``tls`` switches.
    queue_edges : tuple of str
        The metered edge (``edge`` without a light) and its chain of single predecessors,
        upstream first.
    station : str or None
        The first loop group downstream of the merge on the wider road.
    queue_detector, passage_detector : str or None
        Loops of the additional files at the ramp's entrance and at its meter (metered ramps
        only).
    proposed_loops : tuple of ProposedLoop
        The queue and passage loops to add where the files lack them (metered single-lane
        ramps only).
    storage_veh : float
        Vehicles the queue edges hold at a standstill: their lanes' length over
        :data:`rampnet.networks.geometry.VEHICLE_SPACE_M` (the storage the MPC takes where a
        scenario gives no ``queue_limit_veh``).
    """

    edge: str
    lanes: int
    joins: str
    into: str
    node: str
    tls: str | None
    meter_lanes: tuple[str, ...]
    queue_edges: tuple[str, ...]
    station: str | None
    queue_detector: str | None = None
    passage_detector: str | None = None
    proposed_loops: tuple[ProposedLoop, ...] = ()
    storage_veh: float = 0.0


@dataclass(frozen=True)
class NetworkInspection:
    """What :func:`inspect_network` found."""

    net: Path
    additional: tuple[Path, ...]
    lights: tuple[TrafficLight, ...]
    ramps: tuple[RampCandidate, ...]
    loop_groups: tuple[LoopGroup, ...]
    stray_loops: tuple[str, ...]


def _read_net(path: Path) -> Any:
    import sumolib

    if not path.is_file():
        raise ScenarioError(f"SUMO network {str(path)!r} does not exist")
    require_sumo_file(path, ("network",))
    try:
        return sumolib.net.readNet(str(path), withPrograms=True)
    except Exception as exc:  # sumolib raises bare SAX / Key / Value errors on broken files
        raise ScenarioError(f"SUMO network {str(path)!r} cannot be read: {exc}") from exc


def _natural(text: str) -> list[object]:
    """Sort key that orders ``n2`` before ``n10``."""
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", text)]


def _drivable(edge: Any) -> bool:
    return any(lane.allows("passenger") for lane in edge.getLanes())


def _lights(net: Any) -> tuple[TrafficLight, ...]:
    lights = []
    for tls in sorted(net.getTrafficLights(), key=lambda t: t.getID()):
        links = sorted(
            {ControlledLink(int(i), a.getID(), b.getID()) for a, b, i in tls.getConnections()},
            key=lambda link: (link.index, link.from_lane, link.to_lane),
        )
        lights.append(TrafficLight(tls.getID(), tuple(links)))
    return tuple(lights)


def _loop_groups(net: Any, additional: tuple[Path, ...]) -> tuple[list[LoopGroup], list[str]]:
    loops = read_induction_loops(additional)
    lanes = {lane.getID(): lane for edge in net.getEdges() for lane in edge.getLanes()}
    grouped: dict[tuple[str, str], list[tuple[int, str, float]]] = {}
    stray = []
    for lid, loop in loops.items():
        lane = lanes.get(loop.lane)
        if lane is None:
            stray.append(lid)
            continue
        prefix = _LANE_SUFFIX.sub("", lid) or lid
        key = (prefix, lane.getEdge().getID())
        grouped.setdefault(key, []).append((lane.getIndex(), lid, loop.pos_m))
    edges_per_prefix: dict[str, int] = {}
    for prefix, _ in grouped:
        edges_per_prefix[prefix] = edges_per_prefix.get(prefix, 0) + 1
    groups = []
    for (prefix, edge), items in grouped.items():
        items.sort()
        name = prefix if edges_per_prefix[prefix] == 1 else f"{prefix}@{edge}"
        pos = sum(p for _, _, p in items) / len(items)
        groups.append(LoopGroup(name, edge, tuple(lid for _, lid, _ in items), pos))
    groups.sort(key=lambda g: g.id)
    return groups, sorted(stray)


def _light_on(edge: Any) -> tuple[str, tuple[str, ...]] | None:
    """The traffic light switching links out of ``edge``, with the lanes it switches."""
    found: dict[str, set[str]] = {}
    for connections in edge.getOutgoing().values():
        for c in connections:
            if c.getTLSID():
                found.setdefault(c.getTLSID(), set()).add(c.getFromLane().getID())
    if not found:
        return None
    tls = sorted(found)[0]
    return tls, tuple(sorted(found[tls]))


def _single_predecessor(edge: Any) -> Any | None:
    preds = [e for e in edge.getIncoming() if _drivable(e)]
    return preds[0] if len(preds) == 1 else None


def _meter_upstream(edge: Any) -> tuple[Any, str, tuple[str, ...]] | None:
    current, walked = edge, 0.0
    while current is not None and walked <= MAX_METER_UPSTREAM_M:
        light = _light_on(current)
        if light is not None:
            return current, *light
        current = _single_predecessor(current)
        walked += 0.0 if current is None else current.getLength()
    return None


def _queue_chain(edge: Any) -> tuple[str, ...]:
    chain, seen = [edge], {edge.getID()}
    length = edge.getLength()
    pred = _single_predecessor(edge)
    while pred is not None and pred.getID() not in seen and length < MAX_QUEUE_M:
        chain.insert(0, pred)
        seen.add(pred.getID())
        length += pred.getLength()
        pred = _single_predecessor(pred)
    return tuple(e.getID() for e in chain)


def _station_downstream(edge: Any, by_edge: dict[str, list[LoopGroup]]) -> str | None:
    current, walked, seen = edge, 0.0, set()
    while current is not None and walked <= MAX_STATION_DOWNSTREAM_M:
        if current.getID() in seen:
            return None
        seen.add(current.getID())
        groups = by_edge.get(current.getID())
        if groups:
            return min(groups, key=lambda g: g.pos_m).id
        walked += current.getLength()
        nexts = [e for e in current.getOutgoing() if _drivable(e)]
        current = max(nexts, key=lambda e: e.getLaneNumber(), default=None)
    return None


def _entrance(net: Any, queue_edges: tuple[str, ...]) -> Any | None:
    """The ramp's entrance edge: from the metered edge upstream along the queue edges, the
    first of a run of single-lane edges each leading only to the next (so that everything
    passing a loop on it goes to the meter); None if the metered edge is not single-lane."""
    chain = [net.getEdge(e) for e in queue_edges]
    if chain[-1].getLaneNumber() != 1:
        return None
    k = len(chain) - 1
    while k > 0:
        up = chain[k - 1]
        nexts = [e for e in up.getOutgoing() if _drivable(e)]
        if up.getLaneNumber() != 1 or nexts != [chain[k]]:
            break
        k -= 1
    return chain[k]


def _ramp_loops(
    net: Any,
    tls: str,
    meter_lanes: tuple[str, ...],
    queue_edges: tuple[str, ...],
    loops: dict[str, tuple[str, float]],
) -> tuple[str | None, str | None, tuple[ProposedLoop, ...]]:
    """A metered ramp's queue and passage loops found in the files, or the ones to add."""
    entrance = _entrance(net, queue_edges)
    if entrance is None or len(meter_lanes) != 1:
        return None, None, ()
    (meter_lane,) = meter_lanes
    stop = net.getLane(meter_lane)
    on_ramp = list(queue_edges[queue_edges.index(entrance.getID()) :])
    after = {c.getToLane().getID() for c in stop.getOutgoing()}
    passage_found = sorted(
        (pos, lid)
        for lid, (lane, pos) in loops.items()
        if (lane == meter_lane and pos >= stop.getLength() - PASSAGE_WITHIN_M)
        or (lane in after and pos <= PASSAGE_WITHIN_M)
    )
    edge_of = {lid: net.getLane(lane).getEdge().getID() for lid, (lane, _) in loops.items()}
    passing = {lid for _, lid in passage_found}
    queue_found = sorted(
        (on_ramp.index(edge_of[lid]), pos, lid)
        for lid, (_, pos) in loops.items()
        if edge_of[lid] in on_ramp and lid not in passing
    )
    if queue_found and passage_found:
        return queue_found[0][2], passage_found[0][1], ()
    pos = min(QUEUE_LOOP_POS_M, entrance.getLength() / 4.0)
    return (
        None,
        None,
        (
            ProposedLoop(f"{tls}_queue", entrance.getLanes()[0].getID(), round(pos, 2)),
            ProposedLoop(f"{tls}_passage", meter_lane, round(max(stop.getLength() - 1.0, 0.0), 2)),
        ),
    )


def _ramps(
    net: Any, groups: list[LoopGroup], loops: dict[str, tuple[str, float]]
) -> tuple[RampCandidate, ...]:
    by_edge: dict[str, list[LoopGroup]] = {}
    for group in groups:
        by_edge.setdefault(group.edge, []).append(group)
    ramps = []
    for node in sorted(net.getNodes(), key=lambda n: _natural(n.getID())):
        incoming = [e for e in node.getIncoming() if _drivable(e)]
        for out in sorted({o for e in incoming for o in e.getOutgoing()}, key=lambda e: e.getID()):
            feeding = [e for e in incoming if out in e.getOutgoing()]
            if len(feeding) < 2:
                continue
            widest = max(feeding, key=lambda e: (e.getLaneNumber(), e.getSpeed()))
            for edge in sorted(feeding, key=lambda e: e.getID()):
                if edge.getLaneNumber() >= widest.getLaneNumber():
                    continue
                meter = _meter_upstream(edge)
                metered_edge, tls, lanes = meter if meter is not None else (edge, None, ())
                queue_edges = _queue_chain(metered_edge)
                found = (
                    _ramp_loops(net, tls, lanes, queue_edges, loops)
                    if tls is not None
                    else (None, None, ())
                )
                ramps.append(
                    RampCandidate(
                        edge=edge.getID(),
                        lanes=edge.getLaneNumber(),
                        joins=widest.getID(),
                        into=out.getID(),
                        node=node.getID(),
                        tls=tls,
                        meter_lanes=lanes,
                        queue_edges=queue_edges,
                        station=_station_downstream(out, by_edge),
                        queue_detector=found[0],
                        passage_detector=found[1],
                        proposed_loops=found[2],
                        storage_veh=sum(
                            lane.getLength()
                            for e in queue_edges
                            for lane in net.getEdge(e).getLanes()
                        )
                        / VEHICLE_SPACE_M,
                    )
                )
    return tuple(ramps)


def inspect_network(net_file: Path, additional: tuple[Path, ...] = ()) -> NetworkInspection:
    """Traffic lights, ramp candidates and loop groups of a SUMO network.

    Parameters
    ----------
    net_file : Path
    additional : tuple of Path
        Additional files whose induction loops are grouped into station candidates.

    Raises
    ------
    ScenarioError
        If the network or an additional file cannot be read.
    """
    net = _read_net(Path(net_file))
    groups, stray = _loop_groups(net, tuple(additional))
    lanes = {lane.getID() for edge in net.getEdges() for lane in edge.getLanes()}
    loops = {
        lid: (loop.lane, loop.pos_m)
        for lid, loop in read_induction_loops(tuple(additional)).items()
        if loop.lane in lanes
    }
    ramps = _ramps(net, groups, loops)
    # a ramp's queue and passage loops are no station
    ramp_loops = {lid for r in ramps for lid in (r.queue_detector, r.passage_detector) if lid}
    groups = [g for g in groups if not set(g.loops) <= ramp_loops]
    return NetworkInspection(
        net=Path(net_file),
        additional=tuple(additional),
        lights=_lights(net),
        ramps=ramps,
        loop_groups=tuple(groups),
        stray_loops=tuple(stray),
    )


@dataclass(frozen=True)
class DraftSumo:
    """Where inspected files came from: the folder a draft scenario is written for, and the
    ``[sumo]`` table (paths relative to it) that points the draft at them."""

    base: Path
    sumo: dict[str, object]


def inspect_files(
    target: Path, additional: tuple[Path, ...] = (), scenario: Scenario | None = None
) -> tuple[NetworkInspection, DraftSumo]:
    """Inspect a SUMO configuration (its network and additional files), a scenario or a network.

    Parameters
    ----------
    target : Path
        A SUMO configuration, a network file, or (with ``scenario``) the scenario file. Which of
        the first two it is comes from its root element (``<configuration>`` or
        ``<sumoConfiguration>``, ``<net>``), whatever its name (``X.sumo.cfg``).
    additional : tuple of Path
        More additional files to read loops from.
    scenario : Scenario, optional
        A loaded scenario whose SUMO files to inspect.

    Raises
    ------
    ScenarioError
        If ``target`` (without ``scenario``) is neither a network nor a configuration (naming
        what it is: ``'X.rou.xml' is a SUMO routes file (<routes>), not a network or a
        configuration``), or a file cannot be read.
    """
    target = Path(target).resolve()
    base = target.parent

    def rel(paths: tuple[Path, ...]) -> list[str]:
        return [os.path.relpath(p, base) for p in paths]

    extra = tuple(Path(p).resolve() for p in additional)
    for path in extra:
        require_sumo_file(path, ("additional", None), where="--additional: ")
    if scenario is not None:
        files = scenario.sumo
        sumo: dict[str, object] = (
            {"config": os.path.relpath(files.config, base)}
            if files.config is not None
            else {"net": os.path.relpath(files.net, base), "routes": rel(files.routes)}
        )
        config_add = set(read_sumo_config(files.config).additional) if files.config else set()
        own = tuple(p for p in files.additional if p not in config_add)
        sumo["additional"] = rel(own + extra)
        return inspect_network(files.net, files.additional + extra), DraftSumo(base, sumo)
    kind = require_sumo_file(target, ("network", "configuration")).kind
    if kind == "configuration":
        config = read_sumo_config(target)
        if config.net is None:
            raise ScenarioError(f"SUMO configuration {str(target)!r} names no net-file")
        sumo = {"config": target.name, "additional": rel(extra)}
        return inspect_network(config.net, config.additional + extra), DraftSumo(base, sumo)
    sumo = {"net": target.name, "routes": ["EDIT-ME.rou.xml"], "additional": rel(extra)}
    return inspect_network(target, extra), DraftSumo(base, sumo)
