"""``glendale:storage``: the ``glendale`` network with on-ramp demands the meters can serve.

The network, stations, meters, mainline demand and start (``burn_in = "alinea"``) of
:mod:`rampnet.networks.glendale`; only the eight on-ramps' demand differs. In the study's
``glendale`` every on-ramp brings 2000 veh/h, above r_max = 1800 veh/h: every metered ramp's
queue grows all hour whatever its meter does, so no controller can hold a storage or a wait
limit there. Here every on-ramp's demand lies in [r_min, r_max) (:data:`RAMP_VEH_H`, veh/h),
split as in ``glendale`` (half to its own freeway's end, half through the next connector):

=============  =====  ======================================================
ramp           veh/h
=============  =====  ======================================================
CA-134E #1      800   metered
CA-134E #2      800   metered
CA-134E #3      950   metered; its queue outgrows its storage under ALINEA
CA-2S #1       1200   metered
CA-2S #2       1200   metered
CA-2S #3        600   not metered
I-5N #1         900   not metered
I-5N #2        1000   metered; its queue outgrows its storage under ALINEA
=============  =====  ======================================================

Storage. Each metered ramp keeps ``glendale``'s: a 400 m storage edge plus the 50 m stop-line
approach, 60 vehicles at 7.5 m each, of which the queue limit ``queue_limit_veh`` (what the
queue override, HERO and the MPC hold, and what the evaluation divides the queue by) is 60 %:
36 vehicles. That is a real ramp's length, and short enough to bind: a ramp held at r_min =
200 veh/h fills it in 3 to 4 minutes at these demands.

Where the demands come from (SUMO seed 401; BENCHMARKS.md, "A glendale variant where the limits
can be held"). Every metered ramp is at most 1200 veh/h = 2/3 of r_max: at r_max a queue at its
limit (36 vehicles) then empties within the 240 s wait limit (36 veh / 600 veh/h = 216 s). At
1200 veh/h on every ramp, two things stop r_max from clearing the queues: I-5N OR #2's merge
took only about 1000 veh/h even at r_max once I-5 N had loaded up behind the unmetered I-5N #1,
and CA-2 S, where the 134E connector's two lanes merge into four (2.0 to 2.3 km), discharged
about 5400 veh/h once congested (CA-2S #1's flow less its ramp's) against a demand above it: its
queue spilled back through the connector onto CA-134 E, and there even ALINEA with the queue
override could not hold CA-134E #3 or I-5N #2 over the hour. With the CA-134 E ramps at 2100 or
2250 veh/h together instead (that join offered 5235 or 5310 veh/h) no station reached the 15 %
target all hour: every meter sat at r_max and storage never bound. The figures above lie between:
the join is offered 5460 veh/h (4185 from the mainlines, half of the CA-134 E ramps' 2550), and
I-5 N 300 veh/h less than at 1200 / 1200 on its two ramps. Over the study's window ALINEA then
lets CA-134E OR #3 and I-5N OR #2 queue 133 and 69 vehicles (3.7 and 1.9 times their storage,
insertion backlog included), while ALINEA with the queue override keeps every vehicle within the
wait limit and the queues at 44 and 30 vehicles. One seed: the demands sit near the join's
capacity, and other seeds may break it down harder or not at all.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from rampnet.common.checks import config_real
from rampnet.common.errors import ConfigError

from . import glendale
from .model import Design, Flow

__all__ = ["NAME", "RAMP_VEH_H", "design", "ramp_demand_veh_h"]

#: Scenario name.
NAME = "glendale:storage"
#: Demand (veh/h) of each on-ramp (``ramp_<fw>_<n>``); where the figures come from: the module
#: docstring.
RAMP_VEH_H: dict[str, float] = {
    "ramp_134E_1": 800.0,
    "ramp_134E_2": 800.0,
    "ramp_134E_3": 950.0,
    "ramp_2S_1": 1200.0,
    "ramp_2S_2": 1200.0,
    "ramp_2S_3": 600.0,  # not metered
    "ramp_5N_1": 900.0,  # not metered
    "ramp_5N_2": 1000.0,
}


def _ramp_of(flow: Flow) -> str | None:
    """The on-ramp (``ramp_<fw>_<n>``) a flow enters on, or None for a mainline flow."""
    if flow.from_edge.startswith("ramp_") and flow.from_edge.endswith("_in"):
        return flow.from_edge[: -len("_in")]
    return None


def ramp_demand_veh_h(design: Design) -> dict[str, float]:
    """Each on-ramp's demand in a glendale design (veh/h): the sum of its flows.

    Parameters
    ----------
    design : Design
        ``glendale`` or a variant of it.

    Returns
    -------
    dict of str to float
        ``ramp_<fw>_<n>`` -> veh/h, in the order of the design's flows.
    """
    out: dict[str, float] = {}
    for flow in design.flows:
        ramp = _ramp_of(flow)
        if ramp is not None:
            out[ramp] = out.get(ramp, 0.0) + flow.veh_per_h
    return out


def design(ramp_veh_h: Mapping[str, float] | None = None) -> Design:
    """The ``glendale:storage`` scenario.

    Parameters
    ----------
    ramp_veh_h : mapping of str to float, optional
        Demand of each on-ramp (``ramp_<fw>_<n>`` -> veh/h), every one of glendale's eight, each
        at least r_min and below r_max of the scenario's control settings (200 and 1800 veh/h);
        default :data:`RAMP_VEH_H`, the bundled scenario's.

    Returns
    -------
    Design
        ``glendale`` with these ramp demands, named ``glendale:storage``.

    Raises
    ------
    ConfigError
        If a ramp is missing or unknown, or a demand is not a finite number in [r_min, r_max)
        (the message names the ramp and the value).
    """
    base = glendale.design(start="alinea")
    demand = dict(RAMP_VEH_H if ramp_veh_h is None else ramp_veh_h)
    ramps = set(ramp_demand_veh_h(base))
    if set(demand) != ramps:
        raise ConfigError(
            f"glendale_storage.design.ramp_veh_h must give every on-ramp of glendale "
            f"({sorted(ramps)}), got {sorted(demand)}"
        )
    control = base.control
    for ramp, value in demand.items():
        rate = config_real("glendale_storage.design", f"ramp_veh_h[{ramp!r}]", value)
        if not control.r_min_veh_h <= rate < control.r_max_veh_h:
            raise ConfigError(
                f"glendale_storage.design.ramp_veh_h[{ramp!r}] must be in [r_min, r_max) = "
                f"[{control.r_min_veh_h}, {control.r_max_veh_h}) veh/h so that r_max can "
                f"clear the ramp's queue, got {value!r}"
            )
    # each ramp flow keeps its share of the ramp's demand (half stays, half takes the connector)
    flows = []
    for flow in base.flows:
        origin = _ramp_of(flow)
        if origin is not None:
            share = flow.veh_per_h / glendale.RAMP_VEH_H
            flow = dataclasses.replace(flow, veh_per_h=float(demand[origin]) * share)
        flows.append(flow)
    return dataclasses.replace(
        base,
        name=NAME,
        description=(
            "Glendale case study with on-ramp demands inside the meters' range (600 to 1200 "
            "veh/h): ramp queues outgrow their storage under ALINEA, and r_max can clear them"
        ),
        flows=tuple(flows),
    )
