"""``single``: one 3-lane freeway, one metered single-lane on-ramp, one detector station.

Layout (m from the mainline entry)::

    main_0 (0-1000, 3 lanes) -> merge -> main_1 (acceleration lane, 4 lanes, 1000-1200)
    -> main_2 (3 lanes, 1200-2500, station S1 at 1250)
    ramp_in (400 m) -> ramp_meter (50 m) -> signal M1 -> ramp_merge (40 m) -> merge

Variant ``merge`` (``single:merge``) puts signal ``M1`` at the merge node itself (so it also
controls the three mainline links) and drops ``ramp_merge``: ``ramp_meter`` (90 m) ends at the
merge. Ids are the same otherwise.
"""

from __future__ import annotations

from .freeway import Freeway, OnRamp, lay_out
from .model import Control, Design, Flow, Meter, Station
from .plain import NetBuilder

#: Mainline demand (veh/h).
MAINLINE_VEH_H = 4300.0
#: On-ramp demand (veh/h).
RAMP_VEH_H = 1100.0
#: Merge position and freeway length (m).
MERGE_M, LENGTH_M = 1000.0, 2500.0

VARIANTS = ("", "merge")


def design(variant: str = "") -> Design:
    """The ``single`` scenario, or ``single:merge`` with ``variant="merge"``.

    Parameters
    ----------
    variant : str
        ``""`` (signal on the ramp) or ``"merge"`` (signal at the merge node).
    """
    if variant not in VARIANTS:
        raise ValueError(f"unknown single variant {variant!r}")
    at_merge = variant == "merge"
    net = NetBuilder()
    ramp = OnRamp(MERGE_M, prefix="ramp", loop_prefix="S1", tls="M1", tls_at_merge=at_merge)
    ids = lay_out(net, Freeway("main", (0.0, 0.0), 0.0, LENGTH_M, 3, (ramp,)))
    (r,) = ids.ramps
    station = Station("S1", tuple(loop.id for loop in r.loops))
    meter = Meter("M1", "M1", (r.stop_lane,), r.queue_edges, "S1", r.queue_limit_veh)
    where = "at the merge node" if at_merge else "on the ramp"
    return Design(
        name="single:merge" if at_merge else "single",
        stem="single",
        description=(
            f"One 3-lane freeway, one metered on-ramp (signal {where}), one station"
        ),
        net=net.freeze(),
        flows=(
            Flow("main", ids.entry_edge, ids.exit_edge, MAINLINE_VEH_H),
            Flow("ramp", r.in_edge, ids.exit_edge, RAMP_VEH_H),
        ),
        loops=r.loops,
        stations=(station,),
        meters=(meter,),
        control=Control(burn_in_s=300, duration_s=1800),
    )
