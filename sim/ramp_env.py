"""The PettingZoo ParallelEnv: one agent per ramp meter, one step per control interval.

Observation of an agent (float32), from its downstream station and its ramp; ``observation =
"local"`` (the default) is the first 6 values, shape (6,); ``"neighbours"`` appends 5, shape (11,):

====  ===============================================  =======================================
 idx  quantity                                         normalisation
====  ===============================================  =======================================
 0    station occupancy                                % / 100
 1    station flow                                     veh/h / (2000 veh/h/lane × lanes)
 2    station speed (free flow when no vehicle)        m/s / lane speed limit
 3    ramp queue (vehicles on queue edges)             veh / queue limit (or 100 veh)
 4    ramp insertion backlog                           veh / queue limit (or 100 veh)
 5    rate applied in the last interval                veh/h / r_max
 6    occupancy of the station before the meter's      % / 100; 0 for the first station
      (scenario station order)
 7    occupancy of the station after the meter's       % / 100; 0 for the last station
 8    ramp queue of the previous meter (meter order)   veh / its queue limit (or 100 veh);
                                                       0 for the first meter
 9    ramp queue of the next meter                     as 8; 0 for the last meter
 10   control step of the next action, (k + 1) /       clipped to [0, 1]: 0 after the burn-in,
      steps, k the step just measured                  1 after the last step
====  ===============================================  =======================================

``state()`` concatenates, for every station, occupancy, flow and speed, then for every meter,
queue, backlog and last rate, normalised the same way: shape (3n + 3m,).

Action (``action``):

* ``"rate"`` (the default): the rate for the next interval, a Box of shape (1,) in
  [r_min, r_max] veh/h.
* ``"residual"``: a Box of shape (1,) in [−1, 1]; the rate applied is
  ``clip(b + a · residual_scale_veh_h, r_min, r_max)``, ``b`` the rate the meter's baseline law
  (ALINEA, handed in as ``baseline``) sets for the next interval from this meter's station and the
  rate applied last (:class:`rampnet.sim.actions.ResidualActions`). A zero action is ALINEA, rate
  for rate, as the in-process ``alinea`` controller runs it. Infos carry ``alinea_rate_veh_h``, that
  rate for the next interval (veh/h), and ``alinea_note`` (what the law reported, or None). The
  burn-in is dark, as in rate mode: under ``[control] burn_in = "law"`` the in-process ALINEA meters
  part of the burn-in and the two differ.

As usual for continuous-control environments (and as PettingZoo's API test requires), an action
outside the Box is clipped into it; the agent's info then says so (``action_clipped``) and gives
the rate applied. A NaN action is rejected with :class:`~rampnet.common.errors.RateOutOfRangeError`,
and so is an action dict that misses an agent or names one the env does not have (the message
names it and lists the agents). (The world's own rate setter below the environment never clips.)
Infos carry each agent's raw measurements.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from rampnet.common.errors import ConfigError, RateOutOfRangeError, SimulationError
from rampnet.common.scenario import Scenario
from rampnet.networks import load_scenario
from rampnet.sim.actions import (
    DEFAULT_RESIDUAL_SCALE_VEH_H,
    ActionSettings,
    BaselineLaws,
    BaselineRates,
    ResidualActions,
)
from rampnet.sim.backend import BackendName
from rampnet.sim.gui import GuiSettings
from rampnet.sim.measurement import IntervalMeasurement
from rampnet.sim.observation import (
    ObservationScales,
    agent_observation_space,
    check_observation_mode,
)
from rampnet.sim.rewards import make_reward
from rampnet.sim.world import World

__all__ = ["RampMeteringEnv"]


class RampMeteringEnv(ParallelEnv):
    """Ramp metering as a PettingZoo ParallelEnv.

    Parameters
    ----------
    scenario : Scenario, str or Path
        A bundled spec (``"single"``, ``"corridor:25"``, ``"glendale"``) or a scenario file.
    reward : str
        A name from :data:`rampnet.sim.rewards.REWARDS` (default ``"shared_tts"``).
    backend : {"libsumo", "traci"}, optional
        SUMO's API; default libsumo, or traci for the GUI (``render_mode="human"`` or
        ``gui``), which libsumo cannot drive.
    gui : bool or GuiSettings
        Run the world in ``sumo-gui`` (as ``render_mode="human"`` does; settings as
        :class:`rampnet.sim.gui.GuiSettings`).
    render_mode : {None, "human"}
        PettingZoo's render mode: None (default) shows nothing; ``"human"`` runs the world in
        ``sumo-gui`` (over TraCI, the meters' signals drawn; needs a display, ``$DISPLAY``),
        which draws every step itself, so :meth:`render` does nothing.
    duration_s, burn_in_s : float, optional
        Override the scenario's analysis window and burn-in (s).
    sumo_args : tuple of str
        Extra SUMO options.
    targets_pct : array_like of shape (n,), optional
        Per-station target occupancy (%) of the rewards that use one; required under the
        scenario's ``target = "auto"`` (see :func:`rampnet.sim.rewards.make_reward`).
    action : {"rate", "residual"}
        What an action is (see the module docstring); default ``"rate"``.
    residual_scale_veh_h : float
        In ``residual`` mode, the rate offset of an action of 1 (veh/h), > 0; default 400.
    observation : {"local", "neighbours"}
        The observation layout (see the module docstring); default ``"local"``.
    baseline : BaselineLaws, optional
        In ``residual`` mode (required there), one law per meter the residual is added to:
        ``rampnet.agents.baseline.alinea_baseline(scenario, targets)``, which builds ALINEA as the
        in-process controller does (``sim`` does not import ``agents``, so the caller builds
        it). The env resets it at every :meth:`reset`. Not allowed in ``rate`` mode.

    Raises
    ------
    ConfigError
        An unknown action or observation mode, a residual scale that is not > 0, a missing
        baseline in ``residual`` mode (or one given in ``rate`` mode), a baseline without one
        law per meter, a ``render_mode`` other than None or ``"human"`` (a ValueError too,
        naming it and the modes), or the GUI with ``backend="libsumo"``.
    """

    #: PettingZoo's render modes: ``"human"`` runs the world in sumo-gui.
    RENDER_MODES = ("human",)
    metadata = {"name": "rampnet_v0", "render_modes": list(RENDER_MODES), "is_parallelizable": True}

    def __init__(
        self,
        scenario: Scenario | str | Path,
        *,
        reward: str = "shared_tts",
        backend: BackendName | None = None,
        gui: bool | GuiSettings = False,
        duration_s: float | None = None,
        burn_in_s: float | None = None,
        sumo_args: tuple[str, ...] = (),
        targets_pct: Sequence[float] | np.ndarray | None = None,
        action: str = "rate",
        residual_scale_veh_h: float = DEFAULT_RESIDUAL_SCALE_VEH_H,
        observation: str = "local",
        baseline: BaselineLaws | None = None,
        render_mode: str | None = None,
    ) -> None:
        modes = list(self.RENDER_MODES)
        if render_mode is not None and render_mode not in modes:
            raise ConfigError(
                f"render_mode must be None or one of {modes} (sumo-gui draws the run), got "
                f"{render_mode!r}"
            )
        if render_mode == "human" and not gui:
            gui = True
        if backend is None:
            backend = "traci" if gui else "libsumo"
        self.action_settings = ActionSettings(action, residual_scale_veh_h)
        self.observation_mode = check_observation_mode(observation)
        scn = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        changes = {
            k: v for k, v in (("duration_s", duration_s), ("burn_in_s", burn_in_s)) if v is not None
        }
        self.scenario = scn.with_control(**changes) if changes else scn
        self._residual = _residual_actions(self.scenario, self.action_settings, baseline)
        self.world = World(self.scenario, backend=backend, gui=gui, sumo_args=sumo_args)
        self._reward = make_reward(reward, self.scenario, targets_pct)
        self.possible_agents = list(self.scenario.meter_ids)
        self.agents: list[str] = []
        self.render_mode = render_mode
        self._scales = ObservationScales.for_scenario(self.scenario, self.world.index, observation)
        self._last: IntervalMeasurement | None = None
        self._baseline: BaselineRates | None = None
        self._next_seed = 0

    # ------------------------------------------------------------------ spaces
    @functools.cache  # noqa: B019 - PettingZoo convention; one env lives as long as its spaces
    def observation_space(self, agent: str) -> spaces.Box:
        return agent_observation_space(self.observation_mode)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        if self._residual is not None:
            return spaces.Box(low=-1.0, high=1.0, shape=(1,), dtype=np.float32)
        control = self.scenario.control
        return spaces.Box(
            low=np.float32(control.r_min_veh_h),
            high=np.float32(control.r_max_veh_h),
            shape=(1,),
            dtype=np.float32,
        )

    @property
    def state_space(self) -> spaces.Box:
        n, m = self.world.n_stations, self.world.n_meters
        return spaces.Box(low=0.0, high=np.inf, shape=(3 * n + 3 * m,), dtype=np.float32)

    # ------------------------------------------------------------------ API
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is None:
            seed = self._next_seed
        self._next_seed = int(seed) + 1
        self._last = self.world.reset(seed=int(seed))
        if self._residual is not None:
            self._residual.reset()
        self._baseline = self._baseline_rates()
        self.agents = list(self.possible_agents)
        return self._observations(), self._infos()

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        if not self.agents:
            raise SimulationError("step() on a finished episode: call reset()")
        unknown = [a for a in actions if a not in self.agents]
        missing = [a for a in self.agents if a not in actions]
        if unknown:
            also = f"; and no action for {missing}" if missing else ""
            raise RateOutOfRangeError(
                f"action for unknown agent(s) {unknown}; the agents are {self.agents}{also}"
            )
        if missing:
            raise RateOutOfRangeError(f"no action for agent(s) {missing}")
        values = np.array([float(np.asarray(actions[a], dtype=float).reshape(-1)[0])
                           for a in self.agents])  # fmt: skip
        nan = [a for a, v in zip(self.agents, values, strict=True) if np.isnan(v)]
        if nan:
            raise RateOutOfRangeError(f"agent(s) {nan}: action is NaN")
        rate_values, clipped_values = self._rates(values)
        rates = dict(zip(self.agents, rate_values.tolist(), strict=True))
        clipped = dict(zip(self.agents, clipped_values.tolist(), strict=True))
        self._last = self.world.step(rates)
        self._baseline = self._baseline_rates()
        reward = self._reward(self._last)
        observations, infos = self._observations(), self._infos()
        for agent in self.agents:
            infos[agent]["action_clipped"] = clipped[agent]
        rewards = {a: float(reward[i]) for i, a in enumerate(self.possible_agents)}
        truncated = self.world.done
        truncations = {a: truncated for a in self.agents}
        terminations = {a: False for a in self.agents}
        if truncated:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        return self._scales.state(self._require_measurement())

    def render(self) -> None:
        """Nothing to do: under ``render_mode="human"`` sumo-gui draws every step itself."""
        return None

    def close(self) -> None:
        self.world.close()
        self.agents = []

    @property
    def last_measurement(self) -> IntervalMeasurement | None:
        """The measurement of the interval just run (None before reset)."""
        return self._last

    # ------------------------------------------------------------------ helpers
    def _require_measurement(self) -> IntervalMeasurement:
        if self._last is None:
            raise SimulationError("no measurement yet: call reset()")
        return self._last

    def _rates(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rates (veh/h) for the agents' actions ``values`` (shape (m,), no NaN) and where an
        action was clipped into its Box."""
        if self._residual is not None:
            assert self._baseline is not None  # set at every reset and step
            return self._residual.rates(self._baseline, values)
        control = self.scenario.control
        rates = np.clip(values, control.r_min_veh_h, control.r_max_veh_h)
        return rates, rates != values

    def _baseline_rates(self) -> BaselineRates | None:
        """The baseline's rates after the last measurement (residual mode), else None."""
        if self._residual is None:
            return None
        return self._residual.baseline_rates(self._require_measurement())

    def _observations(self) -> dict[str, np.ndarray]:
        obs = self._scales.observations(self._require_measurement())
        return {a: row.copy() for a, row in zip(self.possible_agents, obs, strict=True)}

    def _infos(self) -> dict[str, dict[str, Any]]:
        m = self._require_measurement()
        infos = {}
        for i, agent in enumerate(self.possible_agents):
            s = self._scales.station_of[i]
            infos[agent] = {
                "k": m.k,
                "time_s": m.t_end_s,
                "station": self.scenario.stations[s].id,
                "occupancy_pct": float(m.occupancy_pct[s]),
                "flow_veh_h": float(m.flow_veh_h[s]),
                "speed_m_s": float(m.speed_m_s[s]),
                "queue_veh": float(m.queue_veh[i]),
                "backlog_veh": float(m.backlog_veh[i]),
                "rate_veh_h": float(m.rate_veh_h[i]),
                "discharged_veh": float(m.discharged_veh[i]),
                "tts_veh_h": m.tts_veh_h,
            }
            if self._baseline is not None:
                infos[agent]["alinea_rate_veh_h"] = float(self._baseline.rates_veh_h[i])
                infos[agent]["alinea_note"] = self._baseline.notes[i]
        return infos


def _residual_actions(
    scenario: Scenario, settings: ActionSettings, baseline: BaselineLaws | None
) -> ResidualActions | None:
    """The residual machinery of ``residual`` mode; None in ``rate`` mode.

    Raises
    ------
    ConfigError
        A baseline missing in ``residual`` mode or given in ``rate`` mode, or not one per meter.
    """
    if not settings.residual:
        if baseline is not None:
            raise ConfigError(
                f"baseline is for action='residual' only; action={settings.mode!r} takes none"
            )
        return None
    if baseline is None:
        raise ConfigError(
            "action='residual' needs baseline=: the laws the residual is added to, e.g. "
            "rampnet.agents.baseline.alinea_baseline(scenario, targets_pct)"
        )
    return ResidualActions(scenario, baseline, settings.residual_scale_veh_h)
