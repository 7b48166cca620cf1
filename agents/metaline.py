"""METALINE: multivariable ALINEA over all ramps and stations, with gain matrices.

After Papageorgiou, Blosseville & Haj-Salem, "Modelling and real-time control of traffic flow on
the southern part of Boulevard Périphérique in Paris: Part II: Coordinated on-ramp metering",
Transp. Res. A 24(5), 1990. With m meters and n stations,

    r(k) = r(k-1) - K1 [o(k) - o(k-1)] + K2 [ô - o(k)],

r (m,) the metering rates (veh/h), o (n,) the station occupancies (%), ô (n,) their targets and
K1, K2 (m x n) gain matrices (veh/h per %). Each row is clipped to the meter's bounds; r(k-1) is
the rate last *applied* (windup-free and bumpless, like the local laws), o(k-1) the last good
occupancy of each station (a station without one yet contributes no K1 term, as PI-ALINEA drops
its P term on its first step).

The paper designs K1 and K2 by linear-quadratic optimisation on a linearised model of the site.
Without a model, :func:`default_gains` builds the gains this module uses by default: K1 puts
PI-ALINEA's K_P on each meter's own station, K2 puts ALINEA's K_R on it and couples the meter to
the stations downstream of it, K_R x ``coupling``^h for the station h hops downstream
(h <= ``coupling_hops``), so a ramp also holds back when the stations its traffic drives into
are over target. With ``coupling = 0`` the law is PI-ALINEA at every ramp. Other gains come from a
TOML file (:func:`load_gains`).

A ramp whose gain row uses a station whose occupancy is unusable (NaN, infinite, negative, above
100 %) falls back to ALINEA on its own station for that step (holding its last rate if that one is
bad too), and the decision's note names the stations and values. No SUMO, no ``sim`` import.
"""

from __future__ import annotations

import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from numbers import Integral
from pathlib import Path

import numpy as np

from rampnet.agents.laws import check_applied_rate, field_problem
from rampnet.common.checks import config_nonnegative, config_positive
from rampnet.common.errors import ConfigError, MeasurementError
from rampnet.common.rates import RateBounds

__all__ = [
    "Metaline",
    "MetalineConfig",
    "MetalineDecision",
    "MetalineDesign",
    "MetalineGains",
    "default_gains",
    "load_gains",
]


def _matrix(name: str, value: object) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(
            f"METALINE gain {name} must be a matrix of numbers, got {value!r}"
        ) from None
    if array.ndim != 2 or 0 in array.shape:
        raise ConfigError(
            f"METALINE gain {name} must be a non-empty (m x n) matrix, got shape {array.shape}"
        )
    if not np.isfinite(array).all():
        raise ConfigError(f"METALINE gain {name} must be finite, got {array.tolist()!r}")
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class MetalineGains:
    """The gain matrices of METALINE.

    Parameters
    ----------
    k1 : array_like, shape (m, n)
        Gains on the occupancy change o(k) - o(k-1) (veh/h per %).
    k2 : array_like, shape (m, n)
        Gains on the occupancy error ô - o(k) (veh/h per %).

    Raises
    ------
    ConfigError
        If a matrix is not a finite 2-D array or the two shapes differ.
    """

    k1: np.ndarray
    k2: np.ndarray

    def __post_init__(self) -> None:
        k1, k2 = _matrix("k1", self.k1), _matrix("k2", self.k2)
        if k1.shape != k2.shape:
            raise ConfigError(f"METALINE gains k1 {k1.shape} and k2 {k2.shape} differ in shape")
        object.__setattr__(self, "k1", k1)
        object.__setattr__(self, "k2", k2)

    @property
    def shape(self) -> tuple[int, int]:
        """(m meters, n stations)."""
        m, n = self.k1.shape
        return m, n


@dataclass(frozen=True)
class MetalineDesign:
    """How :func:`default_gains` builds the gains.

    Parameters
    ----------
    k_p : float, default 35.0
        K1 on each meter's own station (veh/h per %), >= 0; the study's PI-ALINEA K_P.
    k_r : float, default 70.0
        K2 on each meter's own station (veh/h per %), > 0; the study's ALINEA K_R.
    coupling : float, default 0.5
        Factor per hop of K2 on the stations downstream, in [0, 1]; this project's choice.
    coupling_hops : int, default 1
        Farthest downstream station coupled (hops, >= 0; 0: none).

    Raises
    ------
    ConfigError
        If a value is not finite or out of its range.
    """

    k_p: float = 35.0
    k_r: float = 70.0
    coupling: float = 0.5
    coupling_hops: int = 1

    def __post_init__(self) -> None:
        owner = "MetalineDesign"
        object.__setattr__(self, "k_p", config_nonnegative(owner, "k_p", self.k_p))
        object.__setattr__(self, "k_r", config_positive(owner, "k_r", self.k_r))
        coupling = config_nonnegative(owner, "coupling", self.coupling)
        if coupling > 1.0:
            raise ConfigError(f"{owner}.coupling must be in [0, 1], got {coupling!r}")
        object.__setattr__(self, "coupling", coupling)
        hops = self.coupling_hops
        if isinstance(hops, bool) or not isinstance(hops, Integral) or hops < 0:
            raise ConfigError(f"{owner}.coupling_hops must be an integer >= 0, got {hops!r}")


def default_gains(
    meter_stations: Sequence[int], hops: np.ndarray, design: MetalineDesign | None = None
) -> MetalineGains:
    """The default METALINE gains (see the module docstring).

    Parameters
    ----------
    meter_stations : sequence of int, shape (m,)
        Index of each meter's own station.
    hops : ndarray, shape (n, n)
        ``hops[a, b]``: fewest station-graph arcs from station a down to station b (0 on the
        diagonal, inf when b is not downstream of a).
    design : MetalineDesign, optional
        Gains and coupling (default ``MetalineDesign()``).

    Returns
    -------
    MetalineGains
        k1, k2 of shape (m, n).

    Raises
    ------
    ConfigError
        If ``hops`` is not square or a station index is out of range.
    """
    design = MetalineDesign() if design is None else design
    hops = np.asarray(hops, dtype=float)
    n = hops.shape[0] if hops.ndim == 2 else -1
    if hops.ndim != 2 or hops.shape[1] != n:
        raise ConfigError(f"station hop matrix must be square, got shape {hops.shape}")
    m = len(meter_stations)
    k1, k2 = np.zeros((m, n)), np.zeros((m, n))
    for i, s in enumerate(meter_stations):
        if not 0 <= s < n:
            raise ConfigError(f"meter {i}'s station index {s} is not one of {n} stations")
        k1[i, s] = design.k_p
        near = hops[s] <= design.coupling_hops
        k2[i, near] = design.k_r * design.coupling ** hops[s, near]
    return MetalineGains(k1, k2)


def load_gains(
    path: str | Path, station_ids: Sequence[str], meter_ids: Sequence[str]
) -> MetalineGains:
    """Read METALINE gain matrices from a TOML file.

    The file holds ``k1`` and ``k2``, each a list of m rows (meters, scenario order) of n numbers
    (stations, scenario order), and optionally ``meters`` and ``stations``, the id lists the rows
    and columns are in, which must then be the scenario's::

        meters = ["M1", "M2"]
        stations = ["S1", "S2"]
        k1 = [[35, 0], [0, 35]]
        k2 = [[70, 35], [0, 70]]

    Parameters
    ----------
    path : str or Path
    station_ids, meter_ids : sequence of str
        The scenario's stations (n) and meters (m), in order.

    Returns
    -------
    MetalineGains

    Raises
    ------
    ConfigError
        If the file is missing or not TOML, has other keys, or the ids or shapes are not the
        scenario's.
    """
    path = Path(path)
    try:
        table = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"METALINE gains file {str(path)!r} does not exist") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"METALINE gains file {str(path)!r} is not valid TOML: {exc}") from exc
    allowed = {"k1", "k2", "meters", "stations"}
    unknown = sorted(set(table) - allowed)
    missing = sorted({"k1", "k2"} - set(table))
    if unknown or missing:
        raise ConfigError(
            f"METALINE gains file {str(path)!r}: unknown keys {unknown}, missing "
            f"keys {missing}; keys: {sorted(allowed)}"
        )
    for key, expected in (("meters", list(meter_ids)), ("stations", list(station_ids))):
        if key in table and list(table[key]) != expected:
            raise ConfigError(
                f"METALINE gains file {str(path)!r}: {key} {table[key]!r} are not "
                f"the scenario's {expected!r}"
            )
    gains = MetalineGains(table["k1"], table["k2"])
    if gains.shape != (len(meter_ids), len(station_ids)):
        raise ConfigError(
            f"METALINE gains file {str(path)!r}: matrices are {gains.shape}, the scenario needs "
            f"({len(meter_ids)} meters, {len(station_ids)} stations)"
        )
    return gains


@dataclass(frozen=True)
class MetalineConfig:
    """What METALINE needs besides its gains.

    Parameters
    ----------
    meter_ids : tuple of str, shape (m,)
    station_ids : tuple of str, shape (n,)
    meter_stations : tuple of int, shape (m,)
        Index of each meter's own station (for the ALINEA fallback).
    target_occupancy_pct : tuple of float, shape (n,)
        Occupancy target ô of each station (%), in (0, 100).
    gains : MetalineGains
        Shape (m, n).
    bounds : RateBounds, optional
        Admissible rates of every meter (default ``RateBounds()``).
    fallback_k_r : float, default 70.0
        ALINEA gain of the fallback (veh/h per %), > 0.

    Raises
    ------
    ConfigError
        On a shape mismatch or a bad value.
    """

    meter_ids: tuple[str, ...]
    station_ids: tuple[str, ...]
    meter_stations: tuple[int, ...]
    target_occupancy_pct: tuple[float, ...]
    gains: MetalineGains
    bounds: RateBounds = field(default_factory=RateBounds)
    fallback_k_r: float = 70.0

    def __post_init__(self) -> None:
        owner = "MetalineConfig"
        m, n = len(self.meter_ids), len(self.station_ids)
        if not isinstance(self.gains, MetalineGains) or self.gains.shape != (m, n):
            raise ConfigError(f"{owner}.gains must be MetalineGains of shape ({m}, {n})")
        stations = tuple(int(s) for s in self.meter_stations)
        if len(stations) != m or any(not 0 <= s < n for s in stations):
            raise ConfigError(
                f"{owner}.meter_stations must give each of the {m} meters a "
                f"station index below {n}, got {self.meter_stations!r}"
            )
        if len(self.target_occupancy_pct) != n:
            raise ConfigError(
                f"{owner}.target_occupancy_pct must hold {n} values, got "
                f"{self.target_occupancy_pct!r}"
            )
        targets = tuple(
            config_positive(owner, f"target_occupancy_pct[{sid}]", t)
            for sid, t in zip(self.station_ids, self.target_occupancy_pct, strict=True)
        )
        if any(t >= 100.0 for t in targets):
            raise ConfigError(
                f"{owner}.target_occupancy_pct must hold {n} values in (0, 100) %, "
                f"got {self.target_occupancy_pct!r}"
            )
        if not isinstance(self.bounds, RateBounds):
            raise ConfigError(f"{owner}.bounds must be a RateBounds, got {self.bounds!r}")
        object.__setattr__(self, "meter_ids", tuple(self.meter_ids))
        object.__setattr__(self, "station_ids", tuple(self.station_ids))
        object.__setattr__(self, "meter_stations", stations)
        object.__setattr__(self, "target_occupancy_pct", targets)
        object.__setattr__(
            self, "fallback_k_r", config_positive(owner, "fallback_k_r", self.fallback_k_r)
        )


@dataclass(frozen=True)
class MetalineDecision:
    """One METALINE step.

    Attributes
    ----------
    rates_veh_h : tuple of float, shape (m,)
        Rates for the next interval (veh/h), within the bounds.
    sources : tuple of str, shape (m,)
        ``metaline``, or ``local`` where the ramp fell back to ALINEA.
    notes : tuple of (str or None), shape (m,)
        Why a ramp fell back (the stations and their values); None otherwise.
    """

    rates_veh_h: tuple[float, ...]
    sources: tuple[str, ...]
    notes: tuple[str | None, ...]


class Metaline:
    """METALINE with its memory of the last good occupancies.

    Parameters
    ----------
    config : MetalineConfig
    """

    name = "metaline"

    def __init__(self, config: MetalineConfig) -> None:
        if not isinstance(config, MetalineConfig):
            raise ConfigError(f"Metaline needs a MetalineConfig, got {config!r}")
        self.config = config
        n = len(config.station_ids)
        self._previous = np.full(n, np.nan)
        k1, k2 = config.gains.k1, config.gains.k2
        self._uses = [np.flatnonzero((k1[i] != 0) | (k2[i] != 0)) for i in range(len(k1))]

    @property
    def previous_occupancy_pct(self) -> np.ndarray:
        """The last good occupancy of each station (%, shape (n,)); NaN where none yet."""
        return self._previous.copy()

    def decide(
        self, occupancy_pct: Sequence[float], last_applied_veh_h: Sequence[float]
    ) -> MetalineDecision:
        """One step from the station occupancies of the interval that just ended.

        Parameters
        ----------
        occupancy_pct : sequence of float, shape (n,)
            Station occupancies (%), scenario order; bad values are reported, not raised.
        last_applied_veh_h : sequence of float, shape (m,)
            Rate applied at each meter during that interval (veh/h).

        Returns
        -------
        MetalineDecision

        Raises
        ------
        MeasurementError
            If the lengths are not (n,) and (m,).
        RateOutOfRangeError
            If a last applied rate is not finite or outside the bounds.
        """
        c = self.config
        n, m = len(c.station_ids), len(c.meter_ids)
        if len(occupancy_pct) != n or len(last_applied_veh_h) != m:
            raise MeasurementError(
                f"METALINE needs {n} occupancies and {m} applied rates, got "
                f"{len(occupancy_pct)} and {len(last_applied_veh_h)}"
            )
        last = np.array([check_applied_rate(r, c.bounds) for r in last_applied_veh_h])
        problems = [field_problem("occupancy_pct", v) for v in occupancy_pct]
        good = np.array([p is None for p in problems])
        occ = np.array(
            [float(v) if ok else np.nan for v, ok in zip(occupancy_pct, good, strict=True)]
        )
        target = np.array(c.target_occupancy_pct)
        change = np.where(good & ~np.isnan(self._previous), occ - self._previous, 0.0)
        error = np.where(good, target - occ, 0.0)
        raw = last - c.gains.k1 @ change + c.gains.k2 @ error
        rates: list[float] = []
        sources: list[str] = []
        notes: list[str | None] = []
        for i in range(m):
            bad = [j for j in self._uses[i] if not good[j]]
            if not bad:
                rates.append(c.bounds.clip(float(raw[i])))
                sources.append("metaline")
                notes.append(None)
                continue
            own = c.meter_stations[i]
            if good[own]:
                rate = c.bounds.clip(last[i] + c.fallback_k_r * (target[own] - occ[own]))
                how = "ALINEA fallback on station " + repr(c.station_ids[own])
            else:
                rate, how = float(last[i]), f"held last applied rate {last[i]:g} veh/h"
            reasons = "; ".join(f"station {c.station_ids[j]!r}: {problems[j]}" for j in bad)
            rates.append(float(rate))
            sources.append("local")
            notes.append(f"{how}: {reasons}")
        self._previous = np.where(good, occ, self._previous)
        return MetalineDecision(tuple(rates), tuple(sources), tuple(notes))

    def reset(self) -> None:
        """Forget the last good occupancies; the next step has no K1 term."""
        self._previous = np.full(len(self.config.station_ids), np.nan)

    def __repr__(self) -> str:
        return f"Metaline(config={self.config!r})"
