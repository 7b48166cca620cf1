"""``glendale:morning``: the glendale network's morning shoulder, with meters that run when needed.

The network, stations and meters of :mod:`rampnet.networks.glendale`; its demand ("today's":
mainline entries 3250 / 3400 / 4200 veh/h, every on-ramp 2000 veh/h) scaled per period by
:data:`MORNING_PROFILE` (:func:`rampnet.networks.demand_profile.apply_profile`):

=============  ========  ========  ======  ==============================
from (h:mm)    length    mainline  ramps
=============  ========  ========  ======  ==============================
0:00           30 min    0.50      0.40    burn-in
0:30           60 min    0.50      0.40    the free-flow hour
1:30           30 min    0.80      0.80    rising
2:00           30 min    1.00      1.00    today's demand
=============  ========  ========  ======  ==============================

Burn-in 30 min, analysis window 2 h. Its meters run only when needed
(``activation = "occupancy"``): dark until their zone's occupancy reaches
:data:`ACTIVATION_ON_PCT`, below the 15 % target so that a meter switches on before its station
passes the target, and dark again below :data:`ACTIVATION_OFF_PCT`.

A meter's zone is its own station and the next station downstream on its freeway, if there is
one (``activation_stations``; :func:`with_zones`, from
:func:`rampnet.networks.glendale.next_station_downstream`): its reading is the larger of the
two. Why: a queue that spills back from downstream reaches the next station first. With its own
station alone (ALINEA, seed 1; BENCHMARKS.md, "glendale:morning") CA-2S OR #2 switched on an
interval late: its station read 10.9 % and then 29.4 % within one 120 s interval, the wave of
the CA-2 S bottleneck's queue arriving from downstream, which the station at the unmetered
CA-2S #3 sees first. Minnesota's stratified zone metering likewise looks at several stations
downstream. The last metered ramp of CA-134 E and of I-5 N has no station downstream on its own
freeway and keeps its own alone.

Why not ``glendale:day``: that day has no free-flow hour. Its burn-in is today's demand, which
breaks glendale's mainline down within the half hour, and the insertion backlog of its peak
(about 32 000 vehicles, ALINEA, seed 1) keeps every ramp discharging through its evening
(mean station occupancy 18.6 %; BENCHMARKS.md, "A long day"). A morning shoulder is where a real
freeway's meters are dark: in the free-flow hour glendale's mainline entries carry 1625 / 1700 /
2100 veh/h and every on-ramp 800 veh/h, half of ``glendale:day``'s evening on the ramps.
"""

from __future__ import annotations

import dataclasses

from . import glendale
from .demand_profile import DemandProfile, apply_profile
from .model import Design

__all__ = [
    "ACTIVATION_OFF_PCT",
    "ACTIVATION_ON_PCT",
    "MORNING_PROFILE",
    "NAME",
    "design",
    "with_zones",
]

#: Scenario name.
NAME = "glendale:morning"
#: The morning: (duration (s), mainline factor, ramp factor) per period, from 0 s.
MORNING_ROWS: tuple[tuple[int, float, float], ...] = (
    (1800, 0.5, 0.4),
    (3600, 0.5, 0.4),
    (1800, 0.8, 0.8),
    (1800, 1.0, 1.0),
)
MORNING_PROFILE = DemandProfile.from_rows(MORNING_ROWS)
#: Burn-in (s): the first period.
BURN_IN_S = 1800
#: A dark meter switches on when its zone's occupancy over an interval reaches this (%).
ACTIVATION_ON_PCT = 12.0
#: A running meter goes dark when its zone's occupancy falls below this (%).
ACTIVATION_OFF_PCT = 8.0


def with_zones(base: Design) -> Design:
    """``base`` with each meter's ``activation_stations`` the next station downstream.

    Parameters
    ----------
    base : Design
        A design with glendale's stations and meters.

    Returns
    -------
    Design
        The same design; a meter whose station has a next one downstream on its freeway
        (:func:`rampnet.networks.glendale.next_station_downstream`) lists it, the others none.
    """
    downstream = glendale.next_station_downstream()
    meters = tuple(
        dataclasses.replace(m, activation_stations=(downstream[m.station],))
        if m.station in downstream
        else m
        for m in base.meters
    )
    return dataclasses.replace(base, meters=meters)


def design() -> Design:
    """The ``glendale:morning`` scenario."""
    shoulder = apply_profile(
        glendale.design(start="dark"),
        MORNING_PROFILE,
        burn_in_s=BURN_IN_S,
        name=NAME,
        description=(
            "Glendale's morning shoulder: 30 min burn-in and an hour of free flow (0.5x mainline, "
            "0.4x ramps), then rising into today's demand; meters dark until their station or "
            f"the next one downstream reaches {ACTIVATION_ON_PCT:g} % occupancy, dark again "
            f"below {ACTIVATION_OFF_PCT:g} %"
        ),
    )
    control = dataclasses.replace(shoulder.control, activation="occupancy",
                                  activation_on=ACTIVATION_ON_PCT,
                                  activation_off=ACTIVATION_OFF_PCT)  # fmt: skip
    return with_zones(dataclasses.replace(shoulder, control=control))
