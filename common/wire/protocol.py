"""The wire protocol of the distributed runtime: key expressions, messages and their codec.

This module is the single source of truth for what crosses the Zenoh bus. Every other part
(the world's bridge, the agents, the coordinator, the launcher, the fault-injection tests) builds
keys with :class:`Keys` and turns messages into bytes and back with :class:`Codec` only.

Step index
----------
Every message carries the control step ``k`` of the *measured* interval it is about: the bridge
publishes the measurement of interval ``k``; the coordinator's plan "for step k" is computed from
it; the agents' applied rates "for step k" are the rates of interval ``k + 1``. Burn-in intervals
have ``k < 0``.

Keys (under a deployment prefix, default ``rampnet``)
-----------------------------------------------------
=================================  ====================  =====================================
key                                publisher             message
=================================  ====================  =====================================
``<p>/measurement/<meter>``        bridge                :class:`RampMeasurement`
``<p>/state``                      bridge                :class:`NetworkState`
``<p>/plan``                       coordinator           :class:`Plan`
``<p>/applied/<meter>``            agent                 :class:`Applied`
``<p>/control``                    bridge                :class:`EndOfRun`
``<p>/layout``                     bridge (queryable)    :class:`Layout`, as a query's reply
``<p>/status/coordinator``         coordinator           :class:`CoordinatorStatus`
``<p>/boundary/<district>``        district coordinator  :class:`BoundaryPrediction`
``<p>/alive/<role>/<id>``          every process         liveliness token (no payload)
=================================  ====================  =====================================

The layout and the coordinator's status are for observers (``rampnet dashboard``): no process of
the control loop reads them, so an observer that joins late or never changes nothing.

``<meter>`` is the meter id with every character outside ``[A-Za-z0-9_.-]`` written as ``~xx``
(its code point in hex), since Zenoh reserves ``*``, ``$``, ``?``, ``#`` and ``/``; so is
``<district>``.

The boundary messages are the district MPC's (:mod:`rampnet.coordinator.districts`): each
district coordinator publishes, per iteration of a step, its predicted trajectories of the
stations and meters on its neighbours' boundaries; the in-process district MPC exchanges the
same message through the same codec.

Schema
------
:data:`SCHEMA_VERSION` 5: a :class:`RampMeasurement` carries its meter's activation readings,
the largest occupancy and flow over its zone of stations (``activation_occupancy_pct``,
``activation_flow_veh_h``; :func:`rampnet.common.activation.zone_reading`), which switch a meter
that runs only when needed; with no ``activation_stations`` they equal its own station's. (4:
without them.) The ``boundary`` type was added within version 5: no existing message changed,
and no process that predates it subscribes to its key.

Encoding
--------
A message is compact JSON with sorted keys, its ``type`` and schema version ``v``. With a
deployment key the payload is ``<hex HMAC-SHA256 of the JSON>.<JSON>``; receivers holding the key
reject unsigned or wrongly signed payloads. Decoding checks the schema version, the exact field
set, every field's type, finiteness and physical range, and raises :class:`ProtocolError` (with a
``reason`` receivers count under) on anything else. Never NaN: JSON's ``NaN`` is refused.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import math
import os
import re
import threading
from collections import OrderedDict
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, ClassVar, Literal, TypeVar, get_args, overload

from rampnet.common.errors import ConfigError, ProtocolError

__all__ = [
    "MESSAGE_TYPES",
    "OBSERVER_TYPES",
    "ROLES",
    "SCHEMA_VERSION",
    "SOURCES",
    "Applied",
    "BoundaryPrediction",
    "Codec",
    "CoordinatorStatus",
    "EndOfRun",
    "Keys",
    "Layout",
    "Message",
    "MessageType",
    "NetworkState",
    "Plan",
    "PLAN_SOURCES",
    "PlanStatus",
    "RampMeasurement",
    "Source",
    "load_key",
]

#: Version of the message schema; a message with another version is rejected.
SCHEMA_VERSION = 5
#: Roles that declare liveliness tokens.
ROLES: tuple[str, ...] = ("agent", "coordinator", "bridge", "launcher")
#: A message's ``type`` on the wire (each :class:`Message` subclass's ``TYPE``).
MessageType = Literal[
    "measurement", "state", "plan", "applied", "end", "layout", "status", "boundary"
]
#  Where an agent's applied rate came from: ``local`` (its own law), ``policy`` (a trained  policy
# the agent runs on the network state, :mod:`rampnet.agents.state_law`) or the law that made the
# coordinator's plan: ``mpc``, ``metaline``, or HERO with the ramp's role (``hero-master``,
# ``hero-slave``, ``hero`` for a ramp with no role). A plan says it per meter.
Source = Literal["mpc", "local", "policy", "hero", "hero-master", "hero-slave", "metaline", "dark"]
#: A plan's status; only ``ok`` carries rates.
PlanStatus = Literal["ok", "no_plan"]
#: The ``type`` of each message class.
MESSAGE_TYPES: tuple[MessageType, ...] = get_args(MessageType)
#: Message types for observers only (no process of the control loop reads them); the fault layer
#: leaves them alone, so an observer's messages never change what a fault does to the loop's.
OBSERVER_TYPES: tuple[MessageType, ...] = ("layout", "status")
#: Where an agent's applied rate came from.
SOURCES: tuple[Source, ...] = get_args(Source)
#: The sources that mean a coordinator's plan was applied.
PLAN_SOURCES: tuple[Source, ...] = tuple(s for s in SOURCES if s not in ("local", "policy", "dark"))
#: Plan statuses; only ``ok`` carries rates.
PLAN_STATUSES: tuple[PlanStatus, ...] = get_args(PlanStatus)

_KEY_SAFE = re.compile(r"[A-Za-z0-9_.\-]")
_PREFIX = re.compile(r"^[A-Za-z0-9_.\-]+(/[A-Za-z0-9_.\-]+)*$")
_MAX_ABS = 1e6  # no occupancy, flow, queue, rate or time in this domain comes near it
_MAX_TEXT = 2000
_SIG_HEX_LEN = 64


def key_chunk(identifier: str) -> str:
    """``identifier`` as one key-expression chunk (reserved characters as ``~xx``)."""
    if not identifier:
        raise ConfigError("an id used in a key expression must not be empty")
    return "".join(c if _KEY_SAFE.fullmatch(c) else f"~{ord(c):02x}" for c in identifier)


@dataclass(frozen=True)
class Keys:
    """Key expressions of one deployment.

    Parameters
    ----------
    prefix : str
        Deployment prefix: chunks of ``[A-Za-z0-9_.-]`` separated by ``/``. Two deployments on one
        bus with different prefixes never see each other's messages.
    """

    prefix: str = "rampnet"

    def __post_init__(self) -> None:
        if not isinstance(self.prefix, str) or not _PREFIX.fullmatch(self.prefix):
            raise ConfigError(
                f"deployment prefix {self.prefix!r} must be chunks of [A-Za-z0-9_.-] joined by '/'"
            )

    def measurement(self, meter_id: str) -> str:
        return f"{self.prefix}/measurement/{key_chunk(meter_id)}"

    @property
    def state(self) -> str:
        return f"{self.prefix}/state"

    @property
    def plan(self) -> str:
        return f"{self.prefix}/plan"

    def applied(self, meter_id: str) -> str:
        return f"{self.prefix}/applied/{key_chunk(meter_id)}"

    @property
    def all_applied(self) -> str:
        return f"{self.prefix}/applied/*"

    @property
    def control(self) -> str:
        return f"{self.prefix}/control"

    @property
    def layout(self) -> str:
        """The bridge's queryable: the run's :class:`Layout` for an observer that asks."""
        return f"{self.prefix}/layout"

    @property
    def coordinator_status(self) -> str:
        return f"{self.prefix}/status/coordinator"

    def boundary(self, district_id: str) -> str:
        """Where district ``district_id``'s coordinator publishes its boundary predictions."""
        return f"{self.prefix}/boundary/{key_chunk(district_id)}"

    @property
    def all_boundaries(self) -> str:
        return f"{self.prefix}/boundary/*"

    @property
    def everything(self) -> str:
        """Every key of the deployment (for an observer's one subscription)."""
        return f"{self.prefix}/**"

    def alive(self, role: str, identifier: str) -> str:
        if role not in ROLES:
            raise ConfigError(f"unknown role {role!r}; roles: {ROLES}")
        return f"{self.prefix}/alive/{role}/{key_chunk(identifier)}"

    def all_alive(self, role: str | None = None) -> str:
        if role is None:
            return f"{self.prefix}/alive/**"
        if role not in ROLES:
            raise ConfigError(f"unknown role {role!r}; roles: {ROLES}")
        return f"{self.prefix}/alive/{role}/*"

    def parse_alive(self, key: str) -> tuple[str, str] | None:
        """``(role, key chunk of the id)`` of a liveliness key of this deployment, else None."""
        head = f"{self.prefix}/alive/"
        if not key.startswith(head):
            return None
        role, _, ident = key[len(head) :].partition("/")
        return (role, ident) if role in ROLES and ident and "/" not in ident else None


# --------------------------------------------------------------------------------------------
# Field validators: each returns the cleaned value or raises ProtocolError(reason="value"/...)
# --------------------------------------------------------------------------------------------


def _bad(name: str, value: Any, why: str, reason: str = "value") -> ProtocolError:
    return ProtocolError(f"field {name!r} = {value!r} {why}", reason=reason)


def _int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _bad(name, value, "is not an integer", "type")
    if abs(value) > _MAX_ABS:
        raise _bad(name, value, f"is beyond ±{_MAX_ABS:g}")
    return value


def _seq(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _bad(name, value, "is not an integer", "type")
    if not 0 <= value < 2**53:
        raise _bad(name, value, "is outside [0, 2**53)")
    return value


def _real(name: str, value: Any, lo: float = -_MAX_ABS, hi: float = _MAX_ABS) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _bad(name, value, "is not a number", "type")
    x = float(value)
    if not math.isfinite(x):
        raise _bad(name, value, "is not finite")
    if not lo <= x <= hi:
        raise _bad(name, value, f"is outside [{lo:g}, {hi:g}]")
    return x


def _occupancy(name: str, value: Any) -> float:
    return _real(name, value, 0.0, 100.0)


def _nonnegative(name: str, value: Any) -> float:
    return _real(name, value, 0.0, _MAX_ABS)


def _speed(name: str, value: Any) -> float | None:
    """A mean speed (m/s, >= 0), or None (JSON ``null``): no vehicle passed, no reading."""
    return None if value is None else _real(name, value, 0.0, _MAX_ABS)


def _rate(name: str, value: Any) -> float:
    x = _real(name, value, 0.0, _MAX_ABS)
    if x <= 0:
        raise _bad(name, value, "is not a positive rate (veh/h)")
    return x


def _text(name: str, value: Any) -> str:
    if not isinstance(value, str):
        raise _bad(name, value, "is not a string", "type")
    if len(value) > _MAX_TEXT:
        raise _bad(name, value[:40] + "...", f"is longer than {_MAX_TEXT} characters")
    return value


def _ident(name: str, value: Any) -> str:
    text = _text(name, value)
    if not text:
        raise _bad(name, value, "is empty")
    return text


def _one_of(choices: tuple[str, ...]) -> Callable[[str, Any], Any]:
    def check(name: str, value: Any) -> str:
        if value not in choices:
            raise _bad(name, value, f"is not one of {choices}")
        return value

    return check


def _array(
    item: Callable[[str, Any], Any], all_valid: Callable[[list[Any]], bool] | None = None
) -> Callable[[str, Any], tuple[Any, ...]]:
    """A list of ``item``s. ``all_valid`` is a quick check of the whole list (True only where
    ``item`` would take every entry unchanged but for int → float); where it holds the entries
    are taken at once, else each goes through ``item``, which names the first bad one. A plan is
    decoded by every agent, so its arrays of hundreds of meters are on the latency path."""

    def check(name: str, value: Any) -> tuple[Any, ...]:
        if not isinstance(value, list):
            raise _bad(name, value, "is not a list", "type")
        if len(value) > 10_000:
            raise _bad(name, f"<{len(value)} items>", "is too long")
        if all_valid is not None and all_valid(value):
            return tuple(value)
        return tuple(item(f"{name}[{i}]", v) for i, v in enumerate(value))

    return check


def _all_reals(lo: float, hi: float, *, positive: bool = False) -> Callable[[list[Any]], bool]:
    """Quick check for :func:`_array` of :func:`_real` in [lo, hi] (and > 0 with ``positive``):
    every entry a float (ints go the slow way, which makes them floats), NaN failing the bounds."""

    def all_valid(values: list[Any]) -> bool:
        return all(type(v) is float and lo <= v <= hi and (v > 0 or not positive) for v in values)

    return all_valid


def _all_idents(values: list[Any]) -> bool:
    return all(type(v) is str and 0 < len(v) <= _MAX_TEXT for v in values)


def _all_in(choices: tuple[str, ...]) -> Callable[[list[Any]], bool]:
    allowed = frozenset(choices)

    def all_valid(values: list[Any]) -> bool:
        try:  # the choices are strings, so nothing else is in them
            return allowed.issuperset(values)
        except TypeError:  # an unhashable entry
            return False

    return all_valid


# --------------------------------------------------------------------------------------------
# Messages
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Message:
    """Fields every message has.

    Attributes
    ----------
    k : int
        Control step of the measured interval the message is about.
    t_s : float
        Simulation time at the end of that interval (s).
    sender : str
        Id of the sending process (e.g. ``bridge``, ``agent:M1``, ``coordinator``).
    """

    TYPE: ClassVar[str] = ""
    FIELDS: ClassVar[Mapping[str, Callable[[str, Any], Any]]] = {}

    k: int
    t_s: float
    sender: str

    def __post_init__(self) -> None:
        # Constructing a message validates it exactly as decoding does.
        for f in fields(self):
            value = self.FIELDS[f.name](f.name, _plain(getattr(self, f.name)))
            object.__setattr__(self, f.name, value)


def _plain(value: Any) -> Any:
    """Tuples (and numpy scalars) to what JSON decoding would give, so one validator serves."""
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, list | str):
        return value.item()
    return value


_HEADER = {"k": _int, "t_s": _nonnegative, "sender": _ident}


@dataclass(frozen=True)
class RampMeasurement(Message):
    """What one agent sees of interval ``k`` (bridge → agent).

    Attributes
    ----------
    meter : str
        Meter id.
    occupancy_pct : float
        Downstream station occupancy over the interval (%, 0–100).
    flow_veh_h : float
        Downstream station flow (veh/h).
    queue_veh : float
        Vehicles on the ramp's queue edges at the end of the interval.
    rate_veh_h : float
        Rate applied at the meter during the interval (veh/h).
    activation_occupancy_pct : float
        The largest occupancy over the meter's zone of stations, its own and its
        ``activation_stations`` (%, 0–100; :func:`rampnet.common.activation.zone_reading`): what
        switches a meter under ``[control] activation = "occupancy"``. Never below
        ``occupancy_pct`` (the zone holds the meter's station); equal to it without
        ``activation_stations``.
    activation_flow_veh_h : float
        The largest flow over the zone (veh/h), for ``activation = "flow"``; never below
        ``flow_veh_h``.
    """

    TYPE: ClassVar[str] = "measurement"
    FIELDS: ClassVar[Mapping[str, Callable[[str, Any], Any]]] = {
        **_HEADER,
        "meter": _ident,
        "occupancy_pct": _occupancy,
        "flow_veh_h": _nonnegative,
        "queue_veh": _nonnegative,
        "rate_veh_h": _rate,
        "activation_occupancy_pct": _occupancy,
        "activation_flow_veh_h": _nonnegative,
    }

    meter: str
    occupancy_pct: float
    flow_veh_h: float
    queue_veh: float
    rate_veh_h: float
    activation_occupancy_pct: float
    activation_flow_veh_h: float

    def __post_init__(self) -> None:
        super().__post_init__()
        for zone, own in (("activation_occupancy_pct", "occupancy_pct"),
                          ("activation_flow_veh_h", "flow_veh_h")):  # fmt: skip
            if getattr(self, zone) < getattr(self, own):
                raise _bad(
                    zone,
                    getattr(self, zone),
                    f"is below {own} = {getattr(self, own)!r}: the meter's zone holds its own "
                    f"station, so its largest reading is at least that",
                )


@dataclass(frozen=True)
class NetworkState(Message):
    """The whole network's state after interval ``k`` (bridge → coordinator, policy agents).

    Attributes
    ----------
    occupancy_pct, flow_veh_h : tuple of float, shape (n,)
        Per station in scenario order (%, veh/h).
    speed_m_s : tuple of float or None, shape (n,)
        Per station: mean speed over the interval (m/s); None where no vehicle passed.
    queue_veh, rate_veh_h : tuple of float, shape (m,)
        Per meter in scenario order: queue (veh) and the rate applied in the interval (veh/h).
    backlog_veh, served_veh_h : tuple of float, shape (m,)
        Per meter: vehicles waiting to be inserted at the end of the interval (veh) and the flow
        its stop line served during the interval (veh/h).
    """

    TYPE: ClassVar[str] = "state"
    FIELDS: ClassVar[Mapping[str, Callable[[str, Any], Any]]] = {
        **_HEADER,
        "occupancy_pct": _array(_occupancy, _all_reals(0.0, 100.0)),
        "flow_veh_h": _array(_nonnegative, _all_reals(0.0, _MAX_ABS)),
        "speed_m_s": _array(_speed),
        "queue_veh": _array(_nonnegative, _all_reals(0.0, _MAX_ABS)),
        "rate_veh_h": _array(_rate, _all_reals(0.0, _MAX_ABS, positive=True)),
        "backlog_veh": _array(_nonnegative, _all_reals(0.0, _MAX_ABS)),
        "served_veh_h": _array(_nonnegative, _all_reals(0.0, _MAX_ABS)),
    }

    occupancy_pct: tuple[float, ...]
    flow_veh_h: tuple[float, ...]
    speed_m_s: tuple[float | None, ...]
    queue_veh: tuple[float, ...]
    rate_veh_h: tuple[float, ...]
    backlog_veh: tuple[float, ...]
    served_veh_h: tuple[float, ...]

    def check_sizes(self, n_stations: int, n_meters: int) -> None:
        """Check every field's length against a network of ``n_stations`` and ``n_meters``.

        Raises
        ------
        ProtocolError
            Reason ``value``, naming the first field of another length, its length and the
            network's.
        """
        per_station = ("occupancy_pct", "flow_veh_h", "speed_m_s")
        for f in fields(self)[3:]:  # after the header
            size = n_stations if f.name in per_station else n_meters
            got = len(getattr(self, f.name))
            if got != size:
                raise ProtocolError(
                    f"network state of step {self.k}: {f.name} has {got} entries, the network "
                    f"has {n_stations} stations and {n_meters} meters",
                    reason="value",
                )


@dataclass(frozen=True)
class Plan(Message):
    """The coordinator's answer to step ``k`` (coordinator → agents).

    Attributes
    ----------
    incarnation : str
        Random id the coordinator draws at each start: the plans of one run of the process.
    seq : int
        Sequence number, strictly increasing over the plans of one incarnation (from 0). No
        clock goes into the id or the count, so a clock stepped back changes nothing. Agents
        reject a plan whose ``seq`` is not above the last one they accepted from that
        incarnation, and a plan of another incarnation unless the coordinator they followed went
        away and the plan is for a later step (see
        :meth:`rampnet.agents.agent_process.AgentCore.check_plan`).
    status : str
        ``ok`` (rates for every meter) or ``no_plan`` (the coordinator has none for this step,
        e.g. while it collects data or after a failed solve: agents apply their local rate now
        instead of waiting for the deadline).
    meter_ids : tuple of str, shape (m,)
    rates_veh_h : tuple of float, shape (m,)
        Rates for interval ``k + 1`` (veh/h); empty unless ``status`` is ``ok``.
    detail : str
        Solver status, solve time or the reason for ``no_plan``, for logs.
    sources : tuple of str, shape (m,)
        The law that made each rate (one of :data:`SOURCES`: ``mpc``, ``metaline``, HERO's
        ``hero-master`` …), which an agent applying it reports; empty unless ``status`` is
        ``ok``.
    """

    TYPE: ClassVar[str] = "plan"
    FIELDS: ClassVar[Mapping[str, Callable[[str, Any], Any]]] = {
        **_HEADER,
        "incarnation": _ident,
        "seq": _seq,
        "status": _one_of(PLAN_STATUSES),
        "meter_ids": _array(_ident, _all_idents),
        "rates_veh_h": _array(_rate, _all_reals(0.0, _MAX_ABS, positive=True)),
        "detail": _text,
        "sources": _array(_one_of(SOURCES), _all_in(SOURCES)),
    }

    incarnation: str
    seq: int
    status: PlanStatus
    meter_ids: tuple[str, ...]
    rates_veh_h: tuple[float, ...]
    detail: str = ""
    sources: tuple[Source, ...] = ()

    def __post_init__(self) -> None:
        super().__post_init__()
        expected = len(self.meter_ids) if self.status == "ok" else 0
        for name in ("rates_veh_h", "sources"):
            value = getattr(self, name)
            if len(value) != expected:
                raise _bad(
                    name,
                    value,
                    f"must have {expected} entries for status {self.status!r} and "
                    f"{len(self.meter_ids)} meters",
                )
        if len(set(self.meter_ids)) != len(self.meter_ids):
            raise _bad("meter_ids", self.meter_ids, "names a meter twice")

    def rate_for(self, meter_id: str) -> float | None:
        """The plan's rate for ``meter_id`` (veh/h), or None if it has none."""
        if self.status != "ok" or meter_id not in self.meter_ids:
            return None
        return self.rates_veh_h[self.meter_ids.index(meter_id)]

    def source_for(self, meter_id: str) -> Source | None:
        """The law that made the plan's rate for ``meter_id``, or None if it has no rate."""
        if self.status != "ok" or meter_id not in self.meter_ids:
            return None
        return self.sources[self.meter_ids.index(meter_id)]


@dataclass(frozen=True)
class Applied(Message):
    """The rate an agent applies for interval ``k + 1`` (agent → bridge, coordinator).

    Attributes
    ----------
    meter : str
    rate_veh_h : float
        Within the meter's bounds (the bridge checks it against the scenario's).
    source : str
        ``local`` (the agent's own law), the plan's source for this meter (``mpc``,
        ``metaline``, ``hero-master`` …; see :data:`Source`) when it applied a plan, or ``dark``
        when the meter is switched off for the interval (``[control] activation``; the bridge
        shows green throughout and ``rate_veh_h`` is r_max).
    note : str
        What the local law reported (held rate, queue override), or why a plan was refused.
    plan_wait_s : float
        Wall time from the measurement's arrival at the agent to the plan's (s); 0 when the agent
        did not wait for a plan.
    """

    TYPE: ClassVar[str] = "applied"
    FIELDS: ClassVar[Mapping[str, Callable[[str, Any], Any]]] = {
        **_HEADER,
        "meter": _ident,
        "rate_veh_h": _rate,
        "source": _one_of(SOURCES),
        "note": _text,
        "plan_wait_s": _nonnegative,
    }

    meter: str
    rate_veh_h: float
    source: Source
    note: str = ""
    plan_wait_s: float = 0.0


@dataclass(frozen=True)
class EndOfRun(Message):
    """The bridge's last message: the run is over (or aborted); every process may exit."""

    TYPE: ClassVar[str] = "end"
    FIELDS: ClassVar[Mapping[str, Callable[[str, Any], Any]]] = {**_HEADER, "reason": _text}

    reason: str


@dataclass(frozen=True)
class Layout(Message):
    """What the run is made of, for an observer: the bridge answers a query on ``<p>/layout``.

    Attributes
    ----------
    scenario : str
        The scenario's name.
    scenario_file : str
        The scenario file on the bridge's host (an observer on a host with the same file, or a
        bundled scenario, may read the network from it, e.g. the freeways in driving order).
    station_ids : tuple of str, shape (n,)
        In the order of every per-station field of :class:`NetworkState`.
    target_occupancy_pct : tuple of float, shape (n,)
        Each station's occupancy target (%): the scenario's fixed target, or the per-station
        targets of ``target = "auto"`` where the bridge was given them.
    meter_ids : tuple of str, shape (m,)
        In the order of every per-meter field of :class:`NetworkState`.
    meter_stations : tuple of str, shape (m,)
        The station each meter's local law reads.
    storage_veh : tuple of float, shape (m,)
        Each ramp's storage (its queue limit, veh); 0 where the scenario gives none.
    interval_s : float
        Control interval (s).
    first_k, steps : int
        The first step the bridge publishes (negative in a metered burn-in) and the number of
        analysis steps (k = 0 … steps − 1).
    """

    TYPE: ClassVar[str] = "layout"
    FIELDS: ClassVar[Mapping[str, Callable[[str, Any], Any]]] = {
        **_HEADER,
        "scenario": _ident,
        "scenario_file": _text,
        "station_ids": _array(_ident),
        "target_occupancy_pct": _array(_occupancy),
        "meter_ids": _array(_ident, _all_idents),
        "meter_stations": _array(_ident),
        "storage_veh": _array(_nonnegative),
        "interval_s": _nonnegative,
        "first_k": _int,
        "steps": _int,
    }

    scenario: str
    scenario_file: str
    station_ids: tuple[str, ...]
    target_occupancy_pct: tuple[float, ...]
    meter_ids: tuple[str, ...]
    meter_stations: tuple[str, ...]
    storage_veh: tuple[float, ...]
    interval_s: float
    first_k: int
    steps: int

    def __post_init__(self) -> None:
        super().__post_init__()
        for name, like, size in [
            ("target_occupancy_pct", "station_ids", len(self.station_ids)),
            ("meter_stations", "meter_ids", len(self.meter_ids)),
            ("storage_veh", "meter_ids", len(self.meter_ids)),
        ]:
            if len(getattr(self, name)) != size:
                raise _bad(name, getattr(self, name), f"must have one entry per {like} ({size})")
        for name in ("station_ids", "meter_ids"):
            ids = getattr(self, name)
            if len(set(ids)) != len(ids):
                raise _bad(name, ids, "names an id twice")
        unknown = sorted(set(self.meter_stations) - set(self.station_ids))
        if unknown:
            raise _bad("meter_stations", self.meter_stations, f"names unknown stations {unknown}")


@dataclass(frozen=True)
class CoordinatorStatus(Message):
    """The coordinator's state after answering step ``k``, for observers (coordinator → any).

    Attributes
    ----------
    incarnation : str
        As in its plans.
    phase : str
        ``collecting``, ``fitting`` or ``controlling``.
    planner : str
        What plans: ``mpc`` or a network law's name.
    model_version : int
        Version of the model that planned (0 for the model it started with, +1 per model
        swapped in by refitting); -1 without a model.
    refits_accepted, refits_rejected : int
        Candidate models its validation accepted (swapped in) and rejected so far.
    note : str
        The last model event (why a candidate was accepted or rejected), or empty.
    """

    TYPE: ClassVar[str] = "status"
    FIELDS: ClassVar[Mapping[str, Callable[[str, Any], Any]]] = {
        **_HEADER,
        "incarnation": _ident,
        "phase": _one_of(("collecting", "fitting", "controlling")),
        "planner": _ident,
        "model_version": _int,
        "refits_accepted": _seq,
        "refits_rejected": _seq,
        "note": _text,
    }

    incarnation: str
    phase: str
    planner: str
    model_version: int
    refits_accepted: int
    refits_rejected: int
    note: str = ""


def _matrix(item: Callable[[str, Any], Any]) -> Callable[[str, Any], tuple[tuple[Any, ...], ...]]:
    """A list of rows, each a list of ``item`` (rectangularity is the message's to check)."""
    row = _array(item)

    def check(name: str, value: Any) -> tuple[tuple[Any, ...], ...]:
        if not isinstance(value, list):
            raise _bad(name, value, "is not a list", "type")
        if len(value) > 1000:
            raise _bad(name, f"<{len(value)} rows>", "is too long")
        return tuple(row(f"{name}[{i}]", v) for i, v in enumerate(value))

    return check


@dataclass(frozen=True)
class BoundaryPrediction(Message):
    """A district's predicted boundary trajectories at one iteration of step ``k`` (district
    coordinator → its neighbours).

    Attributes
    ----------
    district : str
        The sending district's id.
    iteration : int
        The iteration of step ``k`` the prediction comes from (1, 2, …; 0 for the shifted
        prediction of the step before).
    station_ids : tuple of str, shape (s,)
        The district's stations on some neighbour's boundary.
    occupancy_pct : tuple of tuple of float, shape (N+1, s)
        Their predicted occupancy at stages 0 … N of its plan (%, stage 0 the measurement).
    meter_ids : tuple of str, shape (r,)
        The district's meters on some neighbour's boundary.
    input_veh_h : tuple of tuple of float, shape (N, r)
        What its plan feeds the model for them at stages 0 … N-1 (veh/h): the rates, or with
        the ramp-aware MPC the served flows.
    """

    TYPE: ClassVar[str] = "boundary"
    FIELDS: ClassVar[Mapping[str, Callable[[str, Any], Any]]] = {
        **_HEADER,
        "district": _ident,
        "iteration": _seq,
        "station_ids": _array(_ident),
        "occupancy_pct": _matrix(_occupancy),
        "meter_ids": _array(_ident),
        "input_veh_h": _matrix(_nonnegative),
    }

    district: str
    iteration: int
    station_ids: tuple[str, ...]
    occupancy_pct: tuple[tuple[float, ...], ...]
    meter_ids: tuple[str, ...]
    input_veh_h: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        super().__post_init__()
        if len(self.occupancy_pct) < 2:
            raise _bad("occupancy_pct", self.occupancy_pct, "needs stages 0 … N, N >= 1")
        horizon = len(self.occupancy_pct) - 1
        if len(self.input_veh_h) != horizon:
            raise _bad("input_veh_h", self.input_veh_h,
                       f"must have N = {horizon} stages (occupancy_pct has N + 1)")  # fmt: skip
        for name, ids, rows in (("occupancy_pct", self.station_ids, self.occupancy_pct),
                                ("input_veh_h", self.meter_ids, self.input_veh_h)):  # fmt: skip
            for i, row in enumerate(rows):
                if len(row) != len(ids):
                    raise _bad(f"{name}[{i}]", row, f"must have one entry per id ({len(ids)})")
        for name in ("station_ids", "meter_ids"):
            ids = getattr(self, name)
            if len(set(ids)) != len(ids):
                raise _bad(name, ids, "names an id twice")

    @property
    def horizon(self) -> int:
        """N, the plan's horizon."""
        return len(self.input_veh_h)


M = TypeVar("M", bound=Message)

_TYPES: dict[str, type[Message]] = {
    cls.TYPE: cls
    for cls in (
        RampMeasurement,
        NetworkState,
        Plan,
        Applied,
        EndOfRun,
        Layout,
        CoordinatorStatus,
        BoundaryPrediction,
    )
}


def _no_constants(name: str) -> Any:
    raise ProtocolError(f"payload contains {name}, which is not a number", reason="value")


@overload
def load_key(path: str | Path, *, env: str = ...) -> bytes: ...


@overload
def load_key(path: None = None, *, env: str = "RAMPNET_KEY") -> bytes | None: ...


def load_key(path: str | Path | None = None, *, env: str = "RAMPNET_KEY") -> bytes | None:
    """The deployment key: from ``path`` if given, else the ``env`` variable (hex), else None.

    Raises
    ------
    ConfigError
        If the file is missing or the key is shorter than 16 bytes.
    """
    if path is not None:
        try:
            raw = Path(path).read_bytes().strip()
        except OSError as exc:
            raise ConfigError(f"deployment key file {str(path)!r}: {exc}") from exc
        key = bytes.fromhex(raw.decode()) if re.fullmatch(rb"[0-9a-fA-F]+", raw) else raw
    elif os.environ.get(env):
        try:
            key = bytes.fromhex(os.environ[env])
        except ValueError:
            raise ConfigError(f"${env} must be the deployment key in hex") from None
    else:
        return None
    if len(key) < 16:
        raise ConfigError(f"deployment key must be at least 16 bytes, got {len(key)}")
    return key


class _DecodedMemo:
    """The messages of the last few large payloads decoded in this process, by (key, payload).

    Every agent decodes the coordinator's one plan for all meters; in an agent host that is the
    same payload once per hosted agent. A message is immutable, so the agents of one process can
    share one decode of it. Only payloads that decoded (and verified) go in, under the key that
    verified them; a payload changed by one byte is another entry."""

    def __init__(self, size: int, min_bytes: int) -> None:
        self.size, self.min_bytes = size, min_bytes
        self._items: OrderedDict[tuple[bytes | None, bytes], Message] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: bytes | None, payload: bytes) -> Message | None:
        with self._lock:
            return self._items.get((key, payload))

    def put(self, key: bytes | None, payload: bytes, message: Message) -> None:
        with self._lock:
            self._items[(key, payload)] = message
            while len(self._items) > self.size:
                self._items.popitem(last=False)


#: Payloads from 2 KB up: plans, network states and layouts of networks of some tens of meters.
_DECODED = _DecodedMemo(size=16, min_bytes=2048)


def _wrong_type(cls: type[Message], expect: type[Message]) -> ProtocolError:
    return ProtocolError(f"got a {cls.TYPE!r} message, expected {expect.TYPE!r}", reason="type")


class Codec:
    """Encodes messages to bytes and decodes and validates bytes into messages.

    Parameters
    ----------
    key : bytes, optional
        Deployment key. With it every encoded message is signed (HMAC-SHA256) and decoding
        rejects payloads that are unsigned or wrongly signed (reason ``signature``). Without it,
        signatures are neither made nor checked.
    """

    def __init__(self, key: bytes | None = None) -> None:
        self._key = key

    @property
    def signs(self) -> bool:
        return self._key is not None

    @staticmethod
    def _mac(key: bytes, body: bytes) -> bytes:
        return hmac.new(key, body, hashlib.sha256).hexdigest().encode()

    def encode(self, message: Message) -> bytes:
        """The message as payload bytes (signed when the codec has a key)."""
        doc = {"type": message.TYPE, "v": SCHEMA_VERSION, **asdict(message)}
        body = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()
        return body if self._key is None else self._mac(self._key, body) + b"." + body

    @overload
    def decode(self, payload: bytes) -> Message: ...

    @overload
    def decode(self, payload: bytes, expect: type[M]) -> M: ...

    def decode(self, payload: bytes, expect: type[Message] | None = None) -> Message:
        """Parse and validate a payload.

        Parameters
        ----------
        payload : bytes
        expect : Message subclass, optional
            Reject any other message type (reason ``type``); the result is then of that type.

        Raises
        ------
        ProtocolError
            On anything but a well-formed, correctly signed message of the current schema.
        """
        if not isinstance(payload, bytes | bytearray):
            raise ProtocolError(f"payload is {type(payload).__name__}, not bytes")
        payload = bytes(payload)
        memo = len(payload) >= _DECODED.min_bytes
        if memo and (seen := _DECODED.get(self._key, payload)) is not None:
            if expect is not None and type(seen) is not expect:
                raise _wrong_type(type(seen), expect)
            return seen
        message = self._decode(payload, expect)
        if memo:
            _DECODED.put(self._key, payload, message)
        return message

    def _decode(self, payload: bytes, expect: type[Message] | None) -> Message:
        if payload[:1] == b"{":
            if self._key is not None:
                raise ProtocolError("unsigned message", reason="signature")
            body = payload
        else:
            sig, dot, body = (
                payload[:_SIG_HEX_LEN],
                payload[_SIG_HEX_LEN : _SIG_HEX_LEN + 1],
                payload[_SIG_HEX_LEN + 1 :],
            )
            if dot != b"." or not body.startswith(b"{"):
                raise ProtocolError(f"payload {payload[:40]!r} is neither JSON nor signed JSON")
            if self._key is not None and not hmac.compare_digest(sig, self._mac(self._key, body)):
                raise ProtocolError("wrong signature", reason="signature")
        try:
            doc = json.loads(body, parse_constant=_no_constants)
        except ProtocolError:
            raise
        except (ValueError, UnicodeDecodeError) as exc:
            raise ProtocolError(f"payload is not JSON: {exc}") from None
        if not isinstance(doc, dict):
            raise ProtocolError(f"payload is a JSON {type(doc).__name__}, not an object")
        if doc.get("v") != SCHEMA_VERSION:
            raise ProtocolError(
                f"schema version {doc.get('v')!r}, expected {SCHEMA_VERSION}", reason="schema"
            )
        kind = doc.get("type")
        cls = _TYPES.get(kind) if isinstance(kind, str) else None
        if cls is None:
            raise ProtocolError(f"unknown message type {doc.get('type')!r}", reason="type")
        if expect is not None and cls is not expect:
            raise _wrong_type(cls, expect)
        given = set(doc) - {"type", "v"}
        wanted = {f.name for f in fields(cls)}
        if given != wanted:
            raise ProtocolError(
                f"{cls.TYPE} message fields: missing {sorted(wanted - given)}, unknown "
                f"{sorted(given - wanted)}"
            )
        return cls(**{name: doc[name] for name in wanted})
