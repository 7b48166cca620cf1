"""Observations of the ramp-metering agents, built from one interval's measurement.

One source for :class:`~rampnet.sim.ramp_env.RampMeteringEnv` and for controllers that run a policy
trained on it (:mod:`rampnet.control.policies.controller`). The layout is documented in
:mod:`rampnet.sim.ramp_env`: ``local`` (6 values from the meter's own station and ramp) or
``neighbours`` (those 6, then the neighbouring stations' occupancies, the neighbouring meters'
queues and the control step's share of the window: 11 values).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from rampnet.common.errors import ConfigError
from rampnet.common.scenario import Scenario
from rampnet.networks.check import NetworkIndex, check_network
from rampnet.sim.measurement import IntervalMeasurement, IntervalReading

__all__ = [
    "OBSERVATION_MODES",
    "OBSERVATION_SIZE",
    "OBSERVATION_SIZES",
    "ObservationScales",
    "agent_observation_space",
    "check_observation_mode",
]

#: Length of one agent's ``local`` observation.
OBSERVATION_SIZE = 6
#: Length of one agent's observation by mode.
OBSERVATION_SIZES: dict[str, int] = {"local": OBSERVATION_SIZE, "neighbours": OBSERVATION_SIZE + 5}
#: The observation modes.
OBSERVATION_MODES: tuple[str, ...] = tuple(OBSERVATION_SIZES)
_FLOW_PER_LANE_VEH_H = 2000.0
_DEFAULT_QUEUE_SCALE_VEH = 100.0
_QUEUE_OBS_MAX = 1000.0
_OBS_HIGH = np.array([1.0, 2.0, 2.0, _QUEUE_OBS_MAX, _QUEUE_OBS_MAX, 1.0], dtype=np.float32)
# neighbours: occupancy upstream, downstream; queue of the previous, next meter; step share
_NEIGHBOUR_HIGH = np.array([1.0, 1.0, _QUEUE_OBS_MAX, _QUEUE_OBS_MAX, 1.0], dtype=np.float32)
_HIGH = {"local": _OBS_HIGH, "neighbours": np.concatenate([_OBS_HIGH, _NEIGHBOUR_HIGH])}


def check_observation_mode(observation: str) -> str:
    """Return ``observation`` if it is one of :data:`OBSERVATION_MODES`.

    Raises
    ------
    ConfigError
        Naming the value and the modes.
    """
    if not isinstance(observation, str) or observation not in OBSERVATION_SIZES:
        raise ConfigError(
            f"observation must be one of {list(OBSERVATION_MODES)}, got {observation!r}"
        )
    return observation


def agent_observation_space(observation: str = "local") -> spaces.Box:
    """The Box every agent's observation lies in (float32, normalised units).

    Parameters
    ----------
    observation : {"local", "neighbours"}
        Shape (6,) or (11,).
    """
    high = _HIGH[check_observation_mode(observation)]
    return spaces.Box(low=np.zeros(high.shape, dtype=np.float32), high=high.copy(),
                      dtype=np.float32)  # fmt: skip


def _neighbour(index: np.ndarray, step: int, size: int) -> np.ndarray:
    """``index + step`` where it lies in [0, size), else -1 (no neighbour)."""
    other = index + step
    return np.where((other >= 0) & (other < size), other, -1)


def _take(values: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``values[index]``, 0 where ``index`` is -1."""
    return np.where(index >= 0, values[np.maximum(index, 0)], 0.0)


@dataclass(frozen=True)
class ObservationScales:
    """The normalisation and layout of a scenario's observations.

    Attributes
    ----------
    station_of : ndarray of int, shape (m,)
        Index of the station each meter reads.
    flow_veh_h : ndarray, shape (n,)
        Flow scale per station: 2000 veh/h per loop lane (veh/h).
    speed_m_s : ndarray, shape (n,)
        Speed scale per station: the highest speed limit over its loop lanes (m/s).
    queue_veh : ndarray, shape (m,)
        Queue and backlog scale per meter: its ``queue_limit_veh``, else 100 veh.
    r_max_veh_h : float
        Rate scale: the scenario's upper rate bound (veh/h).
    observation : {"local", "neighbours"}
        The layout (see :mod:`rampnet.sim.ramp_env`).
    steps : int
        Control steps of the analysis window (the clock's scale in ``neighbours``).
    """

    station_of: np.ndarray
    flow_veh_h: np.ndarray
    speed_m_s: np.ndarray
    queue_veh: np.ndarray
    r_max_veh_h: float
    observation: str = "local"
    steps: int = 1

    def __post_init__(self) -> None:
        check_observation_mode(self.observation)
        if self.steps < 1:
            raise ConfigError(f"ObservationScales.steps must be >= 1, got {self.steps!r}")

    @classmethod
    def for_scenario(
        cls, scenario: Scenario, index: NetworkIndex | None = None, observation: str = "local"
    ) -> ObservationScales:
        """The scales of ``scenario``; speed limits from ``index`` (default: its SUMO files).

        Parameters
        ----------
        scenario : Scenario
            Its analysis window sets the clock's scale (``neighbours``).
        index : NetworkIndex, optional
        observation : {"local", "neighbours"}

        Raises
        ------
        ConfigError
            An unknown observation mode.
        """
        check_observation_mode(observation)
        index = check_network(scenario) if index is None else index
        lanes = np.array([len(s.loops) for s in scenario.stations], dtype=float)
        return cls(
            station_of=np.array([scenario.station_index(m.station) for m in scenario.meters]),
            flow_veh_h=_FLOW_PER_LANE_VEH_H * lanes,
            speed_m_s=np.array(index.station_speed_limit_m_s),
            queue_veh=np.array(
                [m.queue_limit_veh or _DEFAULT_QUEUE_SCALE_VEH for m in scenario.meters]
            ),
            r_max_veh_h=scenario.control.r_max_veh_h,
            observation=observation,
            steps=max(1, scenario.control.steps),
        )

    @property
    def size(self) -> int:
        """Length of one agent's observation."""
        return OBSERVATION_SIZES[self.observation]

    def observations(self, measurement: IntervalReading) -> np.ndarray:
        """Every agent's observation, shape (m, 6) or (m, 11), float32, clipped into its Box."""
        m, s = measurement, self.station_of
        speed = m.speed_m_s[s]
        columns = [
            m.occupancy_pct[s] / 100.0,
            m.flow_veh_h[s] / self.flow_veh_h[s],
            np.where(np.isnan(speed), 1.0, speed / self.speed_m_s[s]),
            m.seen_queue_veh / self.queue_veh,
            m.seen_backlog_veh / self.queue_veh,
            m.rate_veh_h / self.r_max_veh_h,
        ]
        if self.observation == "neighbours":
            columns += self._neighbour_columns(m)
        obs = np.stack(columns, axis=1).astype(np.float32)
        return obs.clip(0.0, _HIGH[self.observation])

    def _neighbour_columns(self, m: IntervalReading) -> list[np.ndarray]:
        """Columns 6-10 of ``neighbours`` (see :mod:`rampnet.sim.ramp_env`), shape (m,) each."""
        n, meters = len(self.flow_veh_h), np.arange(len(self.station_of))
        occupancy = m.occupancy_pct / 100.0
        queue = m.seen_queue_veh / self.queue_veh
        share = min(max((m.k + 1) / self.steps, 0.0), 1.0)
        return [
            _take(occupancy, _neighbour(self.station_of, -1, n)),
            _take(occupancy, _neighbour(self.station_of, +1, n)),
            _take(queue, _neighbour(meters, -1, len(meters))),
            _take(queue, _neighbour(meters, +1, len(meters))),
            np.full(len(meters), share),
        ]

    def state(self, measurement: IntervalMeasurement) -> np.ndarray:
        """The global state, shape (3n + 3m,), float32 (see :mod:`rampnet.sim.ramp_env`)."""
        m = measurement
        speed = np.where(np.isnan(m.speed_m_s), self.speed_m_s, m.speed_m_s)
        parts = [
            m.occupancy_pct / 100.0,
            m.flow_veh_h / self.flow_veh_h,
            speed / self.speed_m_s,
            m.seen_queue_veh / self.queue_veh,
            m.seen_backlog_veh / self.queue_veh,
            m.rate_veh_h / self.r_max_veh_h,
        ]
        return np.concatenate(parts).astype(np.float32)
