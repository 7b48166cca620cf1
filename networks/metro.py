"""``metro:GxK``: a metropolitan grid of freeways, G corridors each way, K metered ramps a block.

Layout. G east-west corridors (rows ``r = 1..G``, south to north) cross G north-south corridors
(columns ``c = 1..G``, west to east) in a square grid of G x G interchanges. Every corridor is a
pair of one-way 3-lane freeways, each laid out as :mod:`~rampnet.networks.corridor`'s: ``EB<r>``
(eastbound) and ``WB<r>`` (westbound) ``MEDIAN_M`` south and north of the row's line, ``NB<c>``
and ``SB<c>`` east and west of the column's line, so 4G freeways. A freeway crosses the G
corridors across its path (on flyovers: crossing edges share no junction), which cut it into
G + 1 *blocks* of K on-ramps each. Along every freeway (m from its entry, in driving order):

- block 0: on-ramp ``i`` merges at ``ENTRY_M + (i - 1) * SEGMENT_M`` (``i = 1..K``); the
  freeway's j-th crossing (``j = 1..G``) is at ``A + (j - 1) * S`` with
  ``S = 2 INTERCHANGE_M + ENTRY_M + K SEGMENT_M`` the grid's spacing and ``A = S - INTERCHANGE_M``;
- at each crossing, a one-lane connector leaves lane 0 ``INTERCHANGE_M`` before it (a
  :class:`~rampnet.networks.freeway.Diverge` keeping the 3 lanes) and the connector from the
  crossing freeway joins ``INTERCHANGE_M`` after it (a :class:`~rampnet.networks.freeway.Join`:
  4 lanes for ``JOIN_LANE_M``, then the added lane ends on the right);
- block j >= 1: its first on-ramp merges ``ENTRY_M`` past the join, the others every
  ``SEGMENT_M``; the next diverge (or the freeway's end) is ``SEGMENT_M`` past the last merge.

Every on-ramp is as in the corridor: storage, stop-line approach, signal, a 200 m acceleration
lane, its station 250 m past the merge (loops on the three lanes) and an off-ramp
``OFF_RAMP_AFTER_M`` past the merge. Every interchange has the four right turns, each a
one-lane connector curving from one freeway's diverge to the other's join:
``EB<r> -> SB<c>``, ``SB<c> -> WB<r>``, ``WB<r> -> NB<c>`` and ``NB<c> -> EB<r>``.

Sizes. ``metro:small`` is ``metro:2x1`` (8 freeways of 7.6 km, 4 interchanges, 24 meters: for
tests); ``metro`` and ``metro:large`` are ``metro:4x12``: 16 freeways of 79.2 km, 16
interchanges, 64 connectors and 4 x 4 x 5 x 12 = 960 metered on-ramps (about the thousand
meters of a metropolitan system; 1267 km of 3-lane freeway). In general a freeway has
``(G + 1) K`` ramps, the network ``4 G (G + 1) K`` meters and stations, ``G**2`` interchanges
and ``4 G**2`` connectors. ``1 <= G <= MAX_CORRIDORS``, ``1 <= K <= MAX_RAMPS_PER_BLOCK``.

SUMO ids (``<fw>`` a freeway name, ``i`` the ramp's 1-based index along it): mainline edges
``<fw>_<k>``; on-ramp edges ``R_<fw>_<i>_in`` / ``_meter`` / ``_merge``; signal and meter
``M_<fw>_<i>``; station ``S_<fw>_<i>`` with loops ``S_<fw>_<i>_<lane>``; off-ramp
``O_<fw>_<i>``; connector ``C_<from fw>_<to fw>`` (e.g. ``C_EB1_SB2`` at row 1, column 2),
leaving at node ``C_<from>_<to>_from`` and joining at ``C_<from>_<to>_to``. Stations and meters
are listed freeway by freeway (``EB1..EBG, WB1.., NB1.., SB1..``), ramp by ramp.

Demand (Poisson, veh/h). Trips are short, as in a city: every on-ramp ``i`` sends its demand
:func:`ramp_demand` (four levels, 750, 1017, 1283 and 1550, neighbours differing; mean
``r = 1150``; all inside the meters' [200, 1800) range; about a quarter of the ramps at 1550) in
equal parts to the next ``DEST_SPAN = 10`` off-ramps in its path (off-ramp ``i`` first; what
runs past the freeway's last off-ramp leaves at its end), so trips average about 6 km (four
minutes at the speed limit). The mainline then carries about ``r (DEST_SPAN - 1) / 2 = 5175``
veh/h between ramps and ``5175 + r_i`` past merge ``i``, i.e. 5925 to 6725 veh/h, about what
SUMO's three lanes carry through a merge (6300 to 6500; the corridor's 6700 breaks down). Each
freeway's entry stands for the ramps upstream of the grid: ``ENTRY_VEH_H = 4500`` veh/h (three
lanes insert at most about 4980 at the speed limit), of which its k-th off-ramp takes a share
``DEST_SPAN - k`` in 45 (``k = 1..9``), so the load is about as high from the first ramp on.

With the meters dark (raw SUMO, seed 42, ``metro:1x12``: the large size's blocks on four
freeways, 96 stations) the network fills in about 10 minutes (9750 vehicles at 10 min) and
grows slowly after it (11 400 at 30 min, 12 500 at 50 min, and 1700 waiting to be inserted):
congested at some merges, not gridlocked. Over its 40-50th minute the stations' mean occupancy
is 13.1 % (9.5 to 20.9 %), 11 stations above the 15 % target (7 of them downstream of 1550 veh/h
ramps, 4 of 1283), 3 above 20 %, the stations' flows 5170 to 6510 veh/h. With 700 to 1500
veh/h ramps instead only 2 stations passed 15 % (most of the excess waited on the ramps).

Interchange traffic: of the traffic bound past its freeway's next crossing, ``TURN_SHARE =
20 %`` turns right there instead, to the off-ramp as many ramps past the join on the crossing
freeway (that freeway's end if it has fewer; traffic turns at one crossing at most). With
``K >= DEST_SPAN`` (the large size) every connector carries a fifth of the load crossing, 970
to 1070 veh/h, and brings the crossing freeway what it lost at its own diverge: the mainline
past a join carries about the through load again, well below a merge's capacity, so the
interchanges are not where the grid breaks down. With fewer ramps a block (``metro:small``)
the second and later crossings of a freeway carry less (there, about 100-300 veh/h).

Control: 600 s burn-in with the meters dark (trips take minutes, so the network fills in it),
an hour's analysis window, the corridor's meter settings.
"""

from __future__ import annotations

import math
import re
from collections import defaultdict
from dataclasses import dataclass

from rampnet.common.errors import ConfigError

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

__all__ = [
    "DEST_SPAN",
    "ENTRY_VEH_H",
    "MAX_CORRIDORS",
    "MAX_RAMPS_PER_BLOCK",
    "NAMED_SIZES",
    "TURN_SHARE",
    "Interchange",
    "MetroSize",
    "design",
    "freeway_names",
    "interchanges",
    "parse_size",
    "ramp_demand",
]

#: Largest number of corridors each way (G) and of on-ramps a block (K).
MAX_CORRIDORS, MAX_RAMPS_PER_BLOCK = 5, 15
#: Mainline lanes of every freeway.
LANES = 3
#: Position (m) of a block's first merge past the freeway's entry or the block's join, and
#: spacing (m) of the merges (the corridor's).
ENTRY_M, SEGMENT_M = 800.0, 1200.0
#: Distance (m) from a merge to the off-ramp after it.
OFF_RAMP_AFTER_M = 700.0
#: Distance (m) from a crossing to the diverge before it and to the join after it.
INTERCHANGE_M = 400.0
#: Length (m) of the lane a connector adds at its join before it ends.
JOIN_LANE_M = 300.0
#: Lateral distance (m) of each one-way freeway from its corridor's line.
MEDIAN_M = 20.0
#: Connector lanes and speed limit (m/s), as glendale's.
CONNECTOR_LANES, CONNECTOR_SPEED_MS = 1, 22.2
#: Range of on-ramp demands (veh/h).
RAMP_MIN_VEH_H, RAMP_MAX_VEH_H = 750.0, 1550.0
#: Number of off-ramps over which each origin spreads its demand.
DEST_SPAN = 10
#: Demand (veh/h) entering each freeway at its entry: a little below the through load
#: ``r (DEST_SPAN - 1) / 2`` (4950), as three lanes take at most about 4980 veh/h inserted at
#: the speed limit.
ENTRY_VEH_H = 4500.0
#: Share of the traffic bound past a crossing that turns right there.
TURN_SHARE = 0.2


@dataclass(frozen=True)
class MetroSize:
    """A grid size.

    Parameters
    ----------
    corridors : int
        G, the corridors each way (1 to :data:`MAX_CORRIDORS`).
    ramps_per_block : int
        K, the on-ramps a freeway has between two crossings (1 to :data:`MAX_RAMPS_PER_BLOCK`).

    Raises
    ------
    ConfigError
        If either is out of range.
    """

    corridors: int
    ramps_per_block: int

    def __post_init__(self) -> None:
        g, k = self.corridors, self.ramps_per_block
        if not (isinstance(g, int) and isinstance(k, int)):
            raise ConfigError(f"metro size needs integers G and K, got {g!r} and {k!r}")
        if not (1 <= g <= MAX_CORRIDORS and 1 <= k <= MAX_RAMPS_PER_BLOCK):
            raise ConfigError(
                f"metro:GxK needs 1 <= G <= {MAX_CORRIDORS} and 1 <= K <= "
                f"{MAX_RAMPS_PER_BLOCK}, got G = {g}, K = {k}"
            )

    @property
    def spec(self) -> str:
        """The normalised scenario spec (``"metro:4x12"``)."""
        return f"metro:{self.corridors}x{self.ramps_per_block}"

    @property
    def freeways(self) -> int:
        """Number of one-way freeways (4G)."""
        return 4 * self.corridors

    @property
    def interchanges(self) -> int:
        """Number of interchanges (G**2)."""
        return self.corridors**2

    @property
    def connectors(self) -> int:
        """Number of freeway-to-freeway connectors (4 G**2: four right turns each)."""
        return 4 * self.corridors**2

    @property
    def ramps_per_freeway(self) -> int:
        """On-ramps (= off-ramps) of each freeway ((G + 1) K)."""
        return (self.corridors + 1) * self.ramps_per_block

    @property
    def meters(self) -> int:
        """Metered on-ramps (= stations) of the network."""
        return self.freeways * self.ramps_per_freeway

    @property
    def spacing_m(self) -> float:
        """Distance between neighbouring crossings (m), S."""
        return 2 * INTERCHANGE_M + ENTRY_M + self.ramps_per_block * SEGMENT_M

    @property
    def first_crossing_m(self) -> float:
        """Position of each freeway's first crossing (m from its entry), A."""
        return self.spacing_m - INTERCHANGE_M

    @property
    def freeway_length_m(self) -> float:
        """Length of every freeway (m)."""
        return 2 * self.first_crossing_m + (self.corridors - 1) * self.spacing_m


#: Sizes by name: the spec ``metro`` is ``metro:large``.
NAMED_SIZES: dict[str, MetroSize] = {
    "small": MetroSize(2, 1),
    "large": MetroSize(4, 12),
}

_SPEC = re.compile(r"([0-9]{1,3})x([0-9]{1,3})")


def parse_size(arg: str) -> MetroSize:
    """The size a spec's argument names.

    Parameters
    ----------
    arg : str
        What follows ``metro:``: ``""`` (the large size), ``"small"``, ``"large"`` or ``"GxK"``.

    Raises
    ------
    ConfigError
        If ``arg`` is none of those or G or K is out of range.
    """
    if arg == "":
        return NAMED_SIZES["large"]
    if arg in NAMED_SIZES:
        return NAMED_SIZES[arg]
    match = _SPEC.fullmatch(arg)
    if match is None:
        raise ConfigError(
            f"metro size {arg!r} is not small, large or GxK (e.g. 4x12: G corridors each way, "
            f"K ramps a block)"
        )
    return MetroSize(int(match.group(1)), int(match.group(2)))


def freeway_names(size: MetroSize) -> tuple[str, ...]:
    """The freeways, in scenario order: ``EB1..EBG, WB1..WBG, NB1..NBG, SB1..SBG``."""
    g = range(1, size.corridors + 1)
    return tuple(f"{d}{n}" for d in ("EB", "WB", "NB", "SB") for n in g)


@dataclass(frozen=True)
class Interchange:
    """Where row ``row`` crosses column ``col``, and its four connectors' edge ids.

    Attributes
    ----------
    row, col : int
        1-based.
    connectors : tuple of (str, str, str)
        ``(edge, from freeway, to freeway)`` for each right turn.
    """

    row: int
    col: int
    connectors: tuple[tuple[str, str, str], ...]


def _turns(row: int, col: int) -> tuple[tuple[str, str], ...]:
    e, w, n, s = f"EB{row}", f"WB{row}", f"NB{col}", f"SB{col}"
    return ((e, s), (s, w), (w, n), (n, e))


def interchanges(size: MetroSize) -> tuple[Interchange, ...]:
    """Every interchange, row by row, with its connectors."""
    out = []
    for row in range(1, size.corridors + 1):
        for col in range(1, size.corridors + 1):
            conns = tuple((f"C_{a}_{b}", a, b) for a, b in _turns(row, col))
            out.append(Interchange(row, col, conns))
    return tuple(out)


def ramp_demand(freeway: int, i: int) -> float:
    """Demand (veh/h) of on-ramp ``i`` (1-based) of the ``freeway``-th freeway (0-based).

    Four levels spread over ``[RAMP_MIN_VEH_H, RAMP_MAX_VEH_H]`` in a fixed pattern, so that
    neighbouring ramps, and the same ramp on neighbouring freeways, differ.
    """
    step = (7 * i + 3 * freeway) % 4
    return RAMP_MIN_VEH_H + step * (RAMP_MAX_VEH_H - RAMP_MIN_VEH_H) / 3.0


def _crossing_order(size: MetroSize, fw: str) -> dict[int, int]:
    """For freeway ``fw``: the 1-based crossing number along it of each cross corridor."""
    g = size.corridors
    kind = fw[:2]
    if kind in ("EB", "NB"):
        return {x: x for x in range(1, g + 1)}
    return {x: g - x + 1 for x in range(1, g + 1)}


def _targets(size: MetroSize) -> dict[tuple[str, int], tuple[str, int]]:
    """``(freeway, crossing number along it) -> (freeway it turns onto, crossing number there)``."""
    out: dict[tuple[str, int], tuple[str, int]] = {}
    for ic in interchanges(size):
        for _, a, b in ic.connectors:
            cross_a = ic.col if a[:2] in ("EB", "WB") else ic.row
            cross_b = ic.col if b[:2] in ("EB", "WB") else ic.row
            out[(a, _crossing_order(size, a)[cross_a])] = (b, _crossing_order(size, b)[cross_b])
    return out


def _geometry(size: MetroSize, fw: str) -> tuple[tuple[float, float], float]:
    """Entry point (m) and heading (rad) of freeway ``fw``."""
    kind, n = fw[:2], int(fw[2:])
    line = size.first_crossing_m + (n - 1) * size.spacing_m
    end = size.freeway_length_m
    if kind == "EB":
        return (0.0, line - MEDIAN_M), 0.0
    if kind == "WB":
        return (end, line + MEDIAN_M), math.pi
    if kind == "NB":
        return (line + MEDIAN_M, 0.0), math.pi / 2
    return (line - MEDIAN_M, end), -math.pi / 2


def _merge_m(size: MetroSize, i: int) -> float:
    """Position (m) of on-ramp ``i``'s merge along its freeway."""
    block, k = divmod(i - 1, size.ramps_per_block)
    start = 0.0 if block == 0 else size.first_crossing_m + (block - 1) * size.spacing_m
    start += 0.0 if block == 0 else INTERCHANGE_M
    return start + ENTRY_M + k * SEGMENT_M


def _freeway(size: MetroSize, fw: str, targets: dict[tuple[str, int], tuple[str, int]]) -> Freeway:
    features: list[Feature] = []
    for i in range(1, size.ramps_per_freeway + 1):
        merge = _merge_m(size, i)
        features.append(
            OnRamp(merge, prefix=f"R_{fw}_{i}", loop_prefix=f"S_{fw}_{i}", tls=f"M_{fw}_{i}")
        )
        features.append(OffRamp(merge + OFF_RAMP_AFTER_M, edge=f"O_{fw}_{i}"))
    sources = {to: src for src, to in targets.items()}
    for j in range(1, size.corridors + 1):
        at = size.first_crossing_m + (j - 1) * size.spacing_m
        out_to = targets[(fw, j)][0]
        out = f"C_{fw}_{out_to}"
        features.append(Diverge(at - INTERCHANGE_M, f"{out}_from", out, CONNECTOR_LANES, LANES))
        into = f"C_{sources[(fw, j)][0]}_{fw}"
        features.append(Join(at + INTERCHANGE_M, f"{into}_to", into, CONNECTOR_LANES))
        features.append(Section(at + INTERCHANGE_M + JOIN_LANE_M, lanes=LANES))
    origin, heading = _geometry(size, fw)
    return Freeway(fw, origin, heading, size.freeway_length_m, LANES, tuple(features))


def _destination(
    size: MetroSize,
    fw: str,
    block: int,
    off: int,
    laid: dict[str, FreewayIds],
    targets: dict[tuple[str, int], tuple[str, int]],
) -> list[tuple[str, float]]:
    """Where traffic from block ``block`` of ``fw`` bound for its off-ramp ``off`` (1-based,
    past its last for its end) leaves: ``(edge, share)``, turning at the next crossing with
    :data:`TURN_SHARE` when ``off`` lies beyond it."""
    n = size.ramps_per_freeway
    k = size.ramps_per_block

    def edge(name: str, index: int) -> str:
        return laid[name].off_ramps[index - 1] if index <= n else laid[name].exit_edge

    stay = edge(fw, off)
    if block >= size.corridors or off <= (block + 1) * k:
        return [(stay, 1.0)]
    crossing = block + 1
    onto, there = targets[(fw, crossing)]
    turned = edge(onto, there * k + (off - crossing * k))
    return [(stay, 1.0 - TURN_SHARE), (turned, TURN_SHARE)]


def _flows(
    size: MetroSize,
    laid: dict[str, FreewayIds],
    targets: dict[tuple[str, int], tuple[str, int]],
) -> list[Flow]:
    k = size.ramps_per_block
    flows: list[Flow] = []
    for f, fw in enumerate(freeway_names(size)):
        ids = laid[fw]
        entry: dict[str, float] = defaultdict(float)
        weights = {off: DEST_SPAN - off for off in range(1, DEST_SPAN)}
        for off, weight in weights.items():
            for dest, share in _destination(size, fw, 0, off, laid, targets):
                entry[dest] += share * ENTRY_VEH_H * weight / sum(weights.values())
        flows += [Flow(f"{fw}__{dest}", ids.entry_edge, dest, rate) for dest, rate in entry.items()]
        for i, ramp in enumerate(ids.ramps, start=1):
            part = ramp_demand(f, i) / DEST_SPAN
            dests: dict[str, float] = defaultdict(float)
            for off in range(i, i + DEST_SPAN):
                for dest, share in _destination(size, fw, (i - 1) // k, off, laid, targets):
                    dests[dest] += share * part
            flows += [
                Flow(f"R_{fw}_{i}__{dest}", ramp.in_edge, dest, rate, RAMP_DEPART_SPEED)
                for dest, rate in dests.items()
            ]
    return flows


def design(size: MetroSize) -> Design:
    """The ``metro:GxK`` scenario.

    Parameters
    ----------
    size : MetroSize
        G corridors each way and K ramps a block.

    Returns
    -------
    Design
        Named by :attr:`MetroSize.spec`, stem ``metro``.
    """
    net = NetBuilder()
    targets = _targets(size)
    laid = {fw: lay_out(net, _freeway(size, fw, targets)) for fw in freeway_names(size)}
    for ic in interchanges(size):
        for conn, a, b in ic.connectors:
            shape, length = connector_curve(laid[a].anchors[conn], laid[b].anchors[conn])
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
    stations: list[Station] = []
    meters: list[Meter] = []
    loops: list[Loop] = []
    for fw in freeway_names(size):
        for i, ramp in enumerate(laid[fw].ramps, start=1):
            station = f"S_{fw}_{i}"
            stations.append(Station(station, tuple(loop.id for loop in ramp.loops)))
            loops.extend(ramp.loops)
            meter = f"M_{fw}_{i}"
            meters.append(
                Meter(
                    meter,
                    meter,
                    (ramp.stop_lane,),
                    ramp.queue_edges,
                    station,
                    ramp.queue_limit_veh,
                )
            )
    g, k = size.corridors, size.ramps_per_block
    return Design(
        name=size.spec,
        stem="metro",
        description=(
            f"Metropolitan grid: {g} x {g} corridors of one-way 3-lane freeway pairs meeting at "
            f"{size.interchanges} interchanges, {size.meters} metered on-ramps ({k} a block)"
        ),
        net=net.freeze(),
        flows=tuple(_flows(size, laid, targets)),
        loops=tuple(loops),
        stations=tuple(stations),
        meters=tuple(meters),
        control=Control(burn_in_s=600, duration_s=3600),
    )
