"""Lay out one straight freeway: mainline edges, on-/off-ramps, lane changes, connector ends.

A freeway is described by its entry lane count and a list of features at distances from its
entry. :func:`lay_out` turns it into nodes, edges and explicit lane connections in a
:class:`~rampnet.networks.plain.NetBuilder` and returns the ids a scenario needs.

Conventions (SUMO drives on the right; lane 0 is the rightmost lane):

- An on-ramp at ``pos_m`` is a single-lane ramp ``<prefix>_in`` (queue storage, ``storage_m``
  long) -> ``<prefix>_meter`` (stop-line approach) -> signal node ``<tls>`` -> ``<prefix>_merge`` ->
  merge node on the mainline, followed by a ``ACCEL_LANE_M`` long acceleration lane (an extra
  lane 0 with no continuation, so ramp vehicles must merge before its end). With
  ``tls_at_merge`` the signal is the merge node itself and ``<prefix>_meter`` ends there.
  Unmetered ramps have the same edges with a priority node instead of the signal.
- The ramp's detector station (one E1 loop per mainline lane, ids ``<loop_prefix>_<lane>``)
  is ``STATION_OFFSET_M`` downstream of the merge, past the acceleration lane.
- A :class:`Detector` is a station of its own (one loop per mainline lane) anywhere on the
  mainline, e.g. at a bottleneck; it adds no node.
- An off-ramp is a single-lane edge leaving from mainline lane 0.
- Lanes are aligned on the median side: lanes added appear on the right, lanes dropped are
  the rightmost ones (see :meth:`NetBuilder.connect_straight`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rampnet.common.errors import NetworkBuildError

from .model import Edge, Loop, Node
from .plain import NetBuilder

#: Mainline speed limit (m/s), as in the study.
MAINLINE_SPEED_MS = 29.1
#: Ramp speed limit (m/s).
RAMP_SPEED_MS = 20.0
#: Lane width (m), SUMO's default.
LANE_WIDTH_M = 3.2
#: Acceleration-lane length (m) after each merge.
ACCEL_LANE_M = 200.0
#: Distance (m) from a merge to its detector station.
STATION_OFFSET_M = 250.0
#: Default queue-storage edge length (m) of an on-ramp.
RAMP_STORAGE_M = 400.0
#: Stop-line approach edge length (m) of an on-ramp.
RAMP_APPROACH_M = 50.0
#: Distance (m) from an on-ramp's signal to its merge.
RAMP_MERGE_M = 40.0
#: Off-ramp edge length (m).
OFF_RAMP_M = 250.0
#: ``departSpeed`` of vehicles entering on a ramp (see :class:`~rampnet.networks.model.Flow`).
RAMP_DEPART_SPEED = "avg"
#: Lateral gap (m) between the mainline and a parallel ramp.
RAMP_GAP_M = 1.0
#: Space one queued vehicle takes (m): SUMO's default length 5 m plus minGap 2.5 m.
VEHICLE_SPACE_M = 7.5
#: Share of the ramp's storage (in vehicles at ``VEHICLE_SPACE_M``) taken as its queue limit.
#: A queue behind a meter in SUMO holds about 47 vehicles on 450 m (the last ones are still
#: rolling in), so 0.6 (36 vehicles) leaves room before it reaches the ramp's entry.
QUEUE_LIMIT_SHARE = 0.6
#: Minimum distance (m) between two mainline nodes.
MIN_SPACING_M = 20.0
#: Where a ramp's queue loop sits on its storage edge (m from its start): past the front of a
#: vehicle inserted at the edge's start, so that every vehicle on the ramp passes it.
QUEUE_LOOP_POS_M = 8.0
#: How far upstream of the stop line a ramp's passage loop sits (m): under the vehicle waiting
#: at red, which it counts as it leaves.
PASSAGE_LOOP_BEFORE_STOP_M = 1.0

_MAIN_PRIORITY = 3
_RAMP_PRIORITY = 1


@dataclass(frozen=True)
class Section:
    """From ``pos_m`` (m) on, the mainline has ``lanes`` lanes and speed limit ``speed_ms`` (m/s).

    ``None`` keeps the current value.
    """

    pos_m: float
    lanes: int | None = None
    speed_ms: float | None = None


@dataclass(frozen=True)
class OnRamp:
    """A single-lane on-ramp merging at ``pos_m`` (m).

    Parameters
    ----------
    pos_m : float
        Merge position (m from the freeway's entry).
    prefix : str
        Id prefix of the ramp's edges and nodes.
    loop_prefix : str
        Id prefix of its station's loops.
    tls : str or None
        Traffic-light id of its meter; ``None`` for an unmetered ramp.
    tls_at_merge : bool
        Put the signal at the merge node (it then also controls the mainline links).
    storage_m : float
        Length (m) of its queue-storage edge ``<prefix>_in``.
    """

    pos_m: float
    prefix: str
    loop_prefix: str
    tls: str | None = None
    tls_at_merge: bool = False
    storage_m: float = RAMP_STORAGE_M


@dataclass(frozen=True)
class OffRamp:
    """A single-lane off-ramp ``edge`` leaving mainline lane 0 at ``pos_m`` (m)."""

    pos_m: float
    edge: str


@dataclass(frozen=True)
class Diverge:
    """A connector ``edge`` of ``lanes`` lanes leaves the right lanes at ``pos_m`` (m).

    The mainline keeps ``keep_lanes`` lanes (between ``n - lanes`` and ``n``); the connector
    edge itself starts at node ``node`` and is added by the caller.
    """

    pos_m: float
    node: str
    edge: str
    lanes: int
    keep_lanes: int


@dataclass(frozen=True)
class Join:
    """A connector ``edge`` of ``lanes`` lanes joins on the right at ``pos_m`` (m).

    Downstream the mainline has its lanes plus the connector's; the connector edge itself
    ends at node ``node`` and is added by the caller.
    """

    pos_m: float
    node: str
    edge: str
    lanes: int


@dataclass(frozen=True)
class Detector:
    """A station at ``pos_m`` (m): one loop per mainline lane, ids ``<loop_prefix>_<lane>``."""

    pos_m: float
    loop_prefix: str


Feature = Section | OnRamp | OffRamp | Diverge | Join | Detector


@dataclass(frozen=True)
class Freeway:
    """One straight freeway.

    Parameters
    ----------
    name : str
        Id prefix of its mainline edges (``<name>_<k>``) and nodes.
    origin : tuple of float
        Entry position (m).
    heading : float
        Direction of travel (rad, counter-clockwise from +x).
    length_m : float
        Length (m).
    lanes : int
        Lanes at the entry.
    features : tuple of Feature
        Features at distances from the entry, in any order.
    """

    name: str
    origin: tuple[float, float]
    heading: float
    length_m: float
    lanes: int
    features: tuple[Feature, ...]

    def point(self, pos_m: float, right_m: float = 0.0) -> tuple[float, float]:
        """Position ``pos_m`` (m) along the freeway, ``right_m`` (m) to its right."""
        hx, hy = math.cos(self.heading), math.sin(self.heading)
        x = self.origin[0] + pos_m * hx + right_m * hy
        y = self.origin[1] + pos_m * hy - right_m * hx
        return round(x, 2), round(y, 2)


@dataclass(frozen=True)
class RampIds:
    """SUMO ids of one laid-out on-ramp.

    Attributes
    ----------
    in_edge, meter_edge : str
        Queue-storage and stop-line approach edges (the meter's queue edges).
    tls : str or None
        Signal id (``None`` if unmetered).
    loops : tuple of Loop
        Its station's loops, lane 0 first.
    storage_m : float
        Length (m) of the ramp upstream of the stop line.
    approach_m : float
        Length (m) of the stop-line approach edge.
    """

    in_edge: str
    meter_edge: str
    tls: str | None
    loops: tuple[Loop, ...]
    storage_m: float
    approach_m: float = RAMP_APPROACH_M

    def queue_loops(self, meter_id: str) -> tuple[Loop, Loop]:
        """The meter's queue loop ``<meter>_queue`` at the ramp's entrance and its passage loop
        ``<meter>_passage`` just upstream of the stop line (what the scenario's
        ``queue_detector`` and ``passage_detector`` name)."""
        return (
            Loop(f"{meter_id}_queue", f"{self.in_edge}_0", QUEUE_LOOP_POS_M),
            Loop(
                f"{meter_id}_passage",
                self.stop_lane,
                round(self.approach_m - PASSAGE_LOOP_BEFORE_STOP_M, 2),
            ),
        )

    @property
    def stop_lane(self) -> str:
        """The lane whose link(s) the meter switches."""
        return f"{self.meter_edge}_0"

    @property
    def queue_edges(self) -> tuple[str, ...]:
        """Edges upstream of the stop line."""
        return (self.in_edge, self.meter_edge)

    @property
    def queue_limit_veh(self) -> int:
        """Queue-override limit (veh): a share of the ramp's storage."""
        return int(QUEUE_LIMIT_SHARE * self.storage_m / VEHICLE_SPACE_M)


@dataclass(frozen=True)
class FreewayIds:
    """SUMO ids of one laid-out freeway.

    Attributes
    ----------
    entry_edge, exit_edge : str
        First and last mainline edges.
    ramps : tuple of RampIds
        On-ramps in the order of their position.
    off_ramps : tuple of str
        Off-ramp edges in the order of their position.
    anchors : dict
        For each connector edge a :class:`Diverge` or :class:`Join` names: the point (m)
        where its left border meets this freeway's lanes, and this freeway's heading (rad);
        a connector drawn from its diverge anchor to its join anchor needs no lateral shift in
        either junction.
    detectors : tuple of tuple of Loop
        Each :class:`Detector`'s loops (lane 0 first), in the order of their position.
    """

    entry_edge: str
    exit_edge: str
    ramps: tuple[RampIds, ...]
    off_ramps: tuple[str, ...]
    anchors: dict[str, tuple[tuple[float, float], float]]
    detectors: tuple[tuple[Loop, ...], ...] = ()


@dataclass(frozen=True)
class _Break:
    pos: float
    node: str
    kind: str
    feature: Feature | None
    lanes_out: int
    speed_out: float


def _breaks(fw: Freeway) -> list[_Break]:
    """Mainline nodes in order, with the lane count downstream of each."""
    events: list[tuple[float, str, Feature]] = []
    for feature in fw.features:
        if isinstance(feature, Detector):
            continue  # no node: placed on the edge it falls on, after the layout
        if isinstance(feature, OnRamp):
            events.append((feature.pos_m, "merge", feature))
            events.append((feature.pos_m + ACCEL_LANE_M, "accend", feature))
        else:
            events.append((feature.pos_m, type(feature).__name__.lower(), feature))
    events.sort(key=lambda e: e[0])
    breaks = [_Break(0.0, f"{fw.name}_n0", "start", None, fw.lanes, MAINLINE_SPEED_MS)]
    lanes, speed = fw.lanes, MAINLINE_SPEED_MS
    for k, (pos, kind, feature) in enumerate(events, start=1):
        if not MIN_SPACING_M <= pos <= fw.length_m - MIN_SPACING_M:
            raise NetworkBuildError(f"freeway {fw.name}: feature at {pos} m out of range")
        if pos - breaks[-1].pos < MIN_SPACING_M:
            raise NetworkBuildError(
                f"freeway {fw.name}: features at {breaks[-1].pos} m and {pos} m too close"
            )
        node = f"{fw.name}_n{k}"
        if kind == "merge":
            lanes += 1
        elif kind == "accend":
            lanes -= 1
        elif isinstance(feature, Section):
            lanes = lanes if feature.lanes is None else feature.lanes
            speed = speed if feature.speed_ms is None else feature.speed_ms
        elif isinstance(feature, Diverge):
            if not lanes - feature.lanes <= feature.keep_lanes <= lanes:
                raise NetworkBuildError(f"freeway {fw.name}: bad diverge at {pos} m")
            lanes, node = feature.keep_lanes, feature.node
        elif isinstance(feature, Join):
            lanes, node = lanes + feature.lanes, feature.node
        if lanes < 1:
            raise NetworkBuildError(f"freeway {fw.name}: no lanes left at {pos} m")
        breaks.append(_Break(pos, node, kind, feature, lanes, speed))
    breaks.append(_Break(fw.length_m, f"{fw.name}_n{len(events) + 1}", "end", None, 0, speed))
    return breaks


def _add_on_ramp(
    net: NetBuilder, fw: Freeway, ramp: OnRamp, merge_node: str, main_lanes: int
) -> tuple[str, str, str, float]:
    """Add a ramp's nodes and edges.

    The storage edge comes in at a shallow angle; the approach and merge edges run parallel to
    the mainline, ``RAMP_GAP_M`` right of its lane 0, and the last one ends where the
    acceleration lane starts, so no junction on the ramp forces a turning-speed limit.

    Returns
    -------
    tuple
        Storage edge, stop-line approach edge, edge into the merge, and the ramp's length (m)
        upstream of the stop line.
    """
    side = main_lanes * LANE_WIDTH_M
    p = ramp.pos_m
    at_merge = ramp.tls_at_merge
    approach_m = RAMP_APPROACH_M + (RAMP_MERGE_M if at_merge else 0.0)
    signal_pos = p - (0.0 if at_merge else RAMP_MERGE_M)
    start, queue = f"{ramp.prefix}_n0", f"{ramp.prefix}_n1"
    if ramp.storage_m < MIN_SPACING_M:
        raise NetworkBuildError(
            f"on-ramp {ramp.prefix}: storage_m = {ramp.storage_m} m is shorter than "
            f"{MIN_SPACING_M} m"
        )
    storage = ramp.storage_m
    net.node(Node(start, *fw.point(signal_pos - approach_m - storage, side + 40.0)))
    net.node(Node(queue, *fw.point(signal_pos - approach_m, side + RAMP_GAP_M)))
    in_edge, meter_edge = f"{ramp.prefix}_in", f"{ramp.prefix}_meter"
    net.edge(Edge(in_edge, start, queue, 1, RAMP_SPEED_MS, storage, _RAMP_PRIORITY))
    net.connect(in_edge, 0, meter_edge, 0)
    into_merge = (fw.point(p - RAMP_MERGE_M, side + RAMP_GAP_M), fw.point(p, side))
    if at_merge:
        shape = (fw.point(signal_pos - approach_m, side + RAMP_GAP_M), *into_merge)
        net.edge(
            Edge(meter_edge, queue, merge_node, 1, RAMP_SPEED_MS, approach_m, _RAMP_PRIORITY, shape)
        )
        return in_edge, meter_edge, meter_edge, storage + approach_m
    signal = ramp.tls if ramp.tls is not None else f"{ramp.prefix}_n2"
    node_type = "traffic_light" if ramp.tls is not None else "priority"
    net.node(Node(signal, *fw.point(signal_pos, side + RAMP_GAP_M), type=node_type, tl=ramp.tls))
    net.edge(Edge(meter_edge, queue, signal, 1, RAMP_SPEED_MS, approach_m, _RAMP_PRIORITY))
    merge_edge = f"{ramp.prefix}_merge"
    net.edge(
        Edge(
            merge_edge,
            signal,
            merge_node,
            1,
            RAMP_SPEED_MS,
            RAMP_MERGE_M,
            _RAMP_PRIORITY,
            into_merge,
        )
    )
    net.connect(meter_edge, 0, merge_edge, 0)
    return in_edge, meter_edge, merge_edge, storage + approach_m


def _mainline_node(fw: Freeway, brk: _Break) -> Node:
    feature = brk.feature
    if brk.kind == "merge" and isinstance(feature, OnRamp) and feature.tls_at_merge:
        if feature.tls is None:
            raise NetworkBuildError(f"on-ramp {feature.prefix}: tls_at_merge needs a tls id")
        return Node(brk.node, *fw.point(brk.pos), type="traffic_light", tl=feature.tls)
    return Node(brk.node, *fw.point(brk.pos))


def lay_out(net: NetBuilder, fw: Freeway) -> FreewayIds:
    """Add freeway ``fw`` to ``net``.

    Parameters
    ----------
    net : NetBuilder
        Collector the nodes, edges and connections are added to. The connector edges that
        :class:`Diverge` / :class:`Join` features name are the caller's to add, once the
        nodes at both of their ends exist.
    fw : Freeway
        The freeway.

    Returns
    -------
    FreewayIds
        Ids of its entry/exit edges, on-ramps (with their loops) and off-ramps.
    """
    breaks = _breaks(fw)
    for brk in breaks:
        if not net.has_node(brk.node):
            net.node(_mainline_node(fw, brk))
    mains: list[tuple[str, float, float]] = []
    for k in range(len(breaks) - 1):
        a, b = breaks[k], breaks[k + 1]
        edge_id = f"{fw.name}_{k}"
        net.edge(
            Edge(edge_id, a.node, b.node, a.lanes_out, a.speed_out, b.pos - a.pos, _MAIN_PRIORITY)
        )
        mains.append((edge_id, a.pos, b.pos))
    ramps: list[RampIds] = []
    off_ramps: list[str] = []
    anchors: dict[str, tuple[tuple[float, float], float]] = {}
    for k in range(1, len(breaks) - 1):
        brk, up, down = breaks[k], mains[k - 1][0], mains[k][0]
        feature = brk.feature
        if brk.kind == "merge" and isinstance(feature, OnRamp):
            in_edge, meter_edge, last, storage = _add_on_ramp(
                net, fw, feature, brk.node, net.lanes(up)
            )
            for lane in range(net.lanes(up)):
                net.connect(up, lane, down, lane + 1)
            net.connect(last, 0, down, 0)
            loops = _station_loops(
                net,
                mains,
                feature.pos_m + STATION_OFFSET_M,
                feature.loop_prefix,
                f"on-ramp {feature.prefix}",
            )
            approach = storage - feature.storage_m
            ramps.append(RampIds(in_edge, meter_edge, feature.tls, loops, storage, approach))
        elif isinstance(feature, OffRamp):
            end = f"{feature.edge}_end"
            side = net.lanes(up) * LANE_WIDTH_M
            net.node(Node(end, *fw.point(brk.pos + OFF_RAMP_M, side + 40.0)))
            # Starts straight on from lane 0, then bends away: no turning-speed limit.
            shape = (
                fw.point(brk.pos, side - LANE_WIDTH_M),
                fw.point(brk.pos + 50.0, side - LANE_WIDTH_M + 2.0),
                fw.point(brk.pos + OFF_RAMP_M, side + 40.0),
            )
            net.edge(
                Edge(
                    feature.edge, brk.node, end, 1, RAMP_SPEED_MS, OFF_RAMP_M, _RAMP_PRIORITY, shape
                )
            )
            net.connect_straight(up, down)
            net.connect(up, 0, feature.edge, 0)
            off_ramps.append(feature.edge)
        elif isinstance(feature, Diverge):
            shift = net.lanes(up) - feature.keep_lanes
            for lane in range(shift, net.lanes(up)):
                net.connect(up, lane, down, lane - shift)
            for lane in range(feature.lanes):
                net.connect(up, lane, feature.edge, lane)
            left = (net.lanes(up) - feature.lanes) * LANE_WIDTH_M
            anchors[feature.edge] = (fw.point(brk.pos, left), fw.heading)
        elif isinstance(feature, Join):
            for lane in range(net.lanes(up)):
                net.connect(up, lane, down, lane + feature.lanes)
            for lane in range(feature.lanes):
                net.connect(feature.edge, lane, down, lane)
            anchors[feature.edge] = (fw.point(brk.pos, net.lanes(up) * LANE_WIDTH_M), fw.heading)
        else:
            net.connect_straight(up, down)
    detectors = tuple(
        _station_loops(net, mains, d.pos_m, d.loop_prefix, f"detector {d.loop_prefix}")
        for d in sorted((f for f in fw.features if isinstance(f, Detector)), key=lambda d: d.pos_m)
    )
    return FreewayIds(mains[0][0], mains[-1][0], tuple(ramps), tuple(off_ramps), anchors, detectors)


def _station_loops(
    net: NetBuilder,
    mains: list[tuple[str, float, float]],
    at: float,
    loop_prefix: str,
    owner: str,
) -> tuple[Loop, ...]:
    """Loops ``<loop_prefix>_<lane>`` on every lane of the mainline edge at ``at`` (m)."""
    for edge_id, start, end in mains:
        if start + 5.0 <= at <= end - 5.0:
            return tuple(
                Loop(f"{loop_prefix}_{lane}", f"{edge_id}_{lane}", round(at - start, 2))
                for lane in range(net.lanes(edge_id))
            )
    raise NetworkBuildError(f"{owner}: no room for its station at {at} m")


def connector_curve(
    start: tuple[tuple[float, float], float], end: tuple[tuple[float, float], float]
) -> tuple[tuple[tuple[float, float], ...], float]:
    """A smooth connector shape between two anchors and its length (m).

    A cubic Bezier leaving ``start`` along its heading and arriving at ``end`` along its
    heading, sampled at 17 points.

    Parameters
    ----------
    start, end : tuple
        ``((x, y), heading)``: a point (m) and a heading (rad), as
        :attr:`FreewayIds.anchors` gives them for a :class:`Diverge` and a :class:`Join`.

    Returns
    -------
    tuple
        The shape's points (m, rounded to 0.01) and its length (m, rounded to 0.1).
    """
    (p0, h0), (p3, h3) = start, end
    reach = math.dist(p0, p3) / 2.0
    p1 = (p0[0] + reach * math.cos(h0), p0[1] + reach * math.sin(h0))
    p2 = (p3[0] - reach * math.cos(h3), p3[1] - reach * math.sin(h3))
    points = []
    for k in range(17):
        t = k / 16.0
        w = ((1 - t) ** 3, 3 * t * (1 - t) ** 2, 3 * t * t * (1 - t), t**3)
        x = sum(wi * q[0] for wi, q in zip(w, (p0, p1, p2, p3), strict=True))
        y = sum(wi * q[1] for wi, q in zip(w, (p0, p1, p2, p3), strict=True))
        points.append((round(x, 2), round(y, 2)))
    length = sum(math.dist(a, b) for a, b in zip(points, points[1:], strict=False))
    return tuple(points), round(length, 1)
