"""Parameter-shared PPO on the ramp-metering ParallelEnv (issue 8, MARL; RLlib: issue 17).

Every meter is one agent of :class:`sim.ramp_env.RampMeteringEnv`, and all agents share one
PPO policy. ``--trainer rllib`` trains it with RLlib on Ray, ``--runners`` environment runners in
parallel, one SUMO each (``examples/marl_rllib.py``, whose docstring says what it writes; the
policy is the checkpoint folder ``OUT/policy``)::

    python examples/train_marl.py --trainer rllib --scenario glendale --action residual \
        --runners 2 --budget-s 3600 --out results/rllib_glendale

The rest of this docstring is the default ``--trainer sb3``: one Stable-Baselines3 PPO in this
process. SuperSuit turns the ParallelEnv into a vector env with one slot per
agent (``pettingzoo_env_to_vec_env_v1``) and hands it to SB3 (``concat_vec_envs_v1``)::

    python examples/train_marl.py --scenario corridor:3 --timesteps 6000 --out results/marl
    python examples/train_marl.py --scenario glendale --budget-s 3600 --timesteps 1000000 \
        --out results/marl_glendale    # about an hour of training, whole episodes

Files written into ``--out``:

* ``policy.zip``: the PPO policy; evaluate it with
  ``rampnet compare --controllers none,alinea,policy:OUT/policy.zip``;
* ``training_log.csv``: one row per episode: SUMO seed, timesteps so far, wall time (s) and the
  agents' undiscounted returns (mean, min, max; with ``shared_tts`` the return is −TTS of the
  analysis window in veh·h);
* ``policy.json``: the environment options the policy was trained with (action mode, residual
  scale, observation layout, reward, scenario; :class:`rampnet.policy_controller.PolicySettings`),
  which the ``policy`` controller reads to act as the environment does;
* ``training.json``: settings, timesteps, episodes, training wall time (s), the wall-time
  budget (``--budget-s``) and whether it ended the run before ``--timesteps``.

One env step is one control interval for every agent at once, and SB3 counts one timestep per
agent: timesteps = intervals × meters. libsumo runs one SUMO per process, so the vector env holds
one copy of the environment, in this process.

Actions (``--action``):

* ``rate`` (the default): the policy acts in a box mapped onto the scenario's [r_min, r_max] by
  SuperSuit's ``action_lambda_v1`` with :func:`rampnet.policy_controller.rate_from_action` (the
  map the ``policy`` controller applies). SB3's Gaussian policy starts at mean about 0, so the
  box sets where training starts (``--start``): ``open`` ([−2, 0], the default) starts from
  r_max, i.e. no metering (with the bundled scenarios' r_max × green_s = 3600 s/h a meter at
  r_max shows green throughout), and explores metering from there; ``mid`` ([−1, 1]) starts
  from the middle of the rate range (1000 veh/h for [200, 1800]).
* ``residual``: the environment's residual mode: the policy acts in [−1, 1] and each meter's
  rate is ALINEA's plus the action times ``--residual-scale`` (veh/h, default 400), clipped to
  the bounds. The last layer of the policy's mean (``action_net``) starts at zero weights and
  bias, so the untrained policy's mean is exactly 0: training starts from ALINEA. ``--start``
  does not apply and is an error here (as ``--residual-scale`` is with ``rate``).

``--observation neighbours`` adds the neighbouring stations' occupancies, the neighbouring
meters' queues and the clock to each agent's observation (:mod:`sim.ramp_env`); ``--reward
local_tts`` gives each meter its own share of the interval's TTS (:mod:`sim.rewards`).

Every episode ends by truncation at the end of the analysis window (the environment never
terminates), and the ``local`` observation has no clock. The ends are handed to SB3 as time
limits, so PPO bootstraps from the final observation; valued as terminal (0) instead, late
states with long queues look good (a first ``corridor:3`` run that way drifted to r_min at
every meter).
Rewards are scaled by SB3's ``VecNormalize`` (observations are not: the policy needs no
statistics to act). Training episodes run on SUMO seeds ``--seed`` + 1, + 2, … (the first reset
seeds the chain; the environment takes the next seed at every reset), disjoint from the usual
evaluation seeds 1, 2, 3.
"""

from __future__ import annotations

import argparse
import csv
import json
import platform
import sys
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

import sim
from agents.baseline import alinea_baseline
from common.errors import ConfigError
from coordinator.identification.model_io import station_targets
from networks import load_scenario
from rampnet.policy_controller import PolicySettings, rate_from_action, settings_path
from sim.actions import ACTION_MODES, DEFAULT_RESIDUAL_SCALE_VEH_H, ActionSettings
from sim.observation import OBSERVATION_MODES
from sim.rewards import REWARDS

#: Action box of the policy by ``--start``: its mean 0 is r_max (``open``) or mid-range (``mid``).
ACTION_BOXES = {
    "open": spaces.Box(-2.0, 0.0, shape=(1,), dtype=np.float32),
    "mid": spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32),
}
_LOG_COLUMNS = ["episode", "sumo_seed", "timesteps", "wall_s", "return_mean", "return_min",
                "return_max"]  # fmt: skip


class EpisodeLog(BaseCallback):
    """Append one row per finished episode to a CSV file (see the module docstring).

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
        A name from :data:`sim.rewards.REWARDS`.
    seed : int
        SUMO seed of the first reset; each later episode takes the next one.
    gamma : float
        Discount of the return whose running std scales the rewards.
    duration_s, burn_in_s : float, optional
        Override the scenario's analysis window and burn-in (s).
    start : {"open", "mid"}
        The policy's action box in ``rate`` mode, a key of :data:`ACTION_BOXES`.
    actions : ActionSettings, optional
        The env's action mode and residual scale (default: ``rate``); in ``residual`` mode the
        env adds the policy's action in [−1, 1] to ALINEA's rate and ``start`` is unused.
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
    env = sim.parallel_env(scn, reward=reward, duration_s=duration_s, burn_in_s=burn_in_s,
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


def _parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="corridor:3", help="bundled spec or scenario file")
    parser.add_argument("--timesteps", type=int, default=6000,
                        help="agent timesteps (intervals x meters)")  # fmt: skip
    parser.add_argument("--out", type=Path, required=True, help="output folder (created)")
    parser.add_argument("--seed", type=int, default=1000,
                        help="torch/numpy seed; SUMO seeds of training: seed+1, ...")  # fmt: skip
    parser.add_argument("--reward", default="shared_tts", choices=sorted(REWARDS))
    parser.add_argument("--action", default="rate", choices=ACTION_MODES,
                        help="rate: the action is the rate; residual: an offset on ALINEA's "
                        "rate")  # fmt: skip
    parser.add_argument("--residual-scale", type=float,
                        help=f"residual only: veh/h of an action of 1 (default "
                        f"{DEFAULT_RESIDUAL_SCALE_VEH_H:g})")  # fmt: skip
    parser.add_argument("--observation", default="local", choices=OBSERVATION_MODES,
                        help="local: own station and ramp; neighbours: also the neighbouring "
                        "stations and meters and the clock")  # fmt: skip
    parser.add_argument(
        "--start",
        choices=sorted(ACTION_BOXES),
        help="rate only: where training starts: open = r_max (default), mid = mid-range rate",
    )
    parser.add_argument("--duration", type=float, help="analysis window (s)")
    parser.add_argument("--burn-in", type=float, help="burn-in (s)")
    parser.add_argument("--n-steps", type=int, default=120, help="rollout intervals per update")
    parser.add_argument("--batch-size", type=int, default=120, help="minibatch (agent steps)")
    parser.add_argument("--n-epochs", type=int, default=5)
    parser.add_argument("--learning-rate", type=float, default=3e-4)
    parser.add_argument("--gamma", type=float, default=0.97)
    parser.add_argument("--log-std-init", type=float, default=-1.0,
                        help="initial log std of the actions (box of width 2)")  # fmt: skip
    parser.add_argument(
        "--budget-s",
        type=float,
        help="training wall-time budget (s): stop at whole episodes within it",
    )
    parser.add_argument("--trainer", default="sb3", choices=["sb3", "rllib"],
                        help="sb3: Stable-Baselines3 PPO in this process; rllib: RLlib PPO "
                        "with --runners environment runners on Ray (marl_rllib.py)")  # fmt: skip
    parser.add_argument("--runners", type=int, default=2,
                        help="rllib: environment runners, one SUMO each")  # fmt: skip
    parser.add_argument("--iterations", type=int, default=1000,
                        help="rllib: iterations (one episode per runner)")  # fmt: skip
    parser.add_argument("--ray-address", help="rllib: a Ray cluster (ray://HOST:PORT; default: "
                        "RAY_ADDRESS, else a local Ray of --runners CPUs)")  # fmt: skip
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser.parse_args(argv)


def action_settings(args: argparse.Namespace) -> ActionSettings:
    """The action mode and residual scale of the command line.

    Raises
    ------
    SystemExit
        ``--start`` with ``--action residual``, ``--residual-scale`` with ``--action rate``, or
        a residual scale that is not > 0, with a message naming the option and its value.
    """
    if args.action == "residual" and args.start is not None:
        raise SystemExit(
            f"--start {args.start} is for --action rate only: a residual policy starts from ALINEA"
        )
    if args.action == "rate" and args.residual_scale is not None:
        raise SystemExit(f"--residual-scale {args.residual_scale:g} is for --action residual only")
    scale = DEFAULT_RESIDUAL_SCALE_VEH_H if args.residual_scale is None else args.residual_scale
    try:
        return ActionSettings(args.action, scale)
    except ConfigError as exc:
        raise SystemExit(f"--residual-scale {scale:g}: {exc}") from None


def write_settings(args: argparse.Namespace, actions: ActionSettings, policy: Path) -> None:
    """Write what the policy at ``policy`` was trained with beside it (``policy.json``)."""
    PolicySettings(
        action=actions.mode,
        residual_scale_veh_h=actions.residual_scale_veh_h,
        observation=args.observation,
        reward=args.reward,
        scenario=args.scenario,
    ).write(settings_path(policy))


def zero_action_mean(model: PPO) -> None:
    """Zero the weights and bias of the policy's last mean layer (``action_net``), so that its
    mean action is exactly 0 for every observation until the first update (a residual policy
    then starts as ALINEA)."""
    with torch.no_grad():
        for parameter in model.policy.action_net.parameters():  # a Linear: weight, bias
            parameter.zero_()


def main(argv: list[str] | None = None) -> int:
    """Train, save ``policy.zip``, ``training_log.csv`` and ``training.json``; return 0."""
    args = _parse_args(argv)
    if args.budget_s is not None and not args.budget_s > 0:
        raise SystemExit(f"--budget-s must be > 0 s, got {args.budget_s}")
    actions = action_settings(args)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.trainer == "rllib":
        return _main_rllib(args, actions, argv)
    if not actions.residual and args.start is None:
        args.start = "open"  # recorded in training.json as before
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
    model.save(args.out / "policy.zip")
    write_settings(args, actions, args.out / "policy.zip")
    vec.close()
    settings = {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}
    info = {
        "scenario": args.scenario,
        "settings": settings,
        "timesteps": model.num_timesteps,
        "episodes": log.episodes,
        "training_sumo_seeds": [args.seed + 1, args.seed + log.episodes] if log.episodes else [],
        "train_wall_s": round(wall_s, 1),
        "budget_s": args.budget_s,
        "stopped_by_budget": bool(budget and budget.stopped_early),
        "policy": str(args.out / "policy.zip"),
        "policy_settings": str(settings_path(args.out / "policy.zip")),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "argv": sys.argv[1:] if argv is None else list(argv),
    }
    (args.out / "training.json").write_text(json.dumps(info, indent=2))
    print(f"{model.num_timesteps} timesteps, {log.episodes} episodes in {wall_s:.0f} s -> "
          f"{args.out / 'policy.zip'}")  # fmt: skip
    return 0


def _main_rllib(args: argparse.Namespace, actions: ActionSettings, argv: list[str] | None) -> int:
    """``--trainer rllib``: train with :func:`marl_rllib.train`, write the settings and
    ``training.json``."""
    if args.start is not None:
        raise SystemExit(f"--start {args.start} is for --trainer sb3: an RLlib policy acts in "
                         "[-1, 1], its mean 0 the middle of the rate range or ALINEA")  # fmt: skip
    if args.runners < 1 or args.iterations < 0:
        raise SystemExit(f"--runners must be >= 1 and --iterations >= 0, got {args.runners} "
                         f"and {args.iterations}")  # fmt: skip
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import marl_rllib

    env_kwargs: dict[str, Any] = {
        "reward": args.reward, "observation": args.observation,
        "duration_s": args.duration, "burn_in_s": args.burn_in,
    }  # fmt: skip
    if actions.residual:
        env_kwargs.update(action="residual", residual_scale_veh_h=actions.residual_scale_veh_h)
    env_kwargs = {k: v for k, v in env_kwargs.items() if v is not None}
    policy = args.out / "policy"
    write_settings(args, actions, policy)  # first: the checkpoint of every iteration needs it
    info = marl_rllib.train(args, env_kwargs)
    settings = {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}
    info.update({
        "scenario": args.scenario, "settings": settings, "budget_s": args.budget_s,
        "policy_settings": str(settings_path(policy)), "python": platform.python_version(),
        "torch": torch.__version__, "argv": sys.argv[1:] if argv is None else list(argv),
    })  # fmt: skip
    (args.out / "training.json").write_text(json.dumps(info, indent=2))
    print(f"{info['iterations']} iterations, {info['episodes']} episodes in "
          f"{info['train_wall_s']:.0f} s -> {policy}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
