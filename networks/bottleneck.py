"""``bottleneck``: four closely spaced metered on-ramps with short storage upstream of a lane drop.

The textbook case for coordinated metering. Layout (m from the mainline entry; 3 lanes at
29.1 m/s)::

    ramp1 merges at 1000 (storage 700 m), ramp2 at 1600 (600 m), ramp3 at 2200 (500 m),
    ramp4 at 2800 (150 m); each with a 200 m acceleration lane and its station S<i> 250 m
    past the merge (signals M1..M4, loops S<i>_0..2)
    lane drop 3 -> 2 at 3400 (lane 0 ends), bottleneck station SB at 3550 (loops SB_0..1),
    end at 4600

Each ramp is fed from an arterial: a single-lane approach ``ramp<i>_art`` (100 m, 50 km/h)
shared by the ramp's traffic and the arterial's through traffic (400 veh/h), which turns off
onto ``ramp<i>_art_out`` just before the ramp. A ramp queue longer than the ramp spills back
onto the approach and blocks the through traffic: the storage is a real limit, and overrunning
it costs time spent on the arterial (it is in the network's TTS). A ramp's storage is its
``ramp<i>_in`` edge plus the 50 m stop-line approach; its ``queue_limit_veh`` is 60 % of that at
7.5 m per vehicle (60, 52, 44, 16 vehicles); the meter's queue also counts what waits on the
shared approach (as a queue detector on the arterial would). Each ramp also has a queue loop
``M<i>_queue`` 8 m into ``ramp<i>_in`` and a passage loop ``M<i>_passage`` 1 m before its stop
line: the queue its controllers read is estimated from those two (between them, so neither the
approach nor the insertion backlog, which no ramp loop sees). The ramp nearest the bottleneck has
the shortest storage and the highest demand, so it cannot hold the excess of the peak alone: at
its limit it must be helped by the ramps upstream, whose storage together can.

Demand (Poisson, veh/h, everything to the end): mainline 2500, ramps 400 / 450 / 550 / 850
(all below r_max = 1800), arterials 400 each, scaled over time by :data:`PROFILE`: 0.8 until
600 s (the burn-in), 0.95 until 1200 s (4510 veh/h at the drop: about what the two lanes carry
in free flow), 1.0 until 3000 s (4750 veh/h: the peak), then 0.6 until the end of the run at
4200 s.

Drivers: SUMO's passenger car with ``lcAssertive`` 2 (as every bundled scenario) and a maximum
acceleration of 1.5 m/s² instead of SUMO's 2.6. The lane drop's queue discharges at the rate
vehicles accelerate out of it, so a bounded acceleration is what makes the discharge lower than
the free-flow capacity (the capacity drop; with 2.6 m/s² SUMO shows almost none there). See
BENCHMARKS.md, "The bottleneck scenario", for the measured drop and the controllers.

:class:`BottleneckLayout` holds every number above; :func:`design` with a changed layout gives
the variants the tuning tried.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rampnet.common.errors import ConfigError

from .freeway import (
    RAMP_DEPART_SPEED,
    STATION_OFFSET_M,
    Detector,
    Freeway,
    OnRamp,
    Section,
    lay_out,
)
from .model import Control, Design, Edge, Flow, Loop, Meter, Node, Station
from .plain import NetBuilder

#: Demand over time: (start (s), factor on every flow) from each start to the next (or the end).
PROFILE: tuple[tuple[float, float], ...] = ((0.0, 0.8), (600.0, 0.95), (1200.0, 1.0), (3000.0, 0.6))
#: Vehicle-type attributes: SUMO's passenger car, assertive lane changes, bounded acceleration.
VTYPE_ATTRS: tuple[tuple[str, str], ...] = (
    ("vClass", "passenger"),
    ("lcAssertive", "2"),
    ("accel", "1.5"),
)
#: Station id of the loops just downstream of the lane drop.
BOTTLENECK_STATION = "SB"
#: Through demand (veh/h) of the arterial feeding each ramp, and its shared approach (m).
ARTERIAL_VEH_H = 400.0
ARTERIAL_M = 100.0
#: Speed limit (m/s) of the arterials (50 km/h).
ARTERIAL_SPEED_MS = 13.89
#: Edge priority of the arterials (below the ramps' and the mainline's).
ARTERIAL_PRIORITY = 1
#: Highest admissible ramp demand (veh/h): the scenario's r_max, so metering can always serve it.
MAX_RAMP_VEH_H = 1800.0


@dataclass(frozen=True)
class BottleneckLayout:
    """Geometry, demand and drivers of the ``bottleneck`` scenario (defaults: the bundled one).

    Parameters
    ----------
    ramp_pos_m : tuple of float, shape (m,)
        Merge positions (m from the entry), increasing.
    storage_m : tuple of float, shape (m,)
        Length (m) of each ramp's storage edge (the 50 m stop-line approach comes on top).
    ramp_veh_h : tuple of float, shape (m,)
        Peak demand of each ramp (veh/h), in (0, 1800).
    mainline_veh_h : float
        Peak mainline demand (veh/h).
    arterial_veh_h : float
        Peak through demand (veh/h) of the arterial each ramp is fed from, >= 0 (0: the ramp's
        traffic only): it shares the single-lane approach ``ramp<i>_art`` with the ramp's
        traffic and turns off just before the ramp, so a queue longer than the ramp blocks it.
    arterial_m : float
        Length (m) of that shared approach, > 0.
    lanes, drop_lanes : int
        Mainline lanes upstream and downstream of the lane drop.
    drop_m : float
        Lane-drop position (m), downstream of the last ramp's station.
    station_after_drop_m : float
        Distance (m) from the lane drop to the bottleneck station.
    length_m : float
        Freeway length (m).
    profile : tuple of (float, float)
        Demand factor over time: (start (s), factor >= 0), the first start 0, starts increasing.
    vtype_attrs : tuple of (str, str)
        SUMO vehicle-type attributes of every flow.
    burn_in_s, duration_s : int
        Burn-in and analysis window (s).

    Raises
    ------
    ConfigError
        If a value is out of range or the ramp tuples differ in length (the message names it).
    """

    ramp_pos_m: tuple[float, ...] = (1000.0, 1600.0, 2200.0, 2800.0)
    storage_m: tuple[float, ...] = (700.0, 600.0, 500.0, 150.0)
    ramp_veh_h: tuple[float, ...] = (400.0, 450.0, 550.0, 850.0)
    mainline_veh_h: float = 2500.0
    arterial_veh_h: float = ARTERIAL_VEH_H
    arterial_m: float = ARTERIAL_M
    lanes: int = 3
    drop_lanes: int = 2
    drop_m: float = 3400.0
    station_after_drop_m: float = 150.0
    length_m: float = 4600.0
    profile: tuple[tuple[float, float], ...] = PROFILE
    vtype_attrs: tuple[tuple[str, str], ...] = VTYPE_ATTRS
    burn_in_s: int = 600
    duration_s: int = 3600

    def __post_init__(self) -> None:
        m = len(self.ramp_pos_m)
        if m < 1 or len(self.storage_m) != m or len(self.ramp_veh_h) != m:
            raise ConfigError(
                "BottleneckLayout: ramp_pos_m, storage_m and ramp_veh_h need the same number "
                f"(>= 1) of entries, got {len(self.ramp_pos_m)}, {len(self.storage_m)}, "
                f"{len(self.ramp_veh_h)}"
            )
        if any(b <= a for a, b in zip(self.ramp_pos_m, self.ramp_pos_m[1:], strict=False)):
            raise ConfigError(f"BottleneckLayout: ramp_pos_m must increase, got {self.ramp_pos_m}")
        for name in ("storage_m", "ramp_veh_h"):
            values = getattr(self, name)
            if not all(math.isfinite(v) and v > 0 for v in values):
                raise ConfigError(f"BottleneckLayout: {name} must be positive, got {values}")
        if max(self.ramp_veh_h) >= MAX_RAMP_VEH_H:
            raise ConfigError(
                f"BottleneckLayout: ramp_veh_h must stay below r_max = {MAX_RAMP_VEH_H:g} veh/h, "
                f"got {self.ramp_veh_h}"
            )
        if not (math.isfinite(self.arterial_veh_h) and self.arterial_veh_h >= 0):
            raise ConfigError(
                f"BottleneckLayout: arterial_veh_h must be >= 0, got {self.arterial_veh_h!r}"
            )
        if not (math.isfinite(self.arterial_m) and self.arterial_m > 0):
            raise ConfigError(
                f"BottleneckLayout: arterial_m must be positive, got {self.arterial_m!r}"
            )
        if not (math.isfinite(self.mainline_veh_h) and self.mainline_veh_h > 0):
            raise ConfigError(
                f"BottleneckLayout: mainline_veh_h must be positive, got {self.mainline_veh_h!r}"
            )
        if not 1 <= self.drop_lanes < self.lanes:
            raise ConfigError(
                f"BottleneckLayout: need 1 <= drop_lanes < lanes, got drop_lanes = "
                f"{self.drop_lanes}, lanes = {self.lanes}"
            )
        last_station = self.ramp_pos_m[-1] + STATION_OFFSET_M
        if not self.drop_m > last_station:
            raise ConfigError(
                f"BottleneckLayout: drop_m = {self.drop_m} m must lie downstream of the last "
                f"ramp's station at {last_station} m"
            )
        if not 0 < self.station_after_drop_m < self.length_m - self.drop_m:
            raise ConfigError(
                f"BottleneckLayout: station_after_drop_m = {self.station_after_drop_m} m must "
                f"put the bottleneck station between the drop and the end ({self.length_m} m)"
            )
        starts = [t for t, _ in self.profile]
        end = self.burn_in_s + self.duration_s
        if (
            not starts
            or starts[0] != 0.0
            or any(b <= a for a, b in zip(starts, starts[1:], strict=False))
            or starts[-1] >= end
            or not all(math.isfinite(f) and f >= 0 for _, f in self.profile)
        ):
            raise ConfigError(
                "BottleneckLayout: profile must be (start s, factor >= 0) pairs starting at 0 s "
                f"with increasing starts before the end of the run ({end} s), got {self.profile}"
            )

    @property
    def peak_s(self) -> tuple[float, float]:
        """Start and end (s) of the profile's first period with the highest factor."""
        factors = [f for _, f in self.profile]
        k = factors.index(max(factors))
        end = (
            self.profile[k + 1][0]
            if k + 1 < len(self.profile)
            else self.burn_in_s + self.duration_s
        )
        return self.profile[k][0], float(end)


def _flows(
    layout: BottleneckLayout, entry: str, exit_edge: str, arterials: list[tuple[str, str]]
) -> tuple[Flow, ...]:
    """One flow per origin and profile period: mainline and ramps to the freeway's end, and
    each arterial's through traffic from its approach to its exit."""
    end = layout.burn_in_s + layout.duration_s
    flows = []
    starts = [t for t, _ in layout.profile]
    for k, (begin, factor) in enumerate(layout.profile):
        until = starts[k + 1] if k + 1 < len(starts) else float(end)
        if factor == 0:
            continue
        flows.append(
            Flow(f"main_p{k}", entry, exit_edge, layout.mainline_veh_h * factor,
                 begin_s=begin, end_s=until)
        )  # fmt: skip
        for i, ((edge, out), veh_h) in enumerate(zip(arterials, layout.ramp_veh_h, strict=True), 1):
            flows.append(
                Flow(f"ramp{i}_p{k}", edge, exit_edge, veh_h * factor, RAMP_DEPART_SPEED,
                     begin_s=begin, end_s=until)
            )  # fmt: skip
            if layout.arterial_veh_h > 0:
                flows.append(
                    Flow(f"art{i}_p{k}", edge, out, layout.arterial_veh_h * factor,
                         RAMP_DEPART_SPEED, begin_s=begin, end_s=until)
                )  # fmt: skip
    return tuple(flows)


def _add_arterial(net: NetBuilder, ramp_in: str, prefix: str, length_m: float) -> tuple[str, str]:
    """The arterial a ramp is fed from: a single-lane approach ``<prefix>_art`` into the ramp's
    first node, where the ramp's traffic goes on up the ramp and the through traffic turns off
    onto ``<prefix>_art_out``. Returns (approach, exit) edge ids."""
    start = f"{prefix}_n0"
    x, y = net.position(start)
    up, off = f"{prefix}_art_n0", f"{prefix}_art_n1"
    net.node(Node(up, round(x - length_m, 2), y))
    net.node(Node(off, round(x + 60.0, 2), round(y - 80.0, 2)))
    approach, out = f"{prefix}_art", f"{prefix}_art_out"
    net.edge(Edge(approach, up, start, 1, ARTERIAL_SPEED_MS, length_m, ARTERIAL_PRIORITY))
    net.edge(Edge(out, start, off, 1, ARTERIAL_SPEED_MS, 100.0, ARTERIAL_PRIORITY))
    net.connect(approach, 0, ramp_in, 0)
    net.connect(approach, 0, out, 0)
    return approach, out


def design(layout: BottleneckLayout | None = None) -> Design:
    """The ``bottleneck`` scenario (or a variant of it).

    Parameters
    ----------
    layout : BottleneckLayout, optional
        Geometry, demand and drivers; the bundled scenario's by default.
    """
    layout = BottleneckLayout() if layout is None else layout
    features: list[OnRamp | Section | Detector] = [
        OnRamp(pos, prefix=f"ramp{i}", loop_prefix=f"S{i}", tls=f"M{i}", storage_m=storage)
        for i, (pos, storage) in enumerate(zip(layout.ramp_pos_m, layout.storage_m, strict=True), 1)
    ]
    features.append(Section(layout.drop_m, lanes=layout.drop_lanes))
    features.append(Detector(layout.drop_m + layout.station_after_drop_m, BOTTLENECK_STATION))
    net = NetBuilder()
    ids = lay_out(
        net, Freeway("main", (0.0, 0.0), 0.0, layout.length_m, layout.lanes, tuple(features))
    )
    stations: list[Station] = []
    meters: list[Meter] = []
    loops: list[Loop] = []
    arterials = [_add_arterial(net, ramp.in_edge, f"ramp{i}", layout.arterial_m)
                 for i, ramp in enumerate(ids.ramps, start=1)]  # fmt: skip
    for i, (ramp, (approach, _)) in enumerate(zip(ids.ramps, arterials, strict=True), start=1):
        stations.append(Station(f"S{i}", tuple(loop.id for loop in ramp.loops)))
        # The queue counts what waits on the shared approach too (as a queue detector at the
        # arterial would); the limit stays the ramp's own storage.
        queue_loop, passage_loop = ramp.queue_loops(f"M{i}")
        meters.append(
            Meter(f"M{i}", f"M{i}", (ramp.stop_lane,), (approach, *ramp.queue_edges), f"S{i}",
                  ramp.queue_limit_veh, queue_loop.id, passage_loop.id)
        )  # fmt: skip
        loops.extend(ramp.loops)
        loops.extend((queue_loop, passage_loop))
    (bottleneck_loops,) = ids.detectors
    stations.append(Station(BOTTLENECK_STATION, tuple(loop.id for loop in bottleneck_loops)))
    loops.extend(bottleneck_loops)
    m = len(ids.ramps)
    return Design(
        name="bottleneck",
        stem="bottleneck",
        description=(
            f"A {layout.lanes}-lane freeway, {m} closely spaced metered on-ramps with short "
            f"storage, a lane drop to {layout.drop_lanes} lanes downstream with station "
            f"{BOTTLENECK_STATION}"
        ),
        net=net.freeze(),
        flows=_flows(layout, ids.entry_edge, ids.exit_edge, arterials),
        loops=tuple(loops),
        stations=tuple(stations),
        meters=tuple(meters),
        control=Control(burn_in_s=layout.burn_in_s, duration_s=layout.duration_s),
        vtype_attrs=layout.vtype_attrs,
    )
