"""A trained policy as a controller: ``policy:PATH`` in ``rampnet compare``.

The policy is a Stable-Baselines3 PPO zip or an RLlib PPO checkpoint folder (its module ``shared``,
:mod:`rampnet.control.policies.rllib_policy`) trained on
:class:`~rampnet.sim.ramp_env.RampMeteringEnv` with one set of parameters shared by every meter
(``rampnet train --trainer sb3|rllib``); an RLlib policy acts in [−1, 1], mapped like a
zip's box. The trainer writes the environment's options beside the policy (``policy.zip`` or
``policy/`` → ``policy.json``, :class:`PolicySettings`): action mode, residual scale, observation
layout, reward and scenario; without that file the policy is taken to be a ``rate`` policy on
``local`` observations (what older zips are).

Each step, every meter's observation is built exactly as the environment builds it
(:class:`~rampnet.sim.observation.ObservationScales`, the layout of the settings) and the policy's
deterministic action (its mean) becomes a rate:

* ``rate``: mapped affinely from the policy's action box onto the scenario's rate bounds; a
  rate outside the bounds is clipped, with a note;
* ``residual``: clipped into [−1, 1] (with a note when it was outside) and added, times the
  residual scale, to the rate ALINEA sets from the same measurement, through the environment's own
  :class:`~rampnet.sim.actions.ResidualActions` over :func:`rampnet.agents.baseline.alinea_baseline`
  (ALINEA built as the ``alinea`` controller builds it, per-station targets under ``target =
  "auto"``).

Every rate's source is ``policy``.

Stable-Baselines3 and torch come with the ``marl`` extra (``pip install 'rampnet[marl]'``), RLlib
with the ``scale`` extra; they are imported only when a policy is loaded.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
from gymnasium import spaces

from rampnet.agents.baseline import alinea_baseline
from rampnet.common.errors import ConfigError
from rampnet.common.scenario import Scenario
from rampnet.control.policies.rllib_policy import RllibPolicy
from rampnet.control.step_controllers import StepController, StepDecision
from rampnet.sim.actions import DEFAULT_RESIDUAL_SCALE_VEH_H, ActionSettings, ResidualActions
from rampnet.sim.measurement import IntervalReading
from rampnet.sim.observation import (
    ObservationScales,
    agent_observation_space,
    check_observation_mode,
)
from rampnet.sim.rewards import REWARDS

__all__ = [
    "POLICY_SOURCE",
    "PolicyController",
    "PolicySettings",
    "load_policy",
    "rate_from_action",
    "settings_path",
]

#: The ``source`` of every rate a policy sets.
POLICY_SOURCE: Final = "policy"
#: The action box of a ``residual`` policy.
RESIDUAL_BOX = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)


def settings_path(policy_path: Path) -> Path:
    """The settings file of a policy: beside it, its name with suffix ``.json`` (a zip
    ``OUT/policy.zip`` or an RLlib checkpoint folder ``OUT/policy``: ``OUT/policy.json``)."""
    return Path(policy_path).with_suffix(".json")


@dataclass(frozen=True)
class PolicySettings:
    """The environment options a policy was trained with (``policy.json`` beside the zip).

    Parameters
    ----------
    action : {"rate", "residual"}
        The env's action mode (:class:`rampnet.sim.actions.ActionSettings`).
    residual_scale_veh_h : float
        Rate offset of an action of 1 in ``residual`` mode (veh/h), > 0.
    observation : {"local", "neighbours"}
        The observation layout (:mod:`rampnet.sim.ramp_env`).
    reward : str or None
        The training reward (a name of :data:`rampnet.sim.rewards.REWARDS`); None: not recorded.
    scenario : str or None
        The training scenario as given to the trainer; None: not recorded. Not enforced: a
        policy may run on another scenario.

    Raises
    ------
    ConfigError
        A value out of its set or range, named with the value.
    """

    action: str = "rate"
    residual_scale_veh_h: float = DEFAULT_RESIDUAL_SCALE_VEH_H
    observation: str = "local"
    reward: str | None = None
    scenario: str | None = None

    def __post_init__(self) -> None:
        ActionSettings(self.action, self.residual_scale_veh_h)  # raises on a bad mode or scale
        object.__setattr__(self, "residual_scale_veh_h", float(self.residual_scale_veh_h))
        check_observation_mode(self.observation)
        if self.reward is not None and (
            not isinstance(self.reward, str) or self.reward not in REWARDS
        ):
            raise ConfigError(f"reward must be one of {sorted(REWARDS)}, got {self.reward!r}")
        if self.scenario is not None and not isinstance(self.scenario, str):
            raise ConfigError(f"scenario must be a string, got {self.scenario!r}")

    @property
    def action_settings(self) -> ActionSettings:
        """The action mode and residual scale as the env takes them."""
        return ActionSettings(self.action, self.residual_scale_veh_h)

    def write(self, path: Path) -> None:
        """Write the settings as JSON to ``path``."""
        Path(path).write_text(json.dumps(dataclasses.asdict(self), indent=2) + "\n")

    @classmethod
    def read(cls, path: Path) -> PolicySettings:
        """Read the settings file of a policy zip (:func:`settings_path`); defaults without one.

        Parameters
        ----------
        path : Path
            The policy zip (its settings file is looked up beside it).

        Raises
        ------
        ConfigError
            If the file is not a JSON object of known keys with valid values.
        """
        file = settings_path(path)
        if not file.is_file():
            return cls()
        try:
            table = json.loads(file.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ConfigError(f"policy settings {str(file)!r} cannot be read: {exc}") from None
        valid = [f.name for f in dataclasses.fields(cls)]
        if not isinstance(table, dict) or set(table) - set(valid):
            unknown = sorted(set(table) - set(valid)) if isinstance(table, dict) else table
            raise ConfigError(
                f"policy settings {str(file)!r}: unknown key(s) {unknown}; valid: {valid}"
            )
        try:
            return cls(**table)
        except ConfigError as exc:
            raise ConfigError(f"policy settings {str(file)!r}: {exc}") from None


def rate_from_action(
    action: np.ndarray, action_low: float, action_high: float, r_min: float, r_max: float
) -> np.ndarray:
    """Map actions affinely from the box [action_low, action_high] onto [r_min, r_max] veh/h.

    Parameters
    ----------
    action : ndarray
        Actions in the policy's units (not clipped here).
    action_low, action_high : float
        The policy's action box.
    r_min, r_max : float
        Rate bounds (veh/h).

    Returns
    -------
    ndarray
        Rates (veh/h), same shape as ``action``.
    """
    share = (np.asarray(action, dtype=float) - action_low) / (action_high - action_low)
    return r_min + share * (r_max - r_min)


def load_policy(path: Path, settings: PolicySettings | None = None) -> Any:
    """Load a Stable-Baselines3 PPO policy zip on the CPU.

    Parameters
    ----------
    path : Path
    settings : PolicySettings, optional
        What the policy was trained with (default: :meth:`PolicySettings.read` of ``path``).

    Returns
    -------
    stable_baselines3.PPO

    Raises
    ------
    ConfigError
        The ``marl`` extra is missing, the file is not a PPO zip, or its spaces do not fit the
        ramp-metering agents under ``settings`` (observation Box of shape (6,) for ``local``,
        (11,) for ``neighbours``; action Box of shape (1,), [−1, 1] for ``residual``).
    """
    settings = PolicySettings.read(path) if settings is None else settings
    try:
        from stable_baselines3 import PPO
    except ImportError as exc:
        raise ConfigError(
            f"policy controllers need the marl extra (pip install 'rampnet[marl]'): {exc}"
        ) from None
    if not Path(path).is_file():
        raise ConfigError(f"policy file {str(path)!r} does not exist")
    try:
        model = PPO.load(path, device="cpu")
    except Exception as exc:  # noqa: BLE001 - SB3 raises many kinds for a file it cannot read
        raise ConfigError(
            f"{str(path)!r} is not a Stable-Baselines3 PPO policy: {type(exc).__name__}: {exc}"
        ) from None
    obs_space, act_space = model.observation_space, model.action_space
    expected = agent_observation_space(settings.observation)
    if not isinstance(obs_space, spaces.Box) or obs_space.shape != expected.shape:
        raise ConfigError(
            f"policy {str(path)!r} observes {obs_space}, not the agents' {expected} "
            f"(observation {settings.observation!r})"
        )
    if not isinstance(act_space, spaces.Box) or act_space.shape != (1,):
        raise ConfigError(f"policy {str(path)!r} acts in {act_space}, not a Box of shape (1,)")
    box = (float(act_space.low[0]), float(act_space.high[0]))
    if settings.action == "residual" and box != (-1.0, 1.0):
        raise ConfigError(
            f"policy {str(path)!r} is a residual policy (its settings say action='residual') "
            f"but acts in {act_space}, not {RESIDUAL_BOX}"
        )
    return model


class PolicyController(StepController):
    """One shared policy for every meter, each meter reading its own observation.

    Parameters
    ----------
    scenario : Scenario
    path : Path
        Stable-Baselines3 PPO zip (see :func:`load_policy`) or RLlib checkpoint folder
        (:class:`rampnet.control.policies.rllib_policy.RllibPolicy`), with its settings file beside
        it when it was trained with other options than ``rate`` and ``local``.
    station_targets_pct : ndarray of shape (n,), optional
        Under ``target = "auto"``: the per-station targets (%) already resolved for the run
        (:meth:`rampnet.control.specs.ControllerSpec.build` passes them), which a ``residual``
        policy's ALINEA tracks; default: read them from the scenario's ``targets_file``.

    Raises
    ------
    ConfigError
        What :func:`load_policy` and :meth:`PolicySettings.read` raise; in ``residual`` mode
        also a scenario under ``target = "auto"`` without targets.
    """

    def __init__(
        self, scenario: Scenario, path: Path, *, station_targets_pct: np.ndarray | None = None
    ) -> None:
        self.settings = PolicySettings.read(path)
        self._rllib: RllibPolicy | None = None
        if Path(path).is_dir():
            self._rllib = _load_rllib(path, self.settings)
            self._action_box = (-1.0, 1.0)  # the box the RLlib trainer's env maps from
        else:
            self._model = load_policy(path, self.settings)
            import torch  # there once Stable-Baselines3 is

            torch.set_num_threads(1)  # a small MLP per step; one compare worker per core
            space = self._model.action_space
            self._action_box = (float(space.low[0]), float(space.high[0]))
        self.scenario = scenario
        self._scales = ObservationScales.for_scenario(
            scenario, observation=self.settings.observation
        )
        self._residual = _residual_actions(scenario, self.settings, station_targets_pct)

    def actions(self, observations: np.ndarray) -> np.ndarray:
        """The policy's deterministic actions, shape (m,), in its own units, unclipped.

        Parameters
        ----------
        observations : ndarray, shape (m, 6) or (m, 11)
        """
        if self._rllib is not None:
            return self._rllib.actions(observations)
        import torch

        policy = self._model.policy
        policy.set_training_mode(False)
        tensor, _ = policy.obs_to_tensor(observations)
        with torch.no_grad():
            actions = policy.get_distribution(tensor).get_actions(deterministic=True)
        actions = actions.cpu().numpy().reshape(-1)
        return policy.unscale_action(actions) if policy.squash_output else actions

    def decide(self, measurement: IntervalReading) -> StepDecision:
        if self._residual is not None:
            return self._decide_residual(self._residual, measurement)
        control = self.scenario.control
        raw = rate_from_action(
            self.actions(self._scales.observations(measurement)),
            *self._action_box,
            control.r_min_veh_h,
            control.r_max_veh_h,
        )
        rates = np.clip(raw, control.r_min_veh_h, control.r_max_veh_h)
        notes = tuple(
            (meter.id, f"policy rate {r:.1f} veh/h clipped to {c:.0f} veh/h")
            for meter, r, c in zip(self.scenario.meters, raw, rates, strict=True)
            if r != c
        )
        return StepDecision(rates, (POLICY_SOURCE,) * len(rates), notes)

    def _decide_residual(
        self, residual: ResidualActions, measurement: IntervalReading
    ) -> StepDecision:
        """ALINEA's rates from ``measurement`` plus the policy's residuals, as the env applies
        them; notes for ALINEA's own notes and for actions outside [−1, 1]."""
        baseline = residual.baseline_rates(measurement)
        actions = self.actions(self._scales.observations(measurement))
        rates, clipped = residual.rates(baseline, actions)
        notes = []
        for i, meter in enumerate(self.scenario.meters):
            if baseline.notes[i]:
                notes.append((meter.id, f"ALINEA baseline: {baseline.notes[i]}"))
            if clipped[i]:
                bound = float(np.clip(actions[i], -1.0, 1.0))
                notes.append((meter.id, f"policy residual {actions[i]:.3f} clipped to {bound:g}"))
        return StepDecision(rates, (POLICY_SOURCE,) * len(rates), tuple(notes))


def _load_rllib(path: Path, settings: PolicySettings) -> RllibPolicy:
    """The RLlib checkpoint in folder ``path``, its observation checked against ``settings``."""
    policy = RllibPolicy(path)
    expected = agent_observation_space(settings.observation)
    if policy.observation_shape != expected.shape:
        raise ConfigError(
            f"policy {str(path)!r} observes shape {policy.observation_shape}, not the agents' "
            f"{expected.shape} (observation {settings.observation!r})"
        )
    return policy


def _residual_actions(
    scenario: Scenario, settings: PolicySettings, targets: np.ndarray | None
) -> ResidualActions | None:
    """ALINEA plus residual for a ``residual`` policy (a fresh, reset baseline); else None.

    Under ``target = "auto"`` ALINEA tracks ``targets`` (%, shape (n,)), or without them the
    targets the ``alinea`` controller reads; ``targets`` are unused under ``"fixed"``.
    """
    if settings.action != "residual":
        return None
    if scenario.control.target != "auto":
        targets = None
    elif targets is None:  # the targets the alinea controller tracks
        from rampnet.coordinator.identification.model_io import station_targets

        targets = station_targets(scenario)
    residual = ResidualActions(
        scenario, alinea_baseline(scenario, targets), settings.residual_scale_veh_h
    )
    residual.reset()
    return residual
