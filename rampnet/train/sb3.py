"""Stable-Baselines3 PPO in this process: ``rampnet train`` (the default ``--trainer sb3``).

SuperSuit turns the ParallelEnv into a vector env with one slot per agent
(``pettingzoo_env_to_vec_env_v1``) and hands it to SB3 (``concat_vec_envs_v1``); what the
options mean and what is written is in :mod:`rampnet.train.marl`. This module imports torch,
Stable-Baselines3 and SuperSuit (the ``marl`` extra) when it is imported, which
:mod:`rampnet.train.marl` does only when SB3 training starts, after checking they are there.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path
from typing import Any

import numpy as np
import supersuit as ss
import torch
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecMonitor, VecNormalize
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from rampnet import sim
from rampnet.agents.baseline import alinea_baseline
from rampnet.control.policies.controller import rate_from_action
from rampnet.coordinator.identification.model_io import station_targets
from rampnet.networks import load_scenario
from rampnet.sim.actions import ActionSettings

__all__ = [
    "ACTION_BOXES",
    "EpisodeLog",
    "TimeLimitEnds",
    "WallClockBudget",
    "make_vec_env",
    "train",
    "zero_action_mean",
]

#: Action box of the policy by ``--start``: its mean 0 is r_max (``open``) or mid-range (``mid``).
ACTION_BOXES = {
    "open": spaces.Box(-2.0, 0.0, shape=(1,), dtype=np.float32),
    "mid": spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32),
}
_LOG_COLUMNS = ["episode", "sumo_seed", "timesteps", "wall_s", "return_mean", "return_min",
                "return_max"]  # fmt: skip


class EpisodeLog(BaseCallback):
    """Append one row per finished episode to a CSV file (``training_log.csv``).

    Each row: episode, SUMO seed, timesteps so far, wall time (s) and the agents' undiscounted
    returns (mean, min, max).

    Parameters
    ----------
    path : Path
        The CSV file (overwritten).
    first_seed : int
        SUMO seed of the first training episode.
    """

    def __init__(self, path: Path, first_seed: int) -> None:
        super().__init__()
        self._path = path
        self._first_seed = first_seed
        self.episodes = 0
        self._started = time.perf_counter()
        self._file: Any = None
        self._writer: Any = None

    def _on_training_start(self) -> None:
        self._started = time.perf_counter()
        self._file = self._path.open("w", newline="")
        self._writer = csv.writer(self._file)
        self._writer.writerow(_LOG_COLUMNS)

    def _on_step(self) -> bool:
        infos, dones = self.locals["infos"], self.locals["dones"]
        if dones.all():  # the agents of one episode finish together
            returns = np.array([info["episode"]["r"] for info in infos])
            self._writer.writerow([
                self.episodes, self._first_seed + self.episodes, self.num_timesteps,
                round(time.perf_counter() - self._started, 2), round(float(returns.mean()), 4),
                round(float(returns.min()), 4), round(float(returns.max()), 4),
            ])  # fmt: skip
            self._file.flush()
            self.episodes += 1
        return True

    def _on_training_end(self) -> None:
        self._file.close()


class WallClockBudget(BaseCallback):
    """Stop training at the end of the episode after which the next one would overrun a budget.

    The next episode is assumed to take as long as the longest one so far, so a run stops at
    whole episodes and stays within ``budget_s`` (unless a single episode is longer than it).

    Parameters
    ----------
    budget_s : float
        Training wall-time budget (s).
    """

    def __init__(self, budget_s: float) -> None:
        super().__init__()
        self.budget_s = budget_s
        self.stopped_early = False
        self._started = self._episode_started = time.perf_counter()
        self._longest_s = 0.0

    def _on_training_start(self) -> None:
        self._started = self._episode_started = time.perf_counter()

    def _on_step(self) -> bool:
        if not self.locals["dones"].all():
            return True
        now = time.perf_counter()
        self._longest_s = max(self._longest_s, now - self._episode_started)
        self._episode_started = now
        if now - self._started + self._longest_s > self.budget_s:
            self.stopped_early = True
            return False
        return True


class TimeLimitEnds(VecEnvWrapper):
    """Mark every episode end as a time limit, and hand SB3 ``dones`` as bool.

    The ramp-metering env never terminates, so each end is a truncation; SuperSuit folds
    truncations into ``dones`` (as uint8, its issue #175, which ``VecNormalize`` would use as
    indices) and keeps the final observation in ``info["terminal_observation"]``.
    """

    def reset(self) -> VecEnvObs:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        dones = dones.astype(bool)
        for info, done in zip(infos, dones, strict=True):
            if done:
                info["TimeLimit.truncated"] = True
        return observations, rewards, dones, infos


def make_vec_env(
    scenario: str,
    *,
    reward: str,
    seed: int,
    gamma: float,
    duration_s: float | None = None,
    burn_in_s: float | None = None,
    start: str = "open",
    actions: ActionSettings | None = None,
    observation: str = "local",
) -> VecEnv:
    """The ParallelEnv as an SB3 vector env, one slot per agent, its SUMO seeds from ``seed``.

    Parameters
    ----------
    scenario : str
        Bundled spec or scenario file.
    reward : str
        A name from :data:`rampnet.sim.rewards.REWARDS`.
    seed : int
        SUMO seed of the first reset; each later episode takes the next one.
    gamma : float
        Discount of the return whose running std scales the rewards.
    duration_s, burn_in_s : float, optional
        Override the scenario's analysis window and burn-in (s).
    start : {"open", "mid"}
        The policy's action box in ``rate`` mode, a key of :data:`ACTION_BOXES`.
    actions : ActionSettings, optional
        The env's action mode and residual scale (veh/h; default: ``rate``); in ``residual``
        mode the env adds the policy's action in [−1, 1] to ALINEA's rate and ``start`` is
        unused.
    observation : {"local", "neighbours"}
        The env's observation layout.

    Returns
    -------
    VecEnv
        ``VecNormalize`` (rewards only) over ``VecMonitor`` over :class:`TimeLimitEnds` over
        SuperSuit's vector env.
    """
    scn = load_scenario(scenario)
    # under target = "auto" the rewards measure from the targets the controllers track
    targets = station_targets(scn) if scn.control.target == "auto" else None
    actions = ActionSettings() if actions is None else actions
    options: dict[str, Any] = {"observation": observation}
    if actions.residual:  # ALINEA as the alinea controller builds it, the same targets
        options.update(action="residual", residual_scale_veh_h=actions.residual_scale_veh_h,
                       baseline=alinea_baseline(scn, targets))  # fmt: skip
    env: Any = sim.parallel_env(scn, reward=reward, duration_s=duration_s, burn_in_s=burn_in_s,
                                targets_pct=targets, **options)  # fmt: skip
    if not actions.residual:
        box = ACTION_BOXES[start]
        low, high = float(box.low[0]), float(box.high[0])
        env = ss.action_lambda_v1(
            env,
            lambda action, space: rate_from_action(action, low, high, space.low, space.high),
            lambda space: box,
        )
    markov = ss.pettingzoo_env_to_vec_env_v1(env)
    # concat_vec_envs_v1 works on a pickled copy of ``env``; that copy is the one that runs.
    vec = ss.concat_vec_envs_v1(markov, 1, num_cpus=0, base_class="stable_baselines3")
    # The copy shares the original's World work folder (its SUMO run files), and gymnasium's
    # VectorEnv.__del__ (1.2) closes the original when it is collected, which deletes that
    # folder: keep the original alive as long as the copy.
    vec.rampnet_original = markov
    vec.venv.reset(seed=seed)  # SB3's VecEnv.seed() does not reach SuperSuit's envs
    monitored = VecMonitor(TimeLimitEnds(vec))
    return VecNormalize(monitored, norm_obs=False, norm_reward=True, gamma=gamma)


def zero_action_mean(model: PPO) -> None:
    """Zero the weights and bias of the policy's last mean layer (``action_net``), so that its
    mean action is exactly 0 for every observation until the first update (a residual policy
    then starts as ALINEA).

    Parameters
    ----------
    model : PPO
        Changed in place.
    """
    with torch.no_grad():
        for parameter in model.policy.action_net.parameters():  # a Linear: weight, bias
            parameter.zero_()


def train(args: argparse.Namespace, actions: ActionSettings) -> dict[str, Any]:
    """Train SB3 PPO with ``rampnet train``'s flags; save ``OUT/policy.zip`` and write
    ``OUT/training_log.csv``.

    Parameters
    ----------
    args : Namespace
        The flags (:func:`rampnet.train.marl.add_train_arguments`), ``start`` set in ``rate``
        mode.
    actions : ActionSettings
        The action mode and residual scale (veh/h) of the flags.

    Returns
    -------
    dict
        ``timesteps``, ``episodes``, ``training_sumo_seeds`` (first and last), ``train_wall_s``
        (s), ``stopped_by_budget`` and ``policy`` (the zip's path).
    """
    torch.set_num_threads(1)  # a small MLP; SUMO runs in this process between updates
    set_random_seed(args.seed)
    vec = make_vec_env(args.scenario, reward=args.reward, seed=args.seed, gamma=args.gamma,
                       duration_s=args.duration, burn_in_s=args.burn_in, start=args.start or "open",
                       actions=actions, observation=args.observation)  # fmt: skip
    model = PPO(
        "MlpPolicy",
        vec,
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        n_epochs=args.n_epochs,
        learning_rate=args.learning_rate,
        gamma=args.gamma,
        policy_kwargs={"log_std_init": args.log_std_init},
        device="cpu",
    )
    if actions.residual:
        zero_action_mean(model)
    log = EpisodeLog(args.out / "training_log.csv", first_seed=args.seed + 1)
    callbacks: list[BaseCallback] = [log]
    budget = None if args.budget_s is None else WallClockBudget(args.budget_s)
    if budget is not None:
        callbacks.append(budget)
    started = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=CallbackList(callbacks),
                progress_bar=not args.no_progress)  # fmt: skip
    wall_s = time.perf_counter() - started
    policy = args.out / "policy.zip"
    model.save(policy)
    vec.close()
    return {
        "timesteps": model.num_timesteps,
        "episodes": log.episodes,
        "training_sumo_seeds": [args.seed + 1, args.seed + log.episodes] if log.episodes else [],
        "train_wall_s": round(wall_s, 1),
        "stopped_by_budget": bool(budget and budget.stopped_early),
        "policy": str(policy),
    }
