"""Plain data describing a network design before it is written to disk.

A builder (``single``, ``corridor``, ``glendale``) returns a :class:`Design`;
:mod:`rampnet.networks.build` writes it as plain-XML sources, runs netconvert and writes routes,
detectors and the scenario file. Everything here is immutable and free of SUMO imports.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Node:
    """A plain-XML node.

    Parameters
    ----------
    id : str
        SUMO node id.
    x, y : float
        Position (m).
    type : str
        SUMO node type (``"priority"`` or ``"traffic_light"``).
    tl : str or None
        Traffic-light id when ``type == "traffic_light"`` (defaults to the node id in SUMO).
    """

    id: str
    x: float
    y: float
    type: str = "priority"
    tl: str | None = None


@dataclass(frozen=True)
class Edge:
    """A plain-XML edge.

    Parameters
    ----------
    id, from_node, to_node : str
        SUMO ids.
    lanes : int
        Number of lanes.
    speed : float
        Speed limit (m/s).
    length : float
        Length (m), written explicitly so positions match the layout exactly.
    priority : int
        Right-of-way priority (mainline > ramps).
    shape : tuple of (float, float)
        Geometry (m), from its start to its end; empty for the straight line between the nodes.
        It may start and end off the node positions (netconvert then fits the junctions to it).
    """

    id: str
    from_node: str
    to_node: str
    lanes: int
    speed: float
    length: float
    priority: int = 1
    shape: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class Connection:
    """A lane-to-lane connection (``from_edge_fromLane -> to_edge_toLane``)."""

    from_edge: str
    to_edge: str
    from_lane: int
    to_lane: int


@dataclass(frozen=True)
class Flow:
    """A Poisson vehicle flow between two edges.

    Parameters
    ----------
    id : str
        SUMO flow id.
    from_edge, to_edge : str
        Origin and destination edges; SUMO routes between them at insertion.
    veh_per_h : float
        Mean arrival rate (veh/h); arrivals are exponential (``period="exp(rate/s)"``).
    depart_speed : str
        SUMO ``departSpeed``. ``"max"`` (mainline) inserts at the lane's speed limit, which on
        a single lane caps insertion near 1660 veh/h; ``"avg"`` (ramps) inserts at the speed
        of the traffic already on the lane and so lets a single-lane ramp take about
        2000 veh/h.
    begin_s : float
        Start of the flow (s).
    end_s : float or None
        End of the flow (s); ``None`` for the end of the run (``burn_in_s + duration_s``).
    """

    id: str
    from_edge: str
    to_edge: str
    veh_per_h: float
    depart_speed: str = "max"
    begin_s: float = 0.0
    end_s: float | None = None


@dataclass(frozen=True)
class Loop:
    """An E1 induction loop: ``id`` on ``lane`` at ``pos`` (m from the lane's start)."""

    id: str
    lane: str
    pos: float


@dataclass(frozen=True)
class Station:
    """A detector station: display ``id`` and its loops, one per mainline lane."""

    id: str
    loops: tuple[str, ...]


@dataclass(frozen=True)
class Meter:
    """A ramp meter as the scenario file describes it (see ``scenario.toml``); ``queue_detector``
    and ``passage_detector`` name its queue loops, if it has them; ``activation_stations`` the
    stations that switch it besides its own (:class:`rampnet.common.scenario.MeterSpec`; written
    only when there are any, so the files of the scenarios without them stay as they were)."""

    id: str
    tls: str
    lanes: tuple[str, ...]
    queue_edges: tuple[str, ...]
    station: str
    queue_limit_veh: int
    queue_detector: str | None = None
    passage_detector: str | None = None
    activation_stations: tuple[str, ...] = ()


@dataclass(frozen=True)
class Control:
    """Controller defaults written to the scenario's ``[control]`` table.

    Times are in seconds, rates in veh/h, occupancy in percent; ``burn_in`` is how the meters
    run through the burn-in (``dark``, ``law`` or ``alinea``, see
    :class:`rampnet.common.scenario.ControlSettings`); ``activation`` and its thresholds (% or
    veh/h) when the meters run (:mod:`rampnet.common.activation`; written only when not
    ``always``, so the files of the scenarios without it stay as they were).
    """

    burn_in_s: int
    duration_s: int
    interval_s: int = 120
    r_min_veh_h: int = 200
    r_max_veh_h: int = 1800
    green_s: int = 2
    target_occupancy_pct: float = 15
    burn_in: str = "dark"
    activation: str = "always"
    activation_on: float | None = None
    activation_off: float | None = None


@dataclass(frozen=True)
class PlainNet:
    """Nodes, edges and connections: the input to netconvert."""

    nodes: tuple[Node, ...]
    edges: tuple[Edge, ...]
    connections: tuple[Connection, ...]


@dataclass(frozen=True)
class Design:
    """Everything a bundled scenario consists of.

    Parameters
    ----------
    name : str
        Scenario name as written to ``scenario.toml`` (the normalised spec).
    stem : str
        File stem of the SUMO files (``<stem>.net.xml`` ...).
    description : str
        One-line description.
    net : PlainNet
        Network source.
    flows : tuple of Flow
        Demand; each flow is active over its own ``[begin_s, end_s)``.
    loops : tuple of Loop
        Every induction loop.
    stations, meters : tuple
        Scenario entries, in order.
    control : Control
        Controller defaults.
    extra_args : tuple of str
        Extra SUMO command-line arguments.
    vtype_attrs : tuple of (str, str), or None
        Attributes of the one vehicle type every flow uses (besides its id); ``None`` for
        :data:`rampnet.networks.xmlout.VTYPE_ATTRS`.
    """

    name: str
    stem: str
    description: str
    net: PlainNet
    flows: tuple[Flow, ...]
    loops: tuple[Loop, ...]
    stations: tuple[Station, ...]
    meters: tuple[Meter, ...]
    control: Control
    extra_args: tuple[str, ...] = field(default_factory=tuple)
    vtype_attrs: tuple[tuple[str, str], ...] | None = None
