"""Reward functions for the ParallelEnv, by name.

A reward function maps one interval's measurement to one reward per meter, shape (m,):

* ``shared_tts``: every meter gets −TTS of the interval (veh·h);
* ``local_tts``: each meter gets minus its share of that TTS, its own ramp's vehicle-hours plus
  the rest of the network's apportioned by its station's occupancy (:func:`tts_shares`); the
  rewards sum to −TTS;
* ``local_occupancy``: each meter gets −|occ − ô| of its own station (%).

Rewards
that measure occupancy from a target use the per-station targets the controllers track: under
``target = "auto"`` those come from a model file, which the world does not read; the caller
passes them (``rampnet.coordinator.identification.model_io.station_targets``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from rampnet.common.errors import ConfigError
from rampnet.common.scenario import Scenario
from rampnet.sim.measurement import IntervalMeasurement

__all__ = ["REWARDS", "RewardFn", "make_reward", "tts_shares"]

RewardFn = Callable[[IntervalMeasurement], np.ndarray]


def _shared_tts(scenario: Scenario, targets_pct: np.ndarray) -> RewardFn:
    """Every agent gets −TTS of the interval (veh·h): the network objective, shared."""
    m = len(scenario.meters)

    def reward(measurement: IntervalMeasurement) -> np.ndarray:
        return np.full(m, -measurement.tts_veh_h)

    return reward


def _local_tts(scenario: Scenario, targets_pct: np.ndarray) -> RewardFn:
    """Each agent gets minus its share of the interval's TTS (veh·h); the shares sum to TTS.

    Meter i's share is its own ramp's vehicle-hours plus a part of the rest::

        ramp_i     = ramp_time_veh_s[i] / 3600                    (queue + backlog, veh·h)
        rest       = tts_veh_h − Σ_j ramp_j                       (mainline and all else, veh·h)
        w_i        = o_i / Σ_j o_j,  o_i = occupancy (%) of the station meter i reads
        reward_i   = −(ramp_i + w_i · rest)

    so the meter whose station is more occupied carries more of the mainline's time. A NaN
    occupancy counts as 0; where every o_j is 0, the rest is split equally (w_i = 1/m). Meters
    that read the same station each get that station's weight.
    """
    station_of = np.array([scenario.station_index(meter.station) for meter in scenario.meters])
    return lambda measurement: -tts_shares(measurement, station_of)


def tts_shares(measurement: IntervalMeasurement, station_of: np.ndarray) -> np.ndarray:
    """Each meter's share of the interval's TTS (veh·h), shape (m,); they sum to TTS.

    Parameters
    ----------
    measurement : IntervalMeasurement
    station_of : ndarray of int, shape (m,)
        The station each meter reads (scenario order).

    Returns
    -------
    ndarray, shape (m,)
        ``ramp_i + w_i · rest`` as :func:`_local_tts` defines them (veh·h).
    """
    ramp_veh_h = np.asarray(measurement.ramp_time_veh_s, dtype=float) / 3600.0
    rest_veh_h = measurement.tts_veh_h - float(ramp_veh_h.sum())
    occupancy = np.nan_to_num(np.asarray(measurement.occupancy_pct, dtype=float)[station_of])
    total = float(occupancy.sum())
    weights = occupancy / total if total > 0 else np.full(len(station_of), 1.0 / len(station_of))
    return ramp_veh_h + weights * rest_veh_h


def _local_occupancy(scenario: Scenario, targets_pct: np.ndarray) -> RewardFn:
    """Each agent gets −|occ − ô| of the station its local law reads (%), ô that station's."""
    station_of = np.array([scenario.station_index(meter.station) for meter in scenario.meters])
    target = targets_pct[station_of]

    def reward(measurement: IntervalMeasurement) -> np.ndarray:
        return -np.abs(measurement.occupancy_pct[station_of] - target)

    return reward


REWARDS: dict[str, Callable[[Scenario, np.ndarray], RewardFn]] = {
    "shared_tts": _shared_tts,
    "local_occupancy": _local_occupancy,
    "local_tts": _local_tts,
}
_USE_TARGETS = frozenset({"local_occupancy"})


def make_reward(
    name: str, scenario: Scenario, targets_pct: Sequence[float] | np.ndarray | None = None
) -> RewardFn:
    """The reward function ``name`` (one of :data:`REWARDS`) for ``scenario``.

    Parameters
    ----------
    name : str
    scenario : Scenario
    targets_pct : array_like of shape (n,), optional
        Per-station target occupancy (%); required under ``target = "auto"`` by the rewards
        that use one, else the scenario's ``target_occupancy_pct`` at every station.

    Raises
    ------
    ConfigError
        An unknown name, targets of the wrong shape, or ``auto`` without targets.
    """
    if name not in REWARDS:
        raise ConfigError(f"unknown reward {name!r}; choose one of {sorted(REWARDS)}")
    control, n = scenario.control, len(scenario.station_ids)
    if targets_pct is None:
        if control.target == "auto" and name in _USE_TARGETS:
            raise ConfigError(
                f'reward {name!r} on scenario {scenario.name!r} (target = "auto") needs the '
                f"per-station targets (targets_pct), e.g. from model_io.station_targets"
            )
        targets_pct = np.full(n, control.target_occupancy_pct)
    targets = np.array(targets_pct, dtype=float)
    if targets.shape != (n,) or not np.all(np.isfinite(targets)):
        raise ConfigError(f"targets_pct must be {n} finite occupancies (%), got {targets_pct!r}")
    return REWARDS[name](scenario, targets)
