"""``glendale``: the study's case-study network (the paper's Case Study section), as laid out here.

Three freeways in a triangle, each feeding the next through a two-lane connector:
CA-134 E (``134E``, 8.2 km) -> CA-2 S (``2S``, 8.4 km) -> I-5 N (``5N``, 9.5 km) -> CA-134 E.
Positions below are metres from each freeway's entry; lanes are counted at the mainline.

- 134E: 5 lanes; connector from 5N joins at 1700 (7 lanes, 6 from 2000); on-ramps #1 2600,
  #2 4400, #3 5600 (all metered); 7 lanes from 5900; connector to 2S leaves at 6300 (5 left);
  off-ramps at 2200, 3600, 5100.
- 2S: 5 lanes, 4 from 1600; connector from 134E joins at 2000 (6 lanes, 4 again from 2300:
  the connector's lanes merge in); on-ramps #1 2500, #2 4500 (metered), #3 6200 (not
  metered); 5 lanes from 2900, 6 from 5000; connector to 5N leaves at 6700 (5 left); 4 lanes
  7000-7400, then 5; off-ramps at 1200, 3500, 5400, 7800.
- 5N: 5 lanes; connector from 2S joins at 2200 (7 lanes, 5 again from 2600); on-ramps #1 5100
  (not metered), #2 7000 (metered); 6 lanes from 7400; connector to 134E leaves at 7700
  (5 left); off-ramps at 1200, 3500, 4500, 6300.

Every lane drop is on the right (the lanes that end have no successor, so their traffic must
merge left before the end), as is every lane gain. The 4-lane stretches of CA-2 S around the
134E connector and ramp #1 and around 7.2 km are the network's main bottlenecks.

SUMO ids: mainline edges ``<fw>_<k>``; on-ramp edges ``ramp_<fw>_<n>_in`` / ``_meter`` /
``_merge``; signals ``meter_<fw>_<n>``; loops ``det_<fw>_<n>_<lane>``; off-ramps
``off_<fw>_<n>``; connectors ``134E_to_2S``, ``2S_to_5N``, ``5N_to_134E``.

Demand (Poisson, veh/h): mainline entries 3250 (134E), 3400 (2S), 4200 (5N), of which 100
leave at each of the freeway's off-ramps and of the rest 70 % drive to the freeway's end and
30 % through the next connector to the end of the next freeway; every on-ramp 2000, split
evenly between the end of its own freeway and, through the next connector, the end of the
next one. (Connector traffic leaves at the next freeway's end: nobody goes round twice.)

Raw SUMO, seed 42, analysis hour after the 30 min burn-in: with every signal dark the network
fills up (2535 vehicles at 10 min, 3885 at 30 min, 5599 at 60 min, 6699 at 90 min; mean
station occupancy 26.4 %, mean |occupancy - 15 %| 13.6, stations between 11 % and 41 %, flows
falling). With the six meters at 600 veh/h the mean station occupancy is 10.3 % (1969 to 2597
vehicles; I-5N #1, which is not metered, still congests to about 25 %). The study reports
20.64 for the mean |occupancy - 15 %| without control on its own network.

Start: the study's (``[control] burn_in = "alinea"``): as the study's code, ALINEA meters the
burn-in from its second interval whatever the controller, which takes over for the analysis
hour. ``glendale:dark`` keeps the meters dark through the burn-in instead: the stress case, an
hour that starts in a network that broke down unmetered.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .freeway import (
    RAMP_DEPART_SPEED,
    Diverge,
    Feature,
    Freeway,
    FreewayIds,
    Join,
    OffRamp,
    OnRamp,
    Section,
    connector_curve,
    lay_out,
)
from .model import Control, Design, Edge, Flow, Loop, Meter, Station
from .plain import NetBuilder

#: Connector lanes and speed limit (m/s); its length is its drawn length (about 0.5 km).
CONNECTOR_LANES, CONNECTOR_SPEED_MS = 2, 22.2
#: Demand (veh/h) of every on-ramp and of every off-ramp.
RAMP_VEH_H, OFF_RAMP_VEH_H = 2000.0, 100.0
#: Share of an on-ramp's traffic that takes the next connector.
CONNECTOR_SHARE = 0.5
#: Share of a mainline entry's through traffic that takes the next connector.
ENTRY_CONNECTOR_SHARE = 0.3
#: How far (m) each connector end lies from the triangle's corner (drawing only).
_CORNER_M = 400.0


@dataclass(frozen=True)
class _Ramp:
    pos_m: float
    number: int
    metered: bool


@dataclass(frozen=True)
class _Road:
    key: str  # SUMO id part: "134E"
    label: str  # display: "CA-134E"
    length_m: float
    lanes: int
    entry_veh_h: float
    ramps: tuple[_Ramp, ...]
    off_ramps_m: tuple[float, ...]
    sections: tuple[Section, ...]
    join_m: float  # where the connector from the previous freeway joins
    leave_m: float  # where the connector to the next freeway leaves
    leave_keep_lanes: int


ROADS = (
    _Road(
        "134E",
        "CA-134E",
        8200.0,
        5,
        3250.0,
        (_Ramp(2600.0, 1, True), _Ramp(4400.0, 2, True), _Ramp(5600.0, 3, True)),
        (2200.0, 3600.0, 5100.0),
        (Section(2000.0, lanes=6), Section(5900.0, lanes=7)),
        1700.0,
        6300.0,
        5,
    ),
    _Road(
        "2S",
        "CA-2S",
        8400.0,
        5,
        3400.0,
        (_Ramp(2500.0, 1, True), _Ramp(4500.0, 2, True), _Ramp(6200.0, 3, False)),
        (1200.0, 3500.0, 5400.0, 7800.0),
        (
            Section(1600.0, lanes=4),
            Section(2300.0, lanes=4),
            Section(2900.0, lanes=5),
            Section(5000.0, lanes=6),
            Section(7000.0, lanes=4),
            Section(7400.0, lanes=5),
        ),
        2000.0,
        6700.0,
        5,
    ),
    _Road(
        "5N",
        "I-5N",
        9500.0,
        5,
        4200.0,
        (_Ramp(5100.0, 1, False), _Ramp(7000.0, 2, True)),
        (1200.0, 3500.0, 4500.0, 6300.0),
        (Section(2600.0, lanes=5), Section(7400.0, lanes=6)),
        2200.0,
        7700.0,
        5,
    ),
)
#: Station and meter order of the scenario file (the study's).
STATION_ORDER = ("134E", "5N", "2S")


def station_name(road: _Road, ramp: _Ramp) -> str:
    """The id of the station of ``road``'s on-ramp ``ramp`` (``"CA-2S #3"``)."""
    return f"{road.label} #{ramp.number}"


def meter_name(road: _Road, ramp: _Ramp) -> str:
    """The id of the meter of ``road``'s on-ramp ``ramp`` (``"CA-2S OR #2"``)."""
    return f"{road.label} OR #{ramp.number}"


def next_station_downstream() -> dict[str, str]:
    """Each station's next station downstream on its own freeway, from :data:`ROADS`.

    glendale's stations are one per on-ramp,
    :data:`~rampnet.networks.freeway.STATION_OFFSET_M` past its merge, metered or not, and none
    elsewhere; so the next one downstream of an on-ramp's station is the station of
    the freeway's next on-ramp by position. The last on-ramp's station of a freeway has none (the
    freeway's next station is past its connector, on the next freeway) and is not a key.

    Returns
    -------
    dict of str to str
        Station id to the id of the next station downstream (``"CA-2S #2"`` to ``"CA-2S #3"``).
    """
    out = {}
    for road in ROADS:
        ramps = sorted(road.ramps, key=lambda ramp: ramp.pos_m)
        for here, there in zip(ramps, ramps[1:], strict=False):
            out[station_name(road, here)] = station_name(road, there)
    return out


def _connector(a: _Road, b: _Road) -> str:
    return f"{a.key}_to_{b.key}"


def _corners() -> dict[str, tuple[tuple[float, float], float]]:
    """Entry point and heading (rad) of each freeway, drawn as a triangle.

    Corner ``k`` is where freeway ``k``'s connector leaves toward freeway ``k+1`` and where
    freeway ``k+1``'s connector from ``k`` arrives; each freeway runs straight between its two
    corners.
    """
    side = [r.leave_m - r.join_m + 2 * _CORNER_M for r in ROADS]
    a, b, c = side  # 134E top (west->east), 2S east side (north->south), 5N (south-east->west)
    x = (a * a + c * c - b * b) / (2 * a)
    y = math.sqrt(max(c * c - x * x, 0.0))
    v_west, v_east, v_south = (0.0, 0.0), (a, 0.0), (x, -y)
    out = {}
    for road, (p, q) in zip(
        ROADS, ((v_west, v_east), (v_east, v_south), (v_south, v_west)), strict=True
    ):
        heading = math.atan2(q[1] - p[1], q[0] - p[0])
        back = road.join_m - _CORNER_M
        origin = (p[0] - back * math.cos(heading), p[1] - back * math.sin(heading))
        out[road.key] = (origin, heading)
    return out


def _freeway(i: int, road: _Road, origin: tuple[float, float], heading: float) -> Freeway:
    prev, nxt = ROADS[(i + 2) % 3], ROADS[(i + 1) % 3]
    features: list[Feature] = [*road.sections]
    features.append(
        Join(road.join_m, f"{_connector(prev, road)}_to", _connector(prev, road), CONNECTOR_LANES)
    )
    features.append(
        Diverge(
            road.leave_m,
            f"{_connector(road, nxt)}_from",
            _connector(road, nxt),
            CONNECTOR_LANES,
            road.leave_keep_lanes,
        )
    )
    for ramp in road.ramps:
        tls = f"meter_{road.key}_{ramp.number}" if ramp.metered else None
        features.append(
            OnRamp(
                ramp.pos_m,
                prefix=f"ramp_{road.key}_{ramp.number}",
                loop_prefix=f"det_{road.key}_{ramp.number}",
                tls=tls,
            )
        )
    for n, pos in enumerate(road.off_ramps_m, start=1):
        features.append(OffRamp(pos, edge=f"off_{road.key}_{n}"))
    return Freeway(road.key, origin, heading, road.length_m, road.lanes, tuple(features))


def _flows(i: int, road: _Road, ids: FreewayIds, exits: dict[str, str]) -> list[Flow]:
    nxt = ROADS[(i + 1) % 3]
    through = road.entry_veh_h - OFF_RAMP_VEH_H * len(ids.off_ramps)
    flows = [
        Flow(
            f"{road.key}_main",
            ids.entry_edge,
            ids.exit_edge,
            through * (1.0 - ENTRY_CONNECTOR_SHARE),
        )
    ]
    flows.append(
        Flow(f"{road.key}_next", ids.entry_edge, exits[nxt.key], through * ENTRY_CONNECTOR_SHARE)
    )
    for n, off in enumerate(ids.off_ramps, start=1):
        flows.append(Flow(f"{road.key}_off{n}", ids.entry_edge, off, OFF_RAMP_VEH_H))
    for ramp, spec in zip(ids.ramps, road.ramps, strict=True):
        name = f"ramp_{road.key}_{spec.number}"
        flows.append(
            Flow(
                f"{name}_stay",
                ramp.in_edge,
                ids.exit_edge,
                RAMP_VEH_H * (1.0 - CONNECTOR_SHARE),
                RAMP_DEPART_SPEED,
            )
        )
        flows.append(
            Flow(
                f"{name}_next",
                ramp.in_edge,
                exits[nxt.key],
                RAMP_VEH_H * CONNECTOR_SHARE,
                RAMP_DEPART_SPEED,
            )
        )
    return flows


def design(start: str = "alinea") -> Design:
    """The ``glendale`` scenario (``start="alinea"``, the study's) or ``glendale:dark``."""
    net = NetBuilder()
    corners = _corners()
    laid: dict[str, FreewayIds] = {}
    for i, road in enumerate(ROADS):
        laid[road.key] = lay_out(net, _freeway(i, road, *corners[road.key]))
    for i, road in enumerate(ROADS):
        nxt = ROADS[(i + 1) % 3]
        conn = _connector(road, nxt)
        shape, length = connector_curve(laid[road.key].anchors[conn], laid[nxt.key].anchors[conn])
        net.edge(
            Edge(
                conn,
                f"{conn}_from",
                f"{conn}_to",
                CONNECTOR_LANES,
                CONNECTOR_SPEED_MS,
                length,
                2,
                shape,
            )
        )
    exits = {key: ids.exit_edge for key, ids in laid.items()}
    flows: list[Flow] = []
    for i, road in enumerate(ROADS):
        flows += _flows(i, road, laid[road.key], exits)
    by_key = {road.key: road for road in ROADS}
    stations: list[Station] = []
    meters: list[Meter] = []
    loops: list[Loop] = []
    for key in STATION_ORDER:
        road = by_key[key]
        for ramp, spec in zip(laid[key].ramps, road.ramps, strict=True):
            station = station_name(road, spec)
            stations.append(Station(station, tuple(loop.id for loop in ramp.loops)))
            loops.extend(ramp.loops)
            if ramp.tls is not None:
                meters.append(
                    Meter(
                        meter_name(road, spec),
                        ramp.tls,
                        (ramp.stop_lane,),
                        ramp.queue_edges,
                        station,
                        ramp.queue_limit_veh,
                    )
                )
    dark = start == "dark"
    return Design(
        name="glendale:dark" if dark else "glendale",
        stem="glendale",
        description=(
            "Glendale case study: CA-134 E, CA-2 S and I-5 N in a triangle, 8 on-ramps with a "
            "station each, 6 metered"
        ),
        net=net.freeze(),
        flows=tuple(flows),
        loops=tuple(loops),
        stations=tuple(stations),
        meters=tuple(meters),
        control=Control(burn_in_s=1800, duration_s=3600, burn_in=start),
    )
