"""``glendale:day``: the ``glendale`` network over 4.5 simulated hours with a peak.

The network, stations, meters and control settings of :mod:`rampnet.networks.glendale`; its demand
(mainline entries 3250 / 3400 / 4200 veh/h, every on-ramp 2000 veh/h, "today's demand") scaled
per period by :data:`DAY_PROFILE` through :func:`rampnet.networks.demand_profile.apply_profile`:

=============  ========  ========  ======  ==============================
from (h:mm)    length    mainline  ramps
=============  ========  ========  ======  ==============================
0:00           30 min    1.00      1.00    burn-in (meters dark)
0:30           30 min    1.00      1.00    today's demand
1:00           30 min    1.05      1.10    rising
1:30           60 min    1.10      1.20    the peak
2:30           30 min    1.05      1.10    falling
3:00           30 min    0.90      0.80    below today's
3:30           60 min    0.70      0.50    the evening
=============  ========  ========  ======  ==============================

Burn-in 30 min, analysis window 4 h (to 4:30). Mainline factors apply to every flow entering
at a freeway's first edge (to its end, through the next connector or to an off-ramp), ramp
factors to every flow entering at an on-ramp, the two unmetered ones included. At the peak the
network is offered 11 935 veh/h on the mainline entries and 19 200 veh/h on the eight ramps
(2400 each, above ``r_max`` = 1800); in the last hour 7595 and 8000 (1000 per ramp).
"""

from __future__ import annotations

from . import glendale
from .demand_profile import DemandProfile, apply_profile
from .model import Design

#: The day: (duration (s), mainline factor, ramp factor) per period, from 0 s.
DAY_ROWS: tuple[tuple[int, float, float], ...] = (
    (1800, 1.0, 1.0),
    (1800, 1.0, 1.0),
    (1800, 1.05, 1.1),
    (3600, 1.1, 1.2),
    (1800, 1.05, 1.1),
    (1800, 0.9, 0.8),
    (3600, 0.7, 0.5),
)
DAY_PROFILE = DemandProfile.from_rows(DAY_ROWS)
#: Burn-in (s): the first period, at today's demand.
BURN_IN_S = 1800


def design() -> Design:
    """The ``glendale:day`` scenario."""
    return apply_profile(
        glendale.design(start="dark"),
        DAY_PROFILE,
        burn_in_s=BURN_IN_S,
        name="glendale:day",
        description=(
            "Glendale case study over a day: 30 min burn-in, then 4 h with mainline and ramp "
            "demand rising into a peak (1.1x mainline, 1.2x ramps for an hour) and falling back"
        ),
    )
