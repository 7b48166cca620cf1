"""Scenario files: a TOML description of a SUMO network, its meters, stations and control settings.

A scenario file looks like this (paths are relative to the file)::

    name = "single"
    description = "One 3-lane freeway, one metered on-ramp"
    [sumo]
    net = "single.net.xml"
    routes = ["single.rou.xml"]
    additional = ["single.det.add.xml"]
    step_length_s = 1.0
    extra_args = []
    [control]
    interval_s = 120            # control interval (s)
    burn_in_s = 300             # before the analysis window (s)
    burn_in = "dark"            # meters dark in the burn-in; "law": the controller runs;
                                # "alinea": ALINEA runs it (the study's start)
    duration_s = 1800           # analysis window (s)
    r_min_veh_h = 200
    r_max_veh_h = 1800
    green_s = 2
    target_occupancy_pct = 15
    [[stations]]
    id = "S1"
    loops = ["S1_0", "S1_1", "S1_2"]
    [[meters]]
    id = "M1"
    tls = "M1"                  # traffic light that actuates the meter
    lanes = ["ramp_meter_0"]    # ramp lanes whose links it switches
    queue_edges = ["ramp_in"]   # edges whose vehicles count as its queue
    station = "S1"              # station its local law reads
    activation_stations = ["S2"]    # optional, with [control] activation: stations further
                                    # downstream that switch it on too (the largest reading)
    queue_limit_veh = 40        # optional, for queue override
    ramp_class = "local"        # optional: "local" or "freeway" (freeway-to-freeway)
    max_wait_s = 240            # optional: this meter's wait limit, else its class's
    queue_detector = "M1_queue"     # optional, with passage_detector: E1 loop at the ramp's
    passage_detector = "M1_passage" # entrance and at (or just past) the stop line; the
                                    # queue the controllers read is then estimated from them
    [queue_estimate]            # optional: the estimator's noise settings
    count_error_share = 0.02    # (rampnet.common.queue_estimate.QueueEstimateSettings)

Instead of ``net`` and ``routes``, ``[sumo]`` may name the user's own SUMO configuration, ``config =
"my.sumocfg"`` (see :mod:`rampnet.common.sumocfg`): network, routes, additional files, step length
and every other option come from it; ``routes`` and ``additional`` given beside it are loaded after
the configuration's, and ``extra_args`` are SUMO options on top of it.

:func:`load_scenario` parses and checks the file on its own;
:func:`rampnet.networks.check.check_network` then checks every id against the SUMO files before a
simulation starts.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rampnet.common.activation import ActivationSettings
from rampnet.common.errors import ScenarioError
from rampnet.common.queue_estimate import QueueEstimateSettings
from rampnet.common.sumocfg import read_sumo_config

__all__ = [
    "BURN_IN_MODES",
    "ControlSettings",
    "MeterSpec",
    "RAMP_CLASSES",
    "Scenario",
    "StationSpec",
    "SumoFiles",
    "check_wait_limit",
    "load_scenario",
]


#: How the meters run through the burn-in (:class:`ControlSettings`).
BURN_IN_MODES = ("dark", "law", "alinea")


def _positive(where: str, name: str, value: Any, *, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where}: {name} must be a finite number, got {value!r}")
    if value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ScenarioError(f"{where}: {name} must be {bound}, got {value!r}")
    return float(value)


def _ids(where: str, name: str, value: Any) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, (list, tuple)) or not value:
        raise ScenarioError(f"{where}: {name} must be a non-empty list of ids, got {value!r}")
    for item in value:
        if not isinstance(item, str) or not item:
            raise ScenarioError(f"{where}: {name} has an invalid id {item!r}")
    if len(set(value)) != len(value):
        raise ScenarioError(f"{where}: {name} lists an id twice: {list(value)!r}")
    return tuple(value)


@dataclass(frozen=True)
class SumoFiles:
    """The SUMO inputs of a scenario (absolute paths).

    Attributes
    ----------
    net : Path
    routes, additional : tuple of Path
    step_length_s : float
        SUMO step (s).
    extra_args : tuple of str
        SUMO command-line options, applied on top of the configuration's.
    config : Path or None
        The user's SUMO configuration the files came from.
    config_options : tuple of (str, str)
        The configuration's other options as written (name, value); relative file names in them
        are relative to ``config``'s folder.
    """

    net: Path
    routes: tuple[Path, ...]
    additional: tuple[Path, ...] = ()
    step_length_s: float = 1.0
    extra_args: tuple[str, ...] = ()
    config: Path | None = None
    config_options: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        for path in (self.net, *self.routes, *self.additional):
            if not Path(path).is_file():
                raise ScenarioError(f"[sumo]: file {str(path)!r} does not exist")
        if not self.routes:
            raise ScenarioError("[sumo]: routes must list at least one routes file")
        _positive("[sumo]", "step_length_s", self.step_length_s)
        if any(not isinstance(a, str) for a in self.extra_args):
            raise ScenarioError(f"[sumo]: extra_args must be strings, got {self.extra_args!r}")
        for kind, paths in (("routes", self.routes), ("additional", self.additional)):
            if len(set(paths)) != len(paths):
                raise ScenarioError(f"[sumo]: {kind} lists a file twice: {[str(p) for p in paths]}")
        if self.config_options and self.config is None:
            raise ScenarioError("[sumo]: config_options need the config file they came from")


@dataclass(frozen=True)
class ControlSettings:
    """Control interval, analysis window and metering bounds.

    Attributes
    ----------
    interval_s : float
        Control interval t_c (s); a whole multiple of the SUMO step.
    burn_in_s : float
        Time before the analysis window (s), excluded from every metric.
    burn_in : {"dark", "law", "alinea"}
        ``dark``: meters show green throughout the burn-in (the stress case: the hour starts in a
        network that broke down unmetered); ``law``: the controller meters from the second
        burn-in interval on (the first one gives its first measurement); ``alinea``: the study's
        start, ALINEA at every meter from the second burn-in interval on whatever the controller,
        which takes over at the first step of the analysis window (its own first rate from
        ALINEA's last, so the switch is bumpless).
    duration_s : float
        Length of the analysis window (s); a whole number of control intervals.
    r_min_veh_h, r_max_veh_h : float
        Metering-rate bounds (veh/h).
    green_s : float
        Green time per vehicle M_G (s); red is (3600 - r M_G) / r.
    target_occupancy_pct : float
        Desired downstream occupancy ô (%), the same at every station (``target = "fixed"``).
    target : {"fixed", "auto"}
        ``auto``: each station's own target, the critical occupancy estimated from data and saved
        with a model (``targets_file``, or an MPC's own model file), stations without an estimate
        falling back to ``target_occupancy_pct``.
    targets_file : str or None
        Model file holding the per-station targets (resolved against the scenario's folder).
    max_wait_s : float
        Wait limit of a local ramp's vehicles (s): from wanting to join the ramp's queue to
        passing the meter; default 240 s (Minnesota's four minutes).
    max_wait_freeway_s : float
        Wait limit at a freeway-to-freeway ramp (``ramp_class = "freeway"``; s), default 120 s.
    activation : {"always", "occupancy", "flow"}
        When meters run (:mod:`rampnet.common.activation`): ``always`` (default), or dark until
        their reading, occupancy (%) or flow (veh/h), reaches ``activation_on`` and again once
        it falls below ``activation_off``. A meter's reading is its station's, or with
        ``activation_stations`` (:class:`MeterSpec`) the largest over its station and those.
    activation_on, activation_off : float or None
        The thresholds (% or veh/h), off below on.
    """

    interval_s: float = 120.0
    burn_in_s: float = 1800.0
    duration_s: float = 3600.0
    r_min_veh_h: float = 200.0
    r_max_veh_h: float = 1800.0
    green_s: float = 2.0
    target_occupancy_pct: float = 15.0
    target: str = "fixed"
    targets_file: str | None = None
    burn_in: str = "dark"
    max_wait_s: float = 240.0
    max_wait_freeway_s: float = 120.0
    activation: str = "always"
    activation_on: float | None = None
    activation_off: float | None = None

    def __post_init__(self) -> None:
        where = "[control]"
        ActivationSettings(self.activation, self.activation_on, self.activation_off)
        if self.burn_in not in BURN_IN_MODES:
            raise ScenarioError(
                f"{where}: burn_in must be one of {list(BURN_IN_MODES)}, got {self.burn_in!r}"
            )
        if self.target not in ("fixed", "auto"):
            raise ScenarioError(f'{where}: target must be "fixed" or "auto", got {self.target!r}')
        if self.targets_file is not None and not isinstance(self.targets_file, str):
            raise ScenarioError(f"{where}: targets_file must be a path, got {self.targets_file!r}")
        _positive(where, "interval_s", self.interval_s)
        _positive(where, "burn_in_s", self.burn_in_s, allow_zero=True)
        _positive(where, "duration_s", self.duration_s)
        _positive(where, "r_min_veh_h", self.r_min_veh_h)
        _positive(where, "r_max_veh_h", self.r_max_veh_h)
        _positive(where, "green_s", self.green_s)
        _positive(where, "target_occupancy_pct", self.target_occupancy_pct)
        if self.r_min_veh_h >= self.r_max_veh_h:
            raise ScenarioError(
                f"{where}: r_min_veh_h ({self.r_min_veh_h}) must be below r_max_veh_h "
                f"({self.r_max_veh_h})"
            )
        if self.r_max_veh_h * self.green_s > 3600.0 + 1e-9:
            raise ScenarioError(
                f"{where}: r_max_veh_h = {self.r_max_veh_h} with green_s = {self.green_s} needs "
                f"more than an hour of green per hour (r_max * green_s must be <= 3600)"
            )
        for name in ("max_wait_s", "max_wait_freeway_s"):
            check_wait_limit(where, name, getattr(self, name), self.r_max_veh_h)
        if self.target_occupancy_pct >= 100:
            raise ScenarioError(
                f"{where}: target_occupancy_pct must be below 100, got {self.target_occupancy_pct}"
            )
        for name in ("burn_in_s", "duration_s"):
            ratio = getattr(self, name) / self.interval_s
            if abs(ratio - round(ratio)) > 1e-9:
                raise ScenarioError(
                    f"{where}: {name} = {getattr(self, name)} is not a whole number of control "
                    f"intervals of {self.interval_s} s"
                )

    @property
    def activation_settings(self) -> ActivationSettings:
        """When the meters run, checked."""
        return ActivationSettings(self.activation, self.activation_on, self.activation_off)

    @property
    def steps(self) -> int:
        """Number of control intervals in the analysis window."""
        return round(self.duration_s / self.interval_s)

    @property
    def burn_in_steps(self) -> int:
        """Number of control intervals in the burn-in."""
        return round(self.burn_in_s / self.interval_s)


@dataclass(frozen=True)
class StationSpec:
    """A detector station: induction loops across the mainline lanes."""

    id: str
    loops: tuple[str, ...]


@dataclass(frozen=True)
class MeterSpec:
    """A ramp meter: the traffic light that actuates it and the ramp it holds.

    ``ramp_class`` is ``"local"`` or ``"freeway"`` (a freeway-to-freeway ramp); ``max_wait_s``
    (s) overrides its class's wait limit from ``[control]``. ``queue_detector`` and
    ``passage_detector`` (both or neither) are the ids of the E1 loops at the ramp's entrance
    and at its meter from which the queue the controllers read is estimated
    (:mod:`rampnet.sim.queue_estimate`); without them they read the exact count.

    ``activation_stations`` (with ``[control] activation`` other than ``always``) are stations
    whose readings switch the meter as well as its own: its activation reading is the largest
    occupancy (%) or flow (veh/h) over its ``station`` and these
    (:func:`rampnet.common.activation.zone_reading`), e.g. the next station downstream, which
    sees a queue spilling back before the meter's own does. Its own station may be listed too
    (it is always in the zone; listing it changes nothing); a station listed twice is an error.
    """

    id: str
    tls: str
    lanes: tuple[str, ...]
    queue_edges: tuple[str, ...]
    station: str
    queue_limit_veh: float | None = None
    ramp_class: str = "local"
    max_wait_s: float | None = None
    queue_detector: str | None = None
    passage_detector: str | None = None
    activation_stations: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        extra = self.activation_stations
        if not isinstance(extra, (list, tuple)):
            raise ScenarioError(
                f"meter {self.id!r}: activation_stations must be a list of station ids, "
                f"got {extra!r}"
            )
        for sid in extra:
            if not isinstance(sid, str) or not sid:
                raise ScenarioError(
                    f"meter {self.id!r}: activation_stations has an invalid station id {sid!r}"
                )
        twice = sorted({sid for sid in extra if list(extra).count(sid) > 1})
        if twice:
            raise ScenarioError(
                f"meter {self.id!r}: activation_stations lists {twice[0]!r} twice: {list(extra)!r}"
            )
        object.__setattr__(self, "activation_stations", tuple(extra))
        loops = (self.queue_detector, self.passage_detector)
        for name, value in zip(("queue_detector", "passage_detector"), loops, strict=True):
            if value is not None and (not isinstance(value, str) or not value):
                raise ScenarioError(
                    f"meter {self.id!r}: {name} must be a loop id (a non-empty string), "
                    f"got {value!r}"
                )
        if (self.queue_detector is None) != (self.passage_detector is None):
            raise ScenarioError(
                f"meter {self.id!r}: queue_detector = {self.queue_detector!r} and "
                f"passage_detector = {self.passage_detector!r}: give both loops or neither"
            )
        if self.queue_detector is not None and self.queue_detector == self.passage_detector:
            raise ScenarioError(
                f"meter {self.id!r}: queue_detector and passage_detector are the same loop "
                f"{self.queue_detector!r}; the entrance and the meter need a loop each"
            )
        if self.ramp_class not in RAMP_CLASSES:
            raise ScenarioError(
                f"meter {self.id!r}: ramp_class must be one of {list(RAMP_CLASSES)}, "
                f"got {self.ramp_class!r}"
            )

    @property
    def queue_loops(self) -> tuple[str, str] | None:
        """``(queue_detector, passage_detector)``, or None when the meter declares none."""
        if self.queue_detector is None or self.passage_detector is None:
            return None
        return self.queue_detector, self.passage_detector


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario file.

    Attributes
    ----------
    name, description : str
    path : Path
        The TOML file it came from.
    sumo : SumoFiles
    control : ControlSettings
    stations : tuple of StationSpec, shape (n,)
    meters : tuple of MeterSpec, shape (m,)
    queue_estimate : QueueEstimateSettings
        The detector queue estimator's settings (``[queue_estimate]``), for the meters that
        declare queue loops.
    """

    name: str
    description: str
    path: Path
    sumo: SumoFiles
    control: ControlSettings
    stations: tuple[StationSpec, ...]
    meters: tuple[MeterSpec, ...]
    queue_estimate: QueueEstimateSettings = QueueEstimateSettings()

    def __post_init__(self) -> None:
        if not self.stations:
            raise ScenarioError(f"scenario {self.name!r}: no [[stations]]")
        if not self.meters:
            raise ScenarioError(f"scenario {self.name!r}: no [[meters]]")
        _unique("station", [s.id for s in self.stations])
        _unique("meter", [m.id for m in self.meters])
        station_ids = {s.id for s in self.stations}
        for meter in self.meters:
            if meter.station not in station_ids:
                raise ScenarioError(
                    f"meter {meter.id!r}: station {meter.station!r} is not one of the "
                    f"scenario's stations {sorted(station_ids)}"
                )
            for sid in meter.activation_stations:
                if sid not in station_ids:
                    raise ScenarioError(
                        f"meter {meter.id!r}: activation_stations lists {sid!r}, which is not "
                        f"one of the scenario's stations {sorted(station_ids)}"
                    )
            if meter.activation_stations and self.control.activation_settings.always:
                raise ScenarioError(
                    f"meter {meter.id!r}: activation_stations = "
                    f"{list(meter.activation_stations)!r} would do nothing with [control] "
                    f'activation = "always" (the meter is never dark); set activation = '
                    f'"occupancy" or "flow" with its thresholds, or leave them out'
                )
        _disjoint("loop", [(s.id, s.loops) for s in self.stations], "station")
        _disjoint("lane", [(m.id, m.lanes) for m in self.meters], "meter")
        _disjoint("queue edge", [(m.id, m.queue_edges) for m in self.meters], "meter")
        _disjoint("queue loop", [(m.id, m.queue_loops or ()) for m in self.meters], "meter")
        station_loops = {lid: s.id for s in self.stations for lid in s.loops}
        for meter in self.meters:
            for lid in meter.queue_loops or ():
                if lid in station_loops:
                    raise ScenarioError(
                        f"meter {meter.id!r}: queue loop {lid!r} is a loop of station "
                        f"{station_loops[lid]!r}; a ramp's loops must be its own"
                    )
        for meter in self.meters:
            if meter.max_wait_s is not None:
                check_wait_limit(
                    f"meter {meter.id!r}", "max_wait_s", meter.max_wait_s, self.control.r_max_veh_h
                )

    @property
    def wait_limits_s(self) -> tuple[float, ...]:
        """Each meter's wait limit (s), shape (m,): its own ``max_wait_s``, else its class's."""
        control = self.control
        return tuple(
            m.max_wait_s
            if m.max_wait_s is not None
            else control.max_wait_freeway_s
            if m.ramp_class == "freeway"
            else control.max_wait_s
            for m in self.meters
        )

    @property
    def has_queue_loops(self) -> bool:
        """True when at least one meter declares queue loops (its queue is estimated)."""
        return any(m.queue_loops is not None for m in self.meters)

    @property
    def station_ids(self) -> tuple[str, ...]:
        return tuple(s.id for s in self.stations)

    @property
    def meter_ids(self) -> tuple[str, ...]:
        return tuple(m.id for m in self.meters)

    def station_index(self, station_id: str) -> int:
        """Position of a station in the state vector."""
        return self.station_ids.index(station_id)

    @property
    def activation_zones(self) -> tuple[tuple[int, ...], ...]:
        """Each meter's zone of stations, shape (m,): what switches it under ``activation``.

        Indices into :attr:`station_ids`: the meter's own station first, then its
        ``activation_stations`` in their order (its own station, if listed, once); for
        :func:`rampnet.common.activation.zone_reading`.
        """
        index = {sid: i for i, sid in enumerate(self.station_ids)}
        return tuple(
            tuple(dict.fromkeys(index[sid] for sid in (m.station, *m.activation_stations)))
            for m in self.meters
        )

    def with_control(self, **changes: Any) -> Scenario:
        """A copy with some control settings replaced (e.g. ``duration_s=600``), re-validated."""
        control = dataclasses.replace(self.control, **changes)
        return dataclasses.replace(self, control=control)


#: Ramp classes with a wait limit of their own in ``[control]``.
RAMP_CLASSES = ("local", "freeway")


def check_wait_limit(where: str, name: str, value: Any, r_max_veh_h: float) -> float:
    """A wait limit (s) that one metering cycle at r_max (3600 / r_max s) fits into.

    Raises
    ------
    ScenarioError
        Not a number, or shorter than that cycle: no rate could keep it.
    """
    limit = _positive(where, name, value)
    cycle = 3600.0 / r_max_veh_h
    if limit < cycle:
        raise ScenarioError(
            f"{where}: {name} = {value} s is shorter than one metering cycle at r_max "
            f"({r_max_veh_h:g} veh/h: {cycle:g} s); no rate can keep it"
        )
    return limit


def _unique(kind: str, ids: list[str]) -> None:
    seen: set[str] = set()
    for item in ids:
        if item in seen:
            raise ScenarioError(f"{kind} id {item!r} is defined twice")
        seen.add(item)


def _disjoint(kind: str, owners: list[tuple[str, tuple[str, ...]]], owner_kind: str) -> None:
    claimed: dict[str, str] = {}
    for owner, items in owners:
        for item in items:
            if item in claimed:
                raise ScenarioError(
                    f"{owner_kind}s {claimed[item]!r} and {owner!r} overlap: both claim "
                    f"{kind} {item!r}"
                )
            claimed[item] = owner


_TOP_KEYS = {"name", "description", "sumo", "control", "stations", "meters", "queue_estimate"}
_SUMO_KEYS = {"net", "routes", "additional", "step_length_s", "extra_args", "config"}
_STATION_KEYS = {"id", "loops"}
_METER_KEYS = {"id", "tls", "lanes", "queue_edges", "station", "queue_limit_veh", "ramp_class",
               "max_wait_s", "queue_detector", "passage_detector",
               "activation_stations"}  # fmt: skip
_METER_OPTIONAL = {"queue_limit_veh", "ramp_class", "max_wait_s", "queue_detector",
                   "passage_detector", "activation_stations"}  # fmt: skip


def _check_keys(where: str, table: Any, allowed: set[str], required: set[str]) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise ScenarioError(f"{where} must be a table, got {table!r}")
    unknown = set(table) - allowed
    if unknown:
        raise ScenarioError(
            f"{where}: unknown key(s) {sorted(unknown)}; allowed: {sorted(allowed)}"
        )
    missing = required - set(table)
    if missing:
        raise ScenarioError(f"{where}: missing key(s) {sorted(missing)}")
    return table


def _parse_station(i: int, raw: Any) -> StationSpec:
    table = _check_keys(f"[[stations]] #{i + 1}", raw, _STATION_KEYS, _STATION_KEYS)
    sid = table["id"]
    if not isinstance(sid, str) or not sid:
        raise ScenarioError(f"[[stations]] #{i + 1}: id must be a non-empty string, got {sid!r}")
    return StationSpec(id=sid, loops=_ids(f"station {sid!r}", "loops", table["loops"]))


def _parse_meter(i: int, raw: Any) -> MeterSpec:
    required = _METER_KEYS - _METER_OPTIONAL
    table = _check_keys(f"[[meters]] #{i + 1}", raw, _METER_KEYS, required)
    mid = table["id"]
    if not isinstance(mid, str) or not mid:
        raise ScenarioError(f"[[meters]] #{i + 1}: id must be a non-empty string, got {mid!r}")
    where = f"meter {mid!r}"
    for key in ("tls", "station"):
        if not isinstance(table[key], str) or not table[key]:
            raise ScenarioError(f"{where}: {key} must be a non-empty string, got {table[key]!r}")
    limit = table.get("queue_limit_veh")
    if limit is not None:
        limit = _positive(where, "queue_limit_veh", limit)
    max_wait = table.get("max_wait_s")
    if max_wait is not None:
        max_wait = _positive(where, "max_wait_s", max_wait)
    return MeterSpec(
        id=mid,
        tls=table["tls"],
        lanes=_ids(where, "lanes", table["lanes"]),
        queue_edges=_ids(where, "queue_edges", table["queue_edges"]),
        station=table["station"],
        queue_limit_veh=limit,
        ramp_class=table.get("ramp_class", "local"),
        max_wait_s=max_wait,
        queue_detector=table.get("queue_detector"),
        passage_detector=table.get("passage_detector"),
        activation_stations=_station_list(table.get("activation_stations", [])),
    )


def _station_list(value: Any) -> Any:
    """A TOML array as a tuple; anything else as it is, for :class:`MeterSpec` to name."""
    return tuple(value) if isinstance(value, list) else value


def _paths(base: Path, where: str, value: Any) -> tuple[Path, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or any(not isinstance(v, str) for v in value):
        raise ScenarioError(f"{where} must be a file name or a list of file names, got {value!r}")
    return tuple((base / v).resolve() for v in value)


def _parse_sumo(base: Path, raw: Any) -> SumoFiles:
    sumo_table = _check_keys("[sumo]", raw, _SUMO_KEYS, set())
    extra_args = sumo_table.get("extra_args", [])
    if not isinstance(extra_args, list):
        raise ScenarioError(f"[sumo]: extra_args must be a list of strings, got {extra_args!r}")
    routes = _paths(base, "[sumo] routes", sumo_table.get("routes", []))
    additional = _paths(base, "[sumo] additional", sumo_table.get("additional", []))
    if "config" not in sumo_table:
        missing = sorted({"net", "routes"} - set(sumo_table))
        if missing:
            raise ScenarioError(f"[sumo]: missing key(s) {missing} (or a SUMO config = ...)")
        (net,) = _paths(base, "[sumo] net", sumo_table["net"])
        return SumoFiles(
            net=net,
            routes=routes,
            additional=additional,
            step_length_s=sumo_table.get("step_length_s", 1.0),
            extra_args=tuple(extra_args),
        )
    value = sumo_table["config"]
    if not isinstance(value, str) or not value:
        raise ScenarioError(f"[sumo]: config must be the path of a .sumocfg file, got {value!r}")
    config = read_sumo_config(base / value)
    where = f"[sumo] with config {str(config.path)!r}"
    if "net" in sumo_table:
        raise ScenarioError(f"{where}: give the network in [sumo] net or in the config, not both")
    if config.net is None:
        raise ScenarioError(f"{where}: the config names no net-file, and [sumo] has no net")
    step = sumo_table.get("step_length_s", config.step_length_s)
    if config.step_length_s is not None and step != config.step_length_s:
        raise ScenarioError(
            f"{where}: step_length_s = {step} differs from the config's step-length "
            f"{config.step_length_s}"
        )
    return SumoFiles(
        net=config.net,
        routes=(*config.routes, *routes),
        additional=(*config.additional, *additional),
        step_length_s=1.0 if step is None else step,
        extra_args=tuple(extra_args),
        config=config.path,
        config_options=config.options,
    )


def parse_scenario(data: Mapping[str, Any], path: Path) -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML mapping; paths resolve against ``path``."""
    table = _check_keys(f"scenario {str(path)!r}", dict(data), _TOP_KEYS, {"sumo", "stations"})
    base = path.parent
    sumo = _parse_sumo(base, table["sumo"])
    control_raw = table.get("control", {})
    allowed = {f.name for f in dataclasses.fields(ControlSettings)}
    _check_keys("[control]", control_raw, allowed, set())
    if isinstance(control_raw.get("targets_file"), str):
        targets_file = str((base / control_raw["targets_file"]).resolve())
        control_raw = {**control_raw, "targets_file": targets_file}
    try:
        control = ControlSettings(**control_raw)
    except TypeError as exc:  # pragma: no cover - keys are checked above
        raise ScenarioError(f"[control]: {exc}") from exc
    steps_per_interval = control.interval_s / sumo.step_length_s
    if abs(steps_per_interval - round(steps_per_interval)) > 1e-9:
        raise ScenarioError(
            f"[control]: interval_s = {control.interval_s} is not a whole number of SUMO steps "
            f"of {sumo.step_length_s} s"
        )
    stations_raw = table["stations"]
    meters_raw = table.get("meters", [])
    if not isinstance(stations_raw, list) or not isinstance(meters_raw, list):
        raise ScenarioError("[[stations]] and [[meters]] must be arrays of tables")
    name = table.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise ScenarioError(f"scenario name must be a non-empty string, got {name!r}")
    estimate_raw = table.get("queue_estimate", {})
    allowed = {f.name for f in dataclasses.fields(QueueEstimateSettings)}
    _check_keys("[queue_estimate]", estimate_raw, allowed, set())
    return Scenario(
        name=name,
        description=str(table.get("description", "")),
        path=path,
        sumo=sumo,
        control=control,
        stations=tuple(_parse_station(i, s) for i, s in enumerate(stations_raw)),
        meters=tuple(_parse_meter(i, m) for i, m in enumerate(meters_raw)),
        queue_estimate=QueueEstimateSettings(**estimate_raw),
    )


def load_scenario(path: str | Path) -> Scenario:
    """Load and check a scenario file.

    Parameters
    ----------
    path : str or Path
        The scenario TOML file. Bundled scenario names (``"glendale"``) are resolved by
        :func:`networks.load_scenario`, which builds the network first.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        If the file is missing, is not valid TOML, or has an invalid entry (the message names it).
    """
    path = Path(path).resolve()
    if not path.is_file():
        raise ScenarioError(f"scenario file {str(path)!r} does not exist")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"scenario file {str(path)!r} is not valid TOML: {exc}") from exc
    return parse_scenario(data, path)
