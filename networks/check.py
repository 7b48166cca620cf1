"""Check a scenario against its SUMO files and index what the world needs to actuate and measure.

Everything here runs before SUMO starts, so a wrong id fails with a message that names the
scenario entry, not with a SUMO error half-way through a run.
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rampnet.common.errors import ScenarioError
from rampnet.common.scenario import MeterSpec, Scenario
from rampnet.common.sumofiles import require_sumo_file
from rampnet.networks.sumo_options import OptionSetting, scenario_settings

__all__ = ["InductionLoop", "MeterLinks", "NetworkIndex", "QueueLoops", "check_network"]

# Most permissive first: a link the meter does not own is held at the best state its own
# program ever gives it, so a metering light at a merge leaves the mainline flowing.
_PERMISSIVENESS = "GgsuyYoOrx"


@dataclass(frozen=True)
class InductionLoop:
    """An E1 detector as declared in an additional file."""

    id: str
    lane: str
    pos_m: float
    period_s: float | None
    source: Path


@dataclass(frozen=True)
class MeterLinks:
    """How a meter maps onto its traffic light's signal string.

    Attributes
    ----------
    tls : str
        Traffic-light id.
    ramp_links : tuple of int
        Link indices the meter switches (incoming lane among the meter's lanes).
    green_state : str
        The character used for the ramp links' green (``'G'`` or ``'g'``).
    ramp_lanes : tuple of str
        The meter's ramp lanes (stop-line lanes), in scenario order.
    """

    tls: str
    ramp_links: tuple[int, ...]
    green_state: str
    ramp_lanes: tuple[str, ...]


@dataclass(frozen=True)
class QueueLoops:
    """A meter's queue and passage loops and the stretch of ramp between them.

    Attributes
    ----------
    queue_loop, passage_loop : InductionLoop
        The loop at the ramp's entrance and the one at (or just past) its stop line, their
        positions from their lanes' start (m; a negative position in the file counts from the
        lane's end).
    edges : tuple of str
        The edges from the queue loop's to the passage loop's, in driving order.
    length_m : float
        Lane length between the two loops (m).
    junction_lanes : tuple of str
        The junctions' internal lanes between those edges (a vehicle on one is between the
        loops too).
    """

    queue_loop: InductionLoop
    passage_loop: InductionLoop
    edges: tuple[str, ...]
    length_m: float
    junction_lanes: tuple[str, ...] = ()


@dataclass(frozen=True)
class NetworkIndex:
    """What the world needs from the SUMO files, per scenario entry.

    Attributes
    ----------
    meters : tuple of MeterLinks, shape (m,)
    tls_held_state : dict of str to str
        Signal string a metering light shows on its non-ramp links (ramp links as ``'r'``).
    loops : dict of str to InductionLoop
        Every station loop by id.
    lane_lengths_m : dict of str to float
        Length of each meter's ramp lane (m).
    station_speed_limit_m_s : tuple of float, shape (n,)
        Highest speed limit over each station's loop lanes (m/s), for normalising speeds.
    sumo_options : tuple of OptionSetting
        The scenario's own SUMO options (its configuration's, then ``extra_args``), checked
        against SUMO's option table (:func:`rampnet.networks.sumo_options.scenario_settings`).
    queue_loops : tuple of (QueueLoops or None), shape (m,)
        Each meter's queue and passage loops, None where it declares none.
    """

    meters: tuple[MeterLinks, ...]
    tls_held_state: dict[str, str]
    loops: dict[str, InductionLoop]
    lane_lengths_m: dict[str, float]
    station_speed_limit_m_s: tuple[float, ...]
    sumo_options: tuple[OptionSetting, ...] = ()
    queue_loops: tuple[QueueLoops | None, ...] = ()


def read_induction_loops(paths: tuple[Path, ...]) -> dict[str, InductionLoop]:
    """Every ``inductionLoop`` (or legacy ``e1Detector``) declared in the given additional files."""
    loops: dict[str, InductionLoop] = {}
    for path in paths:
        try:
            root = ET.parse(path).getroot()
        except ET.ParseError as exc:
            raise ScenarioError(f"additional file {str(path)!r} is not valid XML: {exc}") from exc
        for tag in ("inductionLoop", "e1Detector"):
            for el in root.iter(tag):
                lid = el.get("id", "")
                period = el.get("period", el.get("freq"))
                try:
                    loops[lid] = InductionLoop(
                        id=lid,
                        lane=el.get("lane", ""),
                        pos_m=float(el.get("pos", "0")),
                        period_s=float(period) if period is not None else None,
                        source=path,
                    )
                except ValueError as exc:
                    raise ScenarioError(
                        f"induction loop {lid!r} in {str(path)!r} has a bad number: {exc}"
                    ) from exc
    return loops


def _declared_loop(
    where: str, name: str, lid: str, loops: dict, lanes: dict, scenario: Scenario
) -> Any:
    """The induction loop ``lid`` that ``where`` names as its ``name``, or a ScenarioError saying
    that no additional file declares it or that its lane is not in the network."""
    if lid not in loops:
        raise ScenarioError(
            f"{where}: {name} {lid!r} is not declared in the additional files "
            f"{[str(p) for p in scenario.sumo.additional]}"
        )
    if loops[lid].lane not in lanes:
        raise ScenarioError(
            f"{where}: {name} {lid!r} sits on lane {loops[lid].lane!r}, which the network does "
            f"not have"
        )
    return loops[lid]


def check_network(scenario: Scenario) -> NetworkIndex:
    """Validate every id the scenario names against its SUMO files.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    NetworkIndex

    Raises
    ------
    ScenarioError
        On an unreadable network, a network file that is no network (its root element is not
        ``<net>``), a route or additional file that is a network or a configuration, an unknown
        traffic light, lane, edge or loop id, a meter whose lanes have no link at its light, two
        meters sharing a link, or a SUMO option that SUMO does not have or rampnet sets itself
        (the message names the entry and the id).
    """
    import sumolib

    sumo_options = scenario_settings(scenario.sumo)
    where = f"scenario {scenario.name!r}: "
    require_sumo_file(scenario.sumo.net, ("network",), where=where)
    for path in (*scenario.sumo.routes, *scenario.sumo.additional):
        require_sumo_file(path, ("routes", "additional", None), where=where)

    try:
        net = sumolib.net.readNet(str(scenario.sumo.net), withPrograms=True)
    except Exception as exc:  # sumolib raises bare SAX / Key / Value errors on broken files
        raise ScenarioError(
            f"SUMO network {str(scenario.sumo.net)!r} cannot be read: {exc}"
        ) from exc
    lanes = {lane.getID(): lane for edge in net.getEdges() for lane in edge.getLanes()}
    loops = read_induction_loops(scenario.sumo.additional)
    for station in scenario.stations:
        for lid in station.loops:
            _declared_loop(f"station {station.id!r}", "induction loop", lid, loops, lanes, scenario)

    meters: list[MeterLinks] = []
    held: dict[str, list[str]] = {}
    owner: dict[tuple[str, int], str] = {}
    for meter in scenario.meters:
        where = f"meter {meter.id!r}"
        for lane in meter.lanes:
            if lane not in lanes:
                raise ScenarioError(f"{where}: lane {lane!r} is not in the network")
        for edge in meter.queue_edges:
            if not net.hasEdge(edge):
                raise ScenarioError(f"{where}: queue edge {edge!r} is not in the network")
        try:
            tls = net.getTLS(meter.tls)
        except KeyError:
            known = sorted(t.getID() for t in net.getTrafficLights())
            raise ScenarioError(
                f"{where}: traffic light {meter.tls!r} is not in the network (known: {known[:20]})"
            ) from None
        connections = tls.getConnections()
        n_links = 1 + max(index for _, _, index in connections)
        programs = list(tls.getPrograms().values())
        states = [ph.state for prog in programs for ph in prog.getPhases()] or ["G" * n_links]
        if meter.tls not in held:
            held[meter.tls] = [_most_permissive(states, i) for i in range(n_links)]
        ramp_links = sorted(
            {index for in_lane, _, index in connections if in_lane.getID() in meter.lanes}
        )
        if not ramp_links:
            incoming = sorted({in_lane.getID() for in_lane, _, _ in connections})
            raise ScenarioError(
                f"{where}: traffic light {meter.tls!r} controls no link from its lanes "
                f"{list(meter.lanes)} (it controls links from {incoming})"
            )
        for index in ramp_links:
            key = (meter.tls, index)
            if key in owner:
                raise ScenarioError(
                    f"meters {owner[key]!r} and {meter.id!r} overlap: both switch link {index} "
                    f"of traffic light {meter.tls!r}"
                )
            owner[key] = meter.id
        greens = {held[meter.tls][i] for i in ramp_links}
        meters.append(
            MeterLinks(
                tls=meter.tls,
                ramp_links=tuple(ramp_links),
                green_state="g" if greens == {"g"} else "G",
                ramp_lanes=meter.lanes,
            )
        )
    queue_loops = tuple(_queue_loops(meter, loops, lanes, scenario) for meter in scenario.meters)
    held_state: dict[str, str] = {}
    for tls_id, chars in held.items():
        chars = list(chars)
        for links in meters:
            if links.tls == tls_id:
                for i in links.ramp_links:
                    chars[i] = "r"
        held_state[tls_id] = "".join(chars)
    lane_lengths = {
        lane: lanes[lane].getLength() for meter in scenario.meters for lane in meter.lanes
    }
    return NetworkIndex(
        meters=tuple(meters),
        tls_held_state=held_state,
        loops={lid: loops[lid] for s in scenario.stations for lid in s.loops},
        lane_lengths_m=lane_lengths,
        station_speed_limit_m_s=tuple(
            max(lanes[loops[lid].lane].getSpeed() for lid in s.loops) for s in scenario.stations
        ),
        sumo_options=sumo_options,
        queue_loops=queue_loops,
    )


def _queue_loops(
    meter: MeterSpec,
    loops: dict[str, InductionLoop],
    lanes: dict[str, Any],
    scenario: Scenario,
) -> QueueLoops | None:
    """Check a meter's queue and passage loops against the network and lay out the stretch of
    ramp between them: the queue loop on a single-lane queue edge, the passage loop further
    down the queue edges or on a lane the meter's lanes lead into."""
    if meter.queue_loops is None:
        return None
    where = f"meter {meter.id!r}"
    found = []
    for name, lid in zip(("queue_detector", "passage_detector"), meter.queue_loops, strict=True):
        found.append(_declared_loop(where, name, lid, loops, lanes, scenario))
    queue, passage = found
    order = list(meter.queue_edges)
    q_lane = lanes[queue.lane]
    q_edge = q_lane.getEdge().getID()
    if q_edge not in order:
        raise ScenarioError(
            f"{where}: queue_detector {queue.id!r} sits on lane {queue.lane!r} of edge "
            f"{q_edge!r}, which is not one of the meter's queue edges {order}: it must lie on the "
            f"ramp, at its entrance"
        )
    if q_lane.getEdge().getLaneNumber() != 1:
        raise ScenarioError(
            f"{where}: queue_detector {queue.id!r} sits on lane {queue.lane!r} of a "
            f"{q_lane.getEdge().getLaneNumber()}-lane edge; one loop counts one lane, so the "
            f"queue is estimated on single-lane ramps only"
        )
    p_lane = lanes[passage.lane]
    p_edge = p_lane.getEdge().getID()
    after_meter = {c.getToLane().getID() for lane in meter.lanes for c in lanes[lane].getOutgoing()}
    if p_edge in order:
        edges = order[order.index(q_edge) : order.index(p_edge) + 1]
    elif passage.lane in after_meter:
        edges = [*order[order.index(q_edge) :], p_edge]
    else:
        raise ScenarioError(
            f"{where}: passage_detector {passage.id!r} sits on lane {passage.lane!r}, which is "
            f"neither on the meter's queue edges {order} nor a lane its lanes {list(meter.lanes)} "
            f"lead into: it must lie at the meter"
        )
    same = q_edge == p_edge
    if not edges or (same and passage.pos_m <= queue.pos_m):
        raise ScenarioError(
            f"{where}: passage_detector {passage.id!r} (lane {passage.lane!r}, "
            f"{passage.pos_m:g} m) is not downstream of queue_detector {queue.id!r} (lane "
            f"{queue.lane!r}, {queue.pos_m:g} m)"
        )
    q_pos, p_pos = _loop_pos(queue, q_lane), _loop_pos(passage, p_lane)
    if same:
        length = p_pos - q_pos
    else:
        edge_length = {lane.getEdge().getID(): lane.getLength() for lane in lanes.values()}
        length = q_lane.getLength() - q_pos + sum(edge_length[e] for e in edges[1:-1]) + p_pos
    at_q, at_p = dataclasses.replace(queue, pos_m=q_pos), dataclasses.replace(passage, pos_m=p_pos)
    via = sorted(
        {
            c.getViaLaneID()
            for a, b in zip(edges, edges[1:], strict=False)
            for lane in lanes.values()
            if lane.getEdge().getID() == a
            for c in lane.getOutgoing()
            if c.getToLane().getEdge().getID() == b and c.getViaLaneID()
        }
    )
    return QueueLoops(at_q, at_p, tuple(edges), float(length), tuple(via))


def _loop_pos(loop: InductionLoop, lane: Any) -> float:
    """A loop's position on its lane (m from the lane's start; SUMO reads a negative one from
    the lane's end)."""
    return loop.pos_m + lane.getLength() if loop.pos_m < 0 else loop.pos_m


def _most_permissive(states: list[str], index: int) -> str:
    chars = {s[index] for s in states if index < len(s)}
    for char in _PERMISSIVENESS:
        if char in chars:
            return char
    return "G"
