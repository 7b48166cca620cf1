"""Meters that run only when needed: switched on and off by their stations, with hysteresis.

Field practice (Minnesota's meters, for one, run only when congestion calls for them): a meter is
dark (all green) in free flow and switches on when its downstream station's occupancy (or flow)
reaches an *on* threshold; it switches off again only once the reading falls below a lower *off*
threshold, so that a reading hovering around one threshold does not switch the meter every
interval. Every law and the MPC run unchanged beneath it: while a meter is dark its law still
sees every measurement (the applied rate it reads is r_max, what a dark meter lets through), and
the interval after it switches on the law's rate applies.

A zone of stations: a meter may also be switched by stations further downstream (a scenario
meter's ``activation_stations``, as Minnesota's stratified zone metering looks at several
downstream stations), so that a queue spilling back from downstream switches it on when the
first of them sees it rather than an interval later, when it reaches its own station. Its
reading is then the largest over its own station and those (:func:`zone_reading`), one maximum
for occupancy and one for flow; the hysteresis is the same.

A reading that is unusable (NaN, infinite, negative) keeps the meter as it was; in a zone an
unusable station is left out of the maximum, and only a zone with no usable station at all keeps
the meter as it was.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

from rampnet.common.errors import ConfigError, ScenarioError

__all__ = [
    "ACTIVATION_MODES",
    "ActivationSettings",
    "MeterActivation",
    "Readings",
    "ZoneReading",
    "zone_reading",
]


class Readings(Protocol):
    """Per-station readings indexed by station: a list, a tuple or a 1-D numpy array."""

    def __len__(self) -> int: ...

    def __getitem__(self, index: int, /) -> Any: ...


#: What switches a meter: ``always`` (it is never dark), or its station's ``occupancy`` (%) or
#: ``flow`` (veh/h, summed over the station's lanes).
ACTIVATION_MODES = ("always", "occupancy", "flow")


@dataclass(frozen=True)
class ActivationSettings:
    """When meters run.

    Parameters
    ----------
    mode : {"always", "occupancy", "flow"}
        What switches a meter (:data:`ACTIVATION_MODES`).
    on : float or None
        The reading at or above which a dark meter switches on (% or veh/h).
    off : float or None
        The reading below which a running meter switches off, below ``on``.

    Raises
    ------
    ScenarioError
        An unknown mode, a threshold missing, negative or not finite, or ``off >= on``.
    """

    mode: str = "always"
    on: float | None = None
    off: float | None = None

    def __post_init__(self) -> None:
        where = "[control] activation"
        if self.mode not in ACTIVATION_MODES:
            raise ScenarioError(
                f"{where} must be one of {list(ACTIVATION_MODES)}, got {self.mode!r}"
            )
        if self.mode == "always":
            if self.on is not None or self.off is not None:
                raise ScenarioError(
                    f'{where} = "always" takes no thresholds, got activation_on = {self.on!r}, '
                    f"activation_off = {self.off!r}"
                )
            return
        for name, value in (("activation_on", self.on), ("activation_off", self.off)):
            if (
                value is None
                or isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
                or value < 0
            ):
                raise ScenarioError(
                    f"{where} = {self.mode!r} needs {name}, a finite number >= 0, got {value!r}"
                )
        if self.mode == "occupancy" and float(self.on) > 100.0:  # type: ignore[arg-type]
            raise ScenarioError(f"[control] activation_on = {self.on} % is above 100 %")
        if not float(self.off) < float(self.on):  # type: ignore[arg-type]
            raise ScenarioError(
                f"[control] activation_off = {self.off} must be below activation_on = {self.on} "
                f"(hysteresis: off below on)"
            )

    @property
    def always(self) -> bool:
        return self.mode == "always"


class MeterActivation:
    """One meter's on/off state under :class:`ActivationSettings`.

    Parameters
    ----------
    settings : ActivationSettings
    active : bool
        The state before the first reading (default: dark, unless ``mode = "always"``).
    """

    def __init__(self, settings: ActivationSettings, active: bool = False) -> None:
        if not isinstance(settings, ActivationSettings):
            raise ConfigError(f"MeterActivation needs ActivationSettings, got {settings!r}")
        self.settings = settings
        self.active = True if settings.always else bool(active)

    def update(self, occupancy_pct: float, flow_veh_h: float) -> bool:
        """Take the interval's reading; return whether the meter runs next interval.

        Parameters
        ----------
        occupancy_pct : float
            The downstream station's occupancy over the interval (%), or the largest over the
            meter's zone of stations (:func:`zone_reading`).
        flow_veh_h : float
            Its flow (veh/h), or the zone's largest.

        Returns
        -------
        bool
            Whether the meter runs next interval; an unusable reading (NaN, infinite, negative)
            keeps it as it was.
        """
        settings = self.settings
        if settings.always:
            return True
        value = occupancy_pct if settings.mode == "occupancy" else flow_veh_h
        try:
            reading = float(value)
        except (TypeError, ValueError):
            return self.active
        if not math.isfinite(reading) or reading < 0:
            return self.active
        if self.active and reading < float(settings.off):  # type: ignore[arg-type]
            self.active = False
        elif not self.active and reading >= float(settings.on):  # type: ignore[arg-type]
            self.active = True
        return self.active

    def update_zone(
        self,
        occupancy_pct: Readings,
        flow_veh_h: Readings,
        stations: Sequence[int],
    ) -> bool:
        """Take the interval's readings of every station; the meter's zone switches it.

        :meth:`update` with :func:`zone_reading` of ``stations``: with its own station alone,
        exactly :meth:`update` of that station's reading.

        Parameters
        ----------
        occupancy_pct : sequence of float, shape (n,)
            Every station's occupancy over the interval (%), in scenario order.
        flow_veh_h : sequence of float, shape (n,)
            Every station's flow over the interval (veh/h).
        stations : sequence of int
            The meter's zone: indices into the two, its own station's first
            (:attr:`rampnet.common.scenario.Scenario.activation_zones`).

        Returns
        -------
        bool
            Whether the meter runs next interval.
        """
        return self.update(*zone_reading(occupancy_pct, flow_veh_h, stations))

    def reset(self, active: bool = False) -> None:
        """Back to the state before the first reading."""
        self.active = True if self.settings.always else bool(active)


class ZoneReading(NamedTuple):
    """A meter's activation reading over its zone of stations.

    Attributes
    ----------
    occupancy_pct : float
        The largest usable occupancy over the zone's stations (%); NaN when none is usable.
    flow_veh_h : float
        The largest usable flow over them (veh/h); NaN when none is usable.
    """

    occupancy_pct: float
    flow_veh_h: float


def _usable(value: object) -> float | None:
    """``value`` as a reading, or None when it is not one (not a number, NaN, inf, negative)."""
    if isinstance(value, bool):
        return None
    try:
        reading = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return reading if math.isfinite(reading) and reading >= 0 else None


def _zone_max(values: Readings, stations: Sequence[int]) -> float:
    usable = [r for r in (_usable(values[i]) for i in stations) if r is not None]
    return max(usable) if usable else math.nan


def zone_reading(
    occupancy_pct: Readings, flow_veh_h: Readings, stations: Sequence[int]
) -> ZoneReading:
    """The activation reading of a meter whose zone is ``stations``: the maximum over them.

    The one rule for the in-process runs (:meth:`MeterActivation.update_zone`) and the bridge,
    which puts it into each meter's measurement for its agent. Occupancy and flow are maximised
    separately (the mode picks one); a station whose reading is unusable (NaN, infinite,
    negative) is left out, and where no station's is usable the result is NaN, which
    :meth:`MeterActivation.update` takes as "keep the meter as it was".

    Parameters
    ----------
    occupancy_pct : sequence of float, shape (n,)
        Every station's occupancy over the interval (%), in scenario order.
    flow_veh_h : sequence of float, shape (n,)
        Every station's flow over the interval (veh/h), same order.
    stations : sequence of int
        The zone: indices of the meter's stations into the two (its own station and its
        ``activation_stations``); at least one.

    Returns
    -------
    ZoneReading
        The largest occupancy (%) and the largest flow (veh/h) over the zone.

    Raises
    ------
    ConfigError
        An empty zone, the two readings of different lengths, or an index that is not one of
        theirs.
    """
    n = len(occupancy_pct)
    if len(flow_veh_h) != n:
        raise ConfigError(
            f"zone_reading: {n} occupancy readings but {len(flow_veh_h)} flow readings"
        )
    if len(stations) == 0:
        raise ConfigError("zone_reading: a meter's zone needs at least its own station")
    zone = []
    for i in stations:
        try:
            index = -1 if isinstance(i, bool) else operator.index(i)
        except TypeError:
            index = -1
        if not 0 <= index < n:
            raise ConfigError(
                f"zone_reading: station index {i!r} is not one of the {n} stations' (0..{n - 1})"
            )
        zone.append(index)
    return ZoneReading(_zone_max(occupancy_pct, zone), _zone_max(flow_veh_h, zone))
