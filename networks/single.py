"""``single``: one 3-lane freeway, one metered single-lane on-ramp, one detector station.

Layout (m from the mainline entry; 3 lanes at 29.1 m/s unless noted)::

    main_0 (0-1000) -> merge -> main_1 (1000-1200, 4 lanes: acceleration lane)
    -> main_2 (1200-1700, station S1 at 1250) -> main_3 (1700-2300, 11 m/s) -> main_4 (2300-3000)
    ramp_in (400 m) -> ramp_meter (50 m) -> signal M1 -> ramp_merge (40 m) -> merge

The meter's queue loop ``M1_queue`` sits 8 m into ``ramp_in``, its passage loop ``M1_passage``
1 m before the stop line (:meth:`~rampnet.networks.freeway.RampIds.queue_loops`).

``main_3`` is the bottleneck: a speed-restricted stretch (a curve, say) that carries about
5050 veh/h. A station downstream of a merge bottleneck only ever sees traffic discharging from
it (about 11 % occupancy at capacity in SUMO), so it is a bottleneck downstream of the station
that makes the station's occupancy respond to the ramp's inflow, as ALINEA assumes. Demand
3900 + 1400 veh/h exceeds it: with the meter dark the queue from ``main_3`` spills back over S1
(occupancy about 28-29 % over the last 15 min, seeds 1-8); with the meter at 600 veh/h S1 stays
at 11-15 % and a standing queue fills the ramp, which then discharges 600 veh/h.

Variant ``merge`` (``single:merge``) puts signal ``M1`` at the merge node itself (so it also
controls the three mainline links) and drops ``ramp_merge``: ``ramp_meter`` (90 m) ends at the
merge. Ids are the same otherwise.

Variant ``jam`` (``single:jam``) makes the bottleneck a lane drop to one lane: the queue it
backs up over S1 stops and goes, so vehicles stand on the loops for whole seconds (S1's loops
read up to about 80 % occupancy in SUMO's E1 output). It is the test case for reading occupancy
as SUMO's detector output does.
"""

from __future__ import annotations

from .freeway import MAINLINE_SPEED_MS, RAMP_DEPART_SPEED, Freeway, OnRamp, Section, lay_out
from .model import Control, Design, Flow, Meter, Station
from .plain import NetBuilder

#: Mainline demand (veh/h).
MAINLINE_VEH_H = 3900.0
#: On-ramp demand (veh/h).
RAMP_VEH_H = 1400.0
#: Merge position and freeway length (m).
MERGE_M, LENGTH_M = 1000.0, 3000.0
#: The bottleneck: start and end (m) and speed limit (m/s).
BOTTLENECK_M, BOTTLENECK_END_M, BOTTLENECK_SPEED_MS = 1700.0, 2300.0, 11.0

VARIANTS = ("", "merge", "jam")


def design(variant: str = "") -> Design:
    """The ``single`` scenario, or its variant ``single:merge`` or ``single:jam``.

    Parameters
    ----------
    variant : str
        ``""`` (signal on the ramp), ``"merge"`` (signal at the merge node) or ``"jam"``
        (bottleneck a lane drop to one lane).
    """
    if variant not in VARIANTS:
        raise ValueError(f"unknown single variant {variant!r}")
    at_merge = variant == "merge"
    jam = variant == "jam"
    net = NetBuilder()
    ramp = OnRamp(MERGE_M, prefix="ramp", loop_prefix="S1", tls="M1", tls_at_merge=at_merge)
    features = (
        ramp,
        Section(BOTTLENECK_M, lanes=1 if jam else None, speed_ms=BOTTLENECK_SPEED_MS),
        Section(BOTTLENECK_END_M, speed_ms=MAINLINE_SPEED_MS),
    )
    ids = lay_out(net, Freeway("main", (0.0, 0.0), 0.0, LENGTH_M, 3, features))
    (r,) = ids.ramps
    station = Station("S1", tuple(loop.id for loop in r.loops))
    queue_loop, passage_loop = r.queue_loops("M1")
    meter = Meter("M1", "M1", (r.stop_lane,), r.queue_edges, "S1", r.queue_limit_veh,
                  queue_loop.id, passage_loop.id)  # fmt: skip
    where = "at the merge node" if at_merge else "on the ramp"
    if jam:
        where += ", a lane drop to one lane downstream"
    return Design(
        name=f"single:{variant}" if variant else "single",
        stem="single",
        description=(f"One 3-lane freeway, one metered on-ramp (signal {where}), one station"),
        net=net.freeze(),
        flows=(
            Flow("main", ids.entry_edge, ids.exit_edge, MAINLINE_VEH_H),
            Flow("ramp", r.in_edge, ids.exit_edge, RAMP_VEH_H, RAMP_DEPART_SPEED),
        ),
        loops=(*r.loops, queue_loop, passage_loop),
        stations=(station,),
        meters=(meter,),
        control=Control(burn_in_s=360, duration_s=1800),
    )
