"""HERO: heuristic ramp-metering coordination over chains of ramps along a freeway.

After Papamichail & Papageorgiou, "Traffic-responsive linked ramp-metering control", IEEE T-ITS
9(1), 2008, and Papamichail, Papageorgiou, Vong & Gaffney, "Heuristic ramp-metering coordination
strategy implemented at Monash Freeway, Australia", TRR 2178, 2010. Every ramp runs ALINEA with
queue control; a ramp whose queue fills while its mainline is near critical becomes a *master*
and recruits the ramps upstream of it on its freeway as *slaves*, which hold vehicles back to
store them on their own ramps and so relieve the master.

One step, for every ramp i with control interval T (s), queue w_i (veh: on the ramp plus waiting
to be inserted), storage w_max,i (veh), downstream occupancy o_i (%), target ô_i (%), the rate
r_i(k-1) last applied (veh/h) and the flow q_i its meter served over the interval (veh/h):

1. Local layer (every ramp, always):

   - ALINEA: r_A,i = r_i(k-1) + K_R (ô_i - o_i), clipped to the bounds;
   - ramp demand by vehicle conservation: d̂_i = q_i + (w_i(k) - w_i(k-1)) * 3600 / T
     (d̂_i = q_i on the first step, or after a step whose queue was unusable);
   - queue control (keeps the queue within its storage):
     r_Q,i = (w_i - w_max,i) * 3600 / T + d̂_i, see
     :func:`rampnet.agents.queue_override.queue_control_rate`; with a wait limit W_i (s) it is
     raised to r_w,i = w_i * 3600 / W_i where that is higher (every vehicle queued now passes
     within W_i), the floor of every role below;
   - local rate r_L,i = max(r_A,i, r_Q,i), clipped.

2. Masters (relative queue ρ_i = w_i / w_max,i): a ramp that was not a slave in the last step
   becomes a master when ρ_i >= ``activation_queue_share`` and o_i >=
   ``activation_occupancy_share`` x ô_i (its mainline is near critical, so ALINEA cannot let the
   queue drain). A master stays one while ρ_i >= ``deactivation_queue_share`` (hysteresis) and
   is released below it. A master applies its local rate r_L,i: the relief comes from upstream.

3. Recruitment, per chain, masters from downstream to upstream: the ramp just upstream of a
   master becomes its slave; the cluster extends to the next ramp upstream only while the ramp
   just recruited is itself filling (ρ_j >= ``activation_queue_share``), and stops at the chain's
   start, at another master, at ``max_slaves`` slaves, or at a ramp whose information is
   missing (which is not recruited). Each slave j gets the minimum queue
   w_min,j = min(ρ_i, 1) x w_max,j (the master's relative queue, so the cluster's storage fills
   evenly) and applies r_j = max(r_Q,j, min(r_A,j, r_Qmin,j)), clipped, with
   r_Qmin,j = (w_j - w_min,j) * 3600 / T + d̂_j: it holds vehicles back until its queue reaches
   w_min,j (unless its own ALINEA already asks for less), never beyond its storage.

A ramp whose occupancy, queue or served flow is missing or unusable (NaN, infinite, negative, or
no reading at all) takes no part in coordination: it falls back to ALINEA (holding the last
applied rate if its occupancy is the bad value; with queue control if its queue and served flow
are good) and the decision's note names the bad values. A master whose upstream neighbour is
such a ramp cannot recruit past it and says so in its note.

Defaults: K_R = 70 veh/h/% is the study's ALINEA gain. The papers give the master's
activation and deactivation as thresholds on the relative queue with hysteresis, and the
mainline condition as occupancy near critical; their numeric values are site parameters, tuned
per site, so the defaults here (activation at 30 % of storage, release below 15 %, mainline at
90 % of ô or more) are this project's choices, not numbers from the papers.

The law is a pure function of the readings and a :class:`HeroMemory` (:func:`hero_step`), so
the same code can run in-process (:class:`Hero` keeps the memory) or in a coordinator process
that receives the whole network's state each step. No SUMO, no ``sim`` import.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from numbers import Integral
from typing import TYPE_CHECKING

from rampnet.agents.laws import check_applied_rate, field_problem
from rampnet.agents.queue_override import queue_control_rate, wait_limit_rate
from rampnet.common.checks import config_positive, config_real
from rampnet.common.errors import ConfigError, MeasurementError
from rampnet.common.rates import RateBounds

__all__ = [
    "ROLES",
    "Hero",
    "HeroConfig",
    "HeroDecision",
    "HeroMemory",
    "HeroParams",
    "RampReading",
    "hero_readings",
    "hero_step",
]

#: What a ramp does in a HERO step: ``master``, ``slave``, ``alinea`` (local layer only) or
#: ``fallback`` (its information is missing: plain ALINEA, no coordination).
ROLES: tuple[str, ...] = ("master", "slave", "alinea", "fallback")

if TYPE_CHECKING:
    import numpy as np


def _share(owner: str, name: str, value: object, *, upper: float) -> float:
    result = config_real(owner, name, value)
    if not 0.0 < result <= upper:
        raise ConfigError(f"{owner}.{name} must be in (0, {upper:g}], got {result!r}")
    return result


@dataclass(frozen=True)
class HeroParams:
    """Gains and thresholds of HERO (see the module docstring for where they come from).

    Parameters
    ----------
    k_r : float, default 70.0
        ALINEA gain K_R of every ramp (veh/h per % occupancy), > 0.
    activation_queue_share : float, default 0.3
        A ramp becomes a master when its queue reaches this share of its storage (0, 1]; a slave
        lets the cluster extend upstream once its own queue reaches it.
    deactivation_queue_share : float, default 0.15
        A master is released when its queue falls below this share of its storage; in
        (0, ``activation_queue_share``).
    activation_occupancy_share : float, default 0.9
        A ramp becomes a master only if its downstream occupancy is also at least this multiple
        of its target ô; in (0, 2].
    max_slaves : int or None, default None
        Most slaves one master may recruit (>= 1); None: up to the start of its chain.

    Raises
    ------
    ConfigError
        If a value is not finite or out of its range.
    """

    k_r: float = 70.0
    activation_queue_share: float = 0.3
    deactivation_queue_share: float = 0.15
    activation_occupancy_share: float = 0.9
    max_slaves: int | None = None

    def __post_init__(self) -> None:
        owner = "HeroParams"
        object.__setattr__(self, "k_r", config_positive(owner, "k_r", self.k_r))
        act = _share(owner, "activation_queue_share", self.activation_queue_share, upper=1.0)
        deact = _share(owner, "deactivation_queue_share", self.deactivation_queue_share, upper=1.0)
        if deact >= act:
            raise ConfigError(
                f"{owner}.deactivation_queue_share ({deact!r}) must be below "
                f"activation_queue_share ({act!r})"
            )
        occ = _share(
            owner, "activation_occupancy_share", self.activation_occupancy_share, upper=2.0
        )
        object.__setattr__(self, "activation_queue_share", act)
        object.__setattr__(self, "deactivation_queue_share", deact)
        object.__setattr__(self, "activation_occupancy_share", occ)
        n = self.max_slaves
        if n is not None and (isinstance(n, bool) or not isinstance(n, Integral) or n < 1):
            raise ConfigError(f"{owner}.max_slaves must be an integer >= 1 or None, got {n!r}")


@dataclass(frozen=True)
class HeroConfig:
    """The ramps HERO coordinates and how they are chained.

    Parameters
    ----------
    meter_ids : tuple of str, shape (m,)
        Meter ids, in the order of every per-ramp sequence below and of the readings.
    target_occupancy_pct : tuple of float, shape (m,)
        ALINEA set-point ô of each meter's station (%), in (0, 100).
    queue_limit_veh : tuple of float, shape (m,)
        Storage w_max of each ramp (veh), > 0: vehicles on the ramp plus waiting to enter.
    chains : tuple of tuple of int
        Each freeway's metered ramps as meter indices, upstream first; every meter in exactly
        one chain (a ramp alone on its freeway is a chain of one).
    interval_s : float
        Control interval T (s), > 0.
    bounds : RateBounds, optional
        Admissible rates of every meter (default ``RateBounds()``).
    params : HeroParams, optional
        Gains and thresholds (default ``HeroParams()``).
    max_wait_s : tuple of float, shape (m,), optional
        Wait limit W_i of each ramp (s), > 0: queue control also keeps the rate at or above
        r_w = w_i * 3600 / W_i (:func:`rampnet.agents.queue_override.wait_limit_rate`), for
        every role; None (default) for none.

    Raises
    ------
    ConfigError
        On a length mismatch, a bad value, or chains that do not partition the meters.
    """

    meter_ids: tuple[str, ...]
    target_occupancy_pct: tuple[float, ...]
    queue_limit_veh: tuple[float, ...]
    chains: tuple[tuple[int, ...], ...]
    interval_s: float
    bounds: RateBounds = field(default_factory=RateBounds)
    params: HeroParams = field(default_factory=HeroParams)
    max_wait_s: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        owner = "HeroConfig"
        ids = tuple(self.meter_ids)
        m = len(ids)
        if m == 0 or len(set(ids)) != m:
            raise ConfigError(f"{owner}.meter_ids must be distinct and non-empty, got {ids!r}")
        names = ("target_occupancy_pct", "queue_limit_veh")
        for name in names if self.max_wait_s is None else (*names, "max_wait_s"):
            values = tuple(getattr(self, name))
            if len(values) != m:
                raise ConfigError(f"{owner}.{name} has {len(values)} entries for {m} meters")
            checked = tuple(
                config_positive(owner, f"{name}[{ids[i]}]", v) for i, v in enumerate(values)
            )
            object.__setattr__(self, name, checked)
        for i, target in enumerate(self.target_occupancy_pct):
            if target >= 100.0:
                raise ConfigError(
                    f"{owner}.target_occupancy_pct[{ids[i]}] must be below 100 %, got {target!r}"
                )
        chains = tuple(tuple(chain) for chain in self.chains)
        flat = [i for chain in chains for i in chain]
        if any(isinstance(i, bool) or not isinstance(i, Integral) for i in flat):
            raise ConfigError(f"{owner}.chains must hold meter indices, got {chains!r}")
        if any(not chain for chain in chains) or sorted(flat) != list(range(m)):
            raise ConfigError(
                f"{owner}.chains must hold every meter index 0..{m - 1} exactly once in non-empty "
                f"chains, got {chains!r}"
            )
        object.__setattr__(self, "meter_ids", ids)
        object.__setattr__(self, "chains", tuple(tuple(int(i) for i in c) for c in chains))
        object.__setattr__(
            self, "interval_s", config_positive(owner, "interval_s", self.interval_s)
        )
        if not isinstance(self.bounds, RateBounds):
            raise ConfigError(f"{owner}.bounds must be a RateBounds, got {self.bounds!r}")
        if not isinstance(self.params, HeroParams):
            raise ConfigError(f"{owner}.params must be a HeroParams, got {self.params!r}")


@dataclass(frozen=True)
class RampReading:
    """What HERO reads of one metered ramp after interval k.

    Not validated on construction: a NaN from a failed detector must reach the law, which falls
    back to ALINEA for that ramp and names it (:meth:`problems`).

    Parameters
    ----------
    occupancy_pct : float
        Occupancy of the meter's downstream station (%, 0-100).
    queue_veh : float
        Vehicles on the ramp plus those waiting to be inserted, at the end of the interval (veh).
    served_veh_h : float
        Flow past the meter's stop line over the interval (veh/h).
    """

    occupancy_pct: float
    queue_veh: float
    served_veh_h: float

    def problems(self) -> list[str]:
        """One message per unusable field, naming it and its value; empty if all are good."""
        found = (
            field_problem(name, getattr(self, name))
            for name in ("occupancy_pct", "queue_veh", "served_veh_h")
        )
        return [p for p in found if p is not None]


def hero_readings(
    occupancy_pct: Sequence[float] | np.ndarray,
    queue_veh: Sequence[float] | np.ndarray,
    backlog_veh: Sequence[float] | np.ndarray,
    discharged_veh: Sequence[float] | np.ndarray,
    meter_stations: Sequence[int],
    interval_s: float,
) -> tuple[RampReading, ...]:
    """HERO's readings from a network-wide measurement.

    Parameters
    ----------
    occupancy_pct : sequence of float, shape (n,)
        Station occupancies (%).
    queue_veh, backlog_veh : sequence of float, shape (m,)
        Per meter: vehicles on the ramp's queue edges, and waiting to be inserted (veh).
    discharged_veh : sequence of float, shape (m,)
        Per meter: vehicles that passed its stop line during the interval (veh).
    meter_stations : sequence of int, shape (m,)
        Index of each meter's station into ``occupancy_pct``.
    interval_s : float
        Length of the interval (s), > 0.

    Returns
    -------
    tuple of RampReading, shape (m,)
        NaN where an input is NaN (the law reports it).
    """
    per_hour = 3600.0 / config_positive("hero_readings", "interval_s", interval_s)
    return tuple(
        RampReading(
            occupancy_pct=float(occupancy_pct[s]),
            queue_veh=float(queue_veh[i]) + float(backlog_veh[i]),
            served_veh_h=float(discharged_veh[i]) * per_hour,
        )
        for i, s in enumerate(meter_stations)
    )


@dataclass(frozen=True)
class HeroMemory:
    """What HERO carries from one step to the next.

    Attributes
    ----------
    previous_queue_veh : tuple of (float or None), shape (m,)
        Each ramp's queue at the end of the last step (veh); None where it was unusable or
        before the first step.
    masters : frozenset of int
        Meter indices that were masters in the last step.
    slaves : frozenset of int
        Meter indices that were slaves in the last step.
    """

    previous_queue_veh: tuple[float | None, ...]
    masters: frozenset[int] = frozenset()
    slaves: frozenset[int] = frozenset()

    @classmethod
    def initial(cls, n_meters: int) -> HeroMemory:
        """The memory before the first step: no queue history, no roles."""
        return cls((None,) * n_meters)


@dataclass(frozen=True)
class HeroDecision:
    """One HERO step's rates and why.

    Attributes
    ----------
    rates_veh_h : tuple of float, shape (m,)
        Rates for the next interval (veh/h), within the bounds.
    roles : tuple of str, shape (m,)
        Each ramp's role, one of :data:`ROLES`.
    notes : tuple of (str or None), shape (m,)
        Per ramp, what happened beyond the ordinary (activation, release, recruitment,
        queue control, fallback and its reason); None on an ordinary step.
    clusters : tuple of (int, tuple of int)
        Each master with its slaves, nearest first (meter indices).
    memory : HeroMemory
        The memory for the next step.
    """

    rates_veh_h: tuple[float, ...]
    roles: tuple[str, ...]
    notes: tuple[str | None, ...]
    clusters: tuple[tuple[int, tuple[int, ...]], ...]
    memory: HeroMemory


@dataclass
class _Ramp:
    """One ramp's local-layer values in a step (internal); NaN where a value is unusable."""

    problems: list[str]
    occupancy_pct: float
    queue_veh: float
    demand_veh_h: float
    alinea_veh_h: float
    queue_rate_veh_h: float
    local_veh_h: float
    notes: list[str] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        return not self.problems


def _usable(name: str, value: object) -> float:
    """``value`` as a float if it is a usable reading of ``name``, else NaN."""
    return float(value) if field_problem(name, value) is None else math.nan  # type: ignore[arg-type]


def _local_layer(
    config: HeroConfig, i: int, reading: RampReading | None, last: float, previous: float | None
) -> _Ramp:
    """ALINEA, demand estimate and queue control of ramp ``i``."""
    bounds, params = config.bounds, config.params
    if reading is None:
        problems = ["no reading"]
        reading = RampReading(math.nan, math.nan, math.nan)
    elif isinstance(reading, RampReading):
        problems = reading.problems()
    else:
        raise MeasurementError(
            f"HERO reading of {config.meter_ids[i]!r} must be a RampReading or None, "
            f"got {reading!r}"
        )
    occupancy = _usable("occupancy_pct", reading.occupancy_pct)
    queue = _usable("queue_veh", reading.queue_veh)
    served = _usable("served_veh_h", reading.served_veh_h)
    if math.isnan(occupancy):
        alinea = last
    else:
        alinea = bounds.clip(last + params.k_r * (config.target_occupancy_pct[i] - occupancy))
    per_hour = 3600.0 / config.interval_s
    demand = served + (0.0 if previous is None else (queue - previous) * per_hour)
    queue_rate = queue_control_rate(queue, config.queue_limit_veh[i], demand, config.interval_s)
    wait_rate = (
        -math.inf if config.max_wait_s is None else wait_limit_rate(queue, config.max_wait_s[i])
    )
    floor = max(queue_rate, wait_rate)  # NaN without a queue reading
    ramp = _Ramp(problems, occupancy, queue, demand, alinea, floor, alinea)
    if floor > alinea:  # False when NaN: no queue control without queue and served flow
        ramp.local_veh_h = bounds.clip(floor)
        if queue_rate >= wait_rate:
            ramp.notes.append(
                f"queue control active: queue {queue:g} veh of storage "
                f"{config.queue_limit_veh[i]:g} veh, demand {demand:.1f} veh/h, queue-control "
                f"rate {queue_rate:.1f} veh/h over ALINEA {alinea:g} veh/h"
            )
        else:
            ramp.notes.append(
                f"wait limit active: queue {queue:g} veh within {config.max_wait_s[i]:g} s "  # type: ignore[index]
                f"needs {wait_rate:.1f} veh/h over ALINEA {alinea:g} veh/h"
            )
    if problems:
        held = f", holding {last:g} veh/h" if math.isnan(occupancy) else ""
        ramp.notes.insert(0, f"ALINEA fallback{held}: {'; '.join(problems)}")
    return ramp


def hero_step(
    config: HeroConfig,
    memory: HeroMemory,
    readings: Sequence[RampReading | None],
    last_applied_veh_h: Sequence[float],
) -> HeroDecision:
    """One HERO step over the whole network (see the module docstring).

    Parameters
    ----------
    config : HeroConfig
    memory : HeroMemory
        From the previous step's decision (``HeroMemory.initial(m)`` on the first).
    readings : sequence of (RampReading or None), shape (m,)
        What each ramp reported for the interval that just ended; None where nothing arrived.
    last_applied_veh_h : sequence of float, shape (m,)
        Rate actually applied at each meter during that interval (veh/h), whatever its source.

    Returns
    -------
    HeroDecision

    Raises
    ------
    MeasurementError
        If ``readings`` or ``memory`` does not have one entry per meter, or an entry is
        neither a :class:`RampReading` nor None.
    RateOutOfRangeError
        If a last applied rate is not finite or outside the bounds (a caller bug).
    """
    ids = config.meter_ids
    m = len(ids)
    if len(readings) != m or len(last_applied_veh_h) != m or len(memory.previous_queue_veh) != m:
        raise MeasurementError(
            f"HERO needs one reading, applied rate and memory entry per meter ({m}), got "
            f"{len(readings)}, {len(last_applied_veh_h)} and {len(memory.previous_queue_veh)}"
        )
    params = config.params
    last = [check_applied_rate(r, config.bounds) for r in last_applied_veh_h]
    ramps = [
        _local_layer(config, i, readings[i], last[i], memory.previous_queue_veh[i])
        for i in range(m)
    ]

    def share(i: int) -> float:
        return ramps[i].queue_veh / config.queue_limit_veh[i]

    masters: set[int] = set()
    for i, ramp in enumerate(ramps):
        if not ramp.complete:
            if i in memory.masters:
                ramp.notes.append("released as master: its information is missing")
            continue
        rho = share(i)
        if i in memory.masters:
            if rho >= params.deactivation_queue_share:
                masters.add(i)
            else:
                ramp.notes.append(
                    f"released as master: queue {ramp.queue_veh:g} veh is "
                    f"{rho:.2f} of storage, below "
                    f"{params.deactivation_queue_share:g}"
                )
        elif (
            i not in memory.slaves
            and rho >= params.activation_queue_share
            and ramp.occupancy_pct
            >= params.activation_occupancy_share * config.target_occupancy_pct[i]
        ):
            masters.add(i)
            ramp.notes.append(
                f"became master: queue {ramp.queue_veh:g} veh is {rho:.2f} of storage (>= "
                f"{params.activation_queue_share:g}) and occupancy {ramp.occupancy_pct:g} % >= "
                f"{params.activation_occupancy_share:g} x {config.target_occupancy_pct[i]:g} %"
            )

    clusters: list[tuple[int, tuple[int, ...]]] = []
    slave_of: dict[int, int] = {}
    for chain in config.chains:
        for p in range(len(chain) - 1, -1, -1):
            i = chain[p]
            if i not in masters:
                continue
            slaves: list[int] = []
            for j in reversed(chain[:p]):
                if j in masters or (
                    params.max_slaves is not None and len(slaves) >= params.max_slaves
                ):
                    break
                if not ramps[j].complete:
                    ramps[i].notes.append(
                        f"cannot recruit {ids[j]!r}: {'; '.join(ramps[j].problems)}"
                    )
                    break
                slaves.append(j)
                slave_of[j] = i
                if share(j) < params.activation_queue_share:
                    break
            clusters.append((i, tuple(slaves)))

    rates = [ramp.local_veh_h for ramp in ramps]
    roles = ["alinea" if ramp.complete else "fallback" for ramp in ramps]
    for i in masters:
        roles[i] = "master"
    for j, i in slave_of.items():
        ramp = ramps[j]
        w_min = min(share(i), 1.0) * config.queue_limit_veh[j]
        min_queue_rate = queue_control_rate(
            ramp.queue_veh, w_min, ramp.demand_veh_h, config.interval_s
        )
        stored = min(ramp.alinea_veh_h, min_queue_rate)
        rates[j] = config.bounds.clip(max(ramp.queue_rate_veh_h, stored))
        roles[j] = "slave"
        if j not in memory.slaves:
            ramp.notes.append(
                f"recruited as slave of {ids[i]!r}: minimum queue {w_min:.1f} veh "
                f"(master's relative queue {share(i):.2f}), queue {ramp.queue_veh:g} veh, "
                f"minimum-queue rate {min_queue_rate:.1f} veh/h, applied {rates[j]:g} veh/h"
            )
    new_memory = HeroMemory(
        previous_queue_veh=tuple(None if math.isnan(r.queue_veh) else r.queue_veh for r in ramps),
        masters=frozenset(masters),
        slaves=frozenset(slave_of),
    )
    return HeroDecision(
        rates_veh_h=tuple(rates),
        roles=tuple(roles),
        notes=tuple("; ".join(ramp.notes) if ramp.notes else None for ramp in ramps),
        clusters=tuple(clusters),
        memory=new_memory,
    )


class Hero:
    """HERO with its memory: call :meth:`decide` once per control step.

    Parameters
    ----------
    config : HeroConfig
    """

    name = "hero"

    def __init__(self, config: HeroConfig) -> None:
        if not isinstance(config, HeroConfig):
            raise ConfigError(f"Hero needs a HeroConfig, got {config!r}")
        self.config = config
        self.memory = HeroMemory.initial(len(config.meter_ids))

    def decide(
        self, readings: Sequence[RampReading | None], last_applied_veh_h: Sequence[float]
    ) -> HeroDecision:
        """One step; see :func:`hero_step`. The memory advances only if the step succeeds."""
        decision = hero_step(self.config, self.memory, readings, last_applied_veh_h)
        self.memory = decision.memory
        return decision

    def reset(self) -> None:
        """Forget queue history and roles (e.g. at the start of an episode)."""
        self.memory = HeroMemory.initial(len(self.config.meter_ids))

    def __repr__(self) -> str:
        return f"Hero(config={self.config!r})"
