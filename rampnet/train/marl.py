"""Parameter-shared PPO on the ramp-metering ParallelEnv: ``rampnet train`` (issue 8; RLlib: 17).

Every meter is one agent of :class:`rampnet.sim.ramp_env.RampMeteringEnv`, and all agents share one
PPO policy. ``--trainer rllib`` trains it with RLlib on Ray, ``--runners`` environment runners in
parallel, one SUMO each (:mod:`rampnet.train.rllib`, whose docstring says what it writes; the
policy is the checkpoint folder ``OUT/policy``)::

    rampnet train --trainer rllib --scenario glendale --action residual \\
        --runners 2 --budget-s 3600 --out results/rllib_glendale

The rest of this docstring is the default ``--trainer sb3``: one Stable-Baselines3 PPO in this
process (:mod:`rampnet.train.sb3`). SuperSuit turns the ParallelEnv into a vector env with one
slot per agent (``pettingzoo_env_to_vec_env_v1``) and hands it to SB3 (``concat_vec_envs_v1``)::

    rampnet train --scenario corridor:3 --timesteps 6000 --out results/marl
    rampnet train --scenario glendale --budget-s 3600 --timesteps 1000000 \\
        --out results/marl_glendale    # about an hour of training, whole episodes

``python examples/train_marl.py`` with the same options is the same program.

Files written into ``--out``:

* ``policy.zip``: the PPO policy; evaluate it with
  ``rampnet compare --controllers none,alinea,policy:OUT/policy.zip``;
* ``training_log.csv``: one row per episode: SUMO seed, timesteps so far, wall time (s) and the
  agents' undiscounted returns (mean, min, max; with ``shared_tts`` the return is −TTS of the
  analysis window in veh·h);
* ``policy.json``: the environment options the policy was trained with (action mode, residual
  scale, observation layout, reward, scenario;
  :class:`rampnet.control.policies.controller.PolicySettings`), which the ``policy`` controller
  reads to act as the environment does;
* ``training.json``: settings, timesteps, episodes, training wall time (s), the wall-time
  budget (``--budget-s``) and whether it ended the run before ``--timesteps``, and ``argv``,
  the command line after the program (``rampnet``'s starts with ``train``).

One env step is one control interval for every agent at once, and SB3 counts one timestep per
agent: timesteps = intervals × meters. libsumo runs one SUMO per process, so the vector env holds
one copy of the environment, in this process.

Actions (``--action``):

* ``rate`` (the default): the policy acts in a box mapped onto the scenario's [r_min, r_max] by
  SuperSuit's ``action_lambda_v1`` with
  :func:`~rampnet.control.policies.controller.rate_from_action` (the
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
meters' queues and the clock to each agent's observation (:mod:`rampnet.sim.ramp_env`); ``--reward
local_tts`` gives each meter its own share of the interval's TTS (:mod:`rampnet.sim.rewards`).

Every episode ends by truncation at the end of the analysis window (the environment never
terminates), and the ``local`` observation has no clock. The ends are handed to SB3 as time
limits, so PPO bootstraps from the final observation; valued as terminal (0) instead, late
states with long queues look good (a first ``corridor:3`` run that way drifted to r_min at
every meter).
Rewards are scaled by SB3's ``VecNormalize`` (observations are not: the policy needs no
statistics to act). Training episodes run on SUMO seeds ``--seed`` + 1, + 2, … (the first reset
seeds the chain; the environment takes the next seed at every reset), disjoint from the usual
evaluation seeds 1, 2, 3.

The trainers come with the ``marl`` extra (``pip install 'rampnet[marl]'``; RLlib also with the
``scale`` extra) and are imported only when training starts: building the options imports none
of torch, Stable-Baselines3, SuperSuit or Ray.
"""

from __future__ import annotations

import argparse
import importlib
import json
import platform
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rampnet.common.errors import ConfigError, RampnetError
from rampnet.sim.actions import ACTION_MODES, DEFAULT_RESIDUAL_SCALE_VEH_H, ActionSettings
from rampnet.sim.rewards import REWARDS

__all__ = [
    "MARL_HINT",
    "OBSERVATIONS",
    "RLLIB_HINT",
    "STARTS",
    "TRAIN_HELP",
    "action_settings",
    "add_train_arguments",
    "main",
    "require_trainer",
    "train",
    "write_settings",
]

#: What ``rampnet train`` does (its help line).
TRAIN_HELP = (
    "train one PPO policy shared by every meter on the ramp-metering ParallelEnv "
    "(Stable-Baselines3 in this process, or RLlib on Ray with --trainer rllib; needs the marl "
    "extra) and write it with its settings and training log"
)
#: The hint every "the trainer is missing" error gives.
MARL_HINT = "pip install 'rampnet[marl]' (from a checkout: pip install -e '.[marl]')"
#: The same for ``--trainer rllib``, which also needs Ray's RLlib.
RLLIB_HINT = "pip install 'rampnet[marl,scale]' (from a checkout: pip install -e '.[marl,scale]')"
#: ``--start``: the keys of :data:`rampnet.train.sb3.ACTION_BOXES` (spelt out here so that building
#: the options imports no trainer; a test holds them together).
STARTS: tuple[str, ...] = ("mid", "open")
#: ``--observation``: :data:`rampnet.sim.observation.OBSERVATION_MODES` (spelt out here so that
#: building the options imports no network module; a test holds them together).
OBSERVATIONS: tuple[str, ...] = ("local", "neighbours")
#: The modules each trainer needs, imported by :func:`require_trainer`.
_TRAINER_MODULES = {
    "sb3": (("torch", "stable_baselines3", "supersuit"), MARL_HINT),
    "rllib": (("torch", "ray.rllib"), RLLIB_HINT),
}


def add_train_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add ``rampnet train``'s options to ``parser`` (imports no trainer); return it.

    Parameters
    ----------
    parser : ArgumentParser
        ``rampnet train``'s subparser or the example script's parser.
    """
    parser.add_argument("--scenario", default="corridor:3", help="bundled spec or scenario file")
    parser.add_argument("--timesteps", type=int, default=6000,
                        help="agent timesteps (intervals x meters)")  # fmt: skip
    parser.add_argument("--out", type=Path, required=True, help="output folder (created)")
    parser.add_argument("--seed", type=int, default=1000,
                        help="torch/numpy seed; SUMO seeds of training: seed+1, ...")  # fmt: skip
    parser.add_argument("--reward", default="shared_tts", choices=sorted(REWARDS),
                        help="training reward (rampnet.sim.rewards)")  # fmt: skip
    parser.add_argument("--action", default="rate", choices=ACTION_MODES,
                        help="rate: the action is the rate; residual: an offset on ALINEA's "
                        "rate")  # fmt: skip
    parser.add_argument("--residual-scale", type=float,
                        help=f"residual only: veh/h of an action of 1 (default "
                        f"{DEFAULT_RESIDUAL_SCALE_VEH_H:g})")  # fmt: skip
    parser.add_argument("--observation", default="local", choices=OBSERVATIONS,
                        help="local: own station and ramp; neighbours: also the neighbouring "
                        "stations and meters and the clock")  # fmt: skip
    parser.add_argument(
        "--start",
        choices=STARTS,
        help="rate only: where training starts: open = r_max (default), mid = mid-range rate",
    )
    parser.add_argument("--duration", type=float,
                        help="analysis window (s; default: the scenario's)")  # fmt: skip
    parser.add_argument("--burn-in", type=float, help="burn-in (s; default: the scenario's)")
    parser.add_argument("--n-steps", type=int, default=120, help="rollout intervals per update")
    parser.add_argument("--batch-size", type=int, default=120, help="minibatch (agent steps)")
    parser.add_argument("--n-epochs", type=int, default=5, help="passes over each rollout")
    parser.add_argument("--learning-rate", type=float, default=3e-4, help="Adam's step size")
    parser.add_argument("--gamma", type=float, default=0.97, help="discount per interval")
    parser.add_argument("--log-std-init", type=float, default=-1.0,
                        help="initial log std of the actions (box of width 2)")  # fmt: skip
    parser.add_argument(
        "--budget-s",
        type=float,
        help="training wall-time budget (s): stop at whole episodes within it (default: none, "
        "train all --timesteps or --iterations)",
    )
    parser.add_argument("--trainer", default="sb3", choices=["sb3", "rllib"],
                        help="sb3: Stable-Baselines3 PPO in this process; rllib: RLlib PPO with "
                        "--runners environment runners on Ray (rampnet.train.rllib)")  # fmt: skip
    parser.add_argument("--runners", type=int, default=2,
                        help="rllib: environment runners, one SUMO each")  # fmt: skip
    parser.add_argument("--iterations", type=int, default=1000,
                        help="rllib: iterations (one episode per runner)")  # fmt: skip
    parser.add_argument("--ray-address", help="rllib: a Ray cluster (ray://HOST:PORT; default: "
                        "RAY_ADDRESS, else a local Ray of --runners CPUs)")  # fmt: skip
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def action_settings(args: argparse.Namespace) -> ActionSettings:
    """The action mode and residual scale (veh/h) of the command line.

    Parameters
    ----------
    args : Namespace
        The flags of :func:`add_train_arguments`.

    Returns
    -------
    ActionSettings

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


def require_trainer(trainer: str) -> None:
    """Import what ``trainer`` needs, or say which extra to install.

    Parameters
    ----------
    trainer : {"sb3", "rllib"}

    Raises
    ------
    ConfigError
        If a module is missing, naming it and the ``pip install`` of the extra
        (``'rampnet[marl]'``, for RLlib ``'rampnet[marl,scale]'``).
    """
    modules, hint = _TRAINER_MODULES[trainer]
    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError as exc:
            raise ConfigError(
                f"rampnet train --trainer {trainer} needs {name}, which is not installed "
                f"({exc}): {hint}"
            ) from None


def write_settings(args: argparse.Namespace, actions: ActionSettings, policy: Path) -> None:
    """Write what the policy at ``policy`` was trained with beside it (``policy.json``).

    Parameters
    ----------
    args : Namespace
        The flags (observation, reward, scenario).
    actions : ActionSettings
        The action mode and residual scale (veh/h).
    policy : Path
        The policy zip or checkpoint folder.
    """
    from rampnet.control.policies.controller import PolicySettings, settings_path

    PolicySettings(
        action=actions.mode,
        residual_scale_veh_h=actions.residual_scale_veh_h,
        observation=args.observation,
        reward=args.reward,
        scenario=args.scenario,
    ).write(settings_path(policy))


#: Every option's ``dest``: what ``training.json`` records under ``settings`` (not what a parser
#: adds around the options, ``rampnet``'s ``command`` and ``func``).
_OPTION_DESTS = frozenset(
    action.dest for action in add_train_arguments(argparse.ArgumentParser())._actions
) - {"help"}


def _settings(args: argparse.Namespace) -> dict[str, Any]:
    """The flags as ``training.json`` records them (paths as strings)."""
    return {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()
            if k in _OPTION_DESTS}  # fmt: skip


def train(args: argparse.Namespace, argv: Sequence[str] | None = None) -> int:
    """Train with the flags ``args``; write the files of the module docstring; return 0.

    Parameters
    ----------
    args : Namespace
        The flags of :func:`add_train_arguments`.
    argv : sequence of str, optional
        The command line to record in ``training.json`` (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 (the exit code).

    Raises
    ------
    SystemExit
        A flag out of its range or given with a mode or trainer it does not apply to (before
        ``--out`` is created).
    ConfigError
        If the trainer's extra is not installed (naming the ``pip install``; before ``--out`` is
        created), or what loading the scenario and its targets raises.
    """
    if args.budget_s is not None and not args.budget_s > 0:
        raise SystemExit(f"--budget-s must be > 0 s, got {args.budget_s}")
    actions = action_settings(args)
    if args.trainer == "rllib":
        _check_rllib_flags(args)
    require_trainer(args.trainer)
    args.out.mkdir(parents=True, exist_ok=True)
    recorded = sys.argv[1:] if argv is None else list(argv)
    if args.trainer == "rllib":
        return _train_rllib(args, actions, recorded)
    if not actions.residual and args.start is None:
        args.start = "open"  # recorded in training.json as before
    import torch

    from rampnet.control.policies.controller import settings_path
    from rampnet.train import sb3

    done = sb3.train(args, actions)
    write_settings(args, actions, args.out / "policy.zip")
    info = {
        "scenario": args.scenario,
        "settings": _settings(args),
        "timesteps": done["timesteps"],
        "episodes": done["episodes"],
        "training_sumo_seeds": done["training_sumo_seeds"],
        "train_wall_s": done["train_wall_s"],
        "budget_s": args.budget_s,
        "stopped_by_budget": done["stopped_by_budget"],
        "policy": done["policy"],
        "policy_settings": str(settings_path(args.out / "policy.zip")),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "argv": recorded,
    }
    (args.out / "training.json").write_text(json.dumps(info, indent=2))
    print(f"{done['timesteps']} timesteps, {done['episodes']} episodes in "
          f"{done['train_wall_s']:.0f} s -> {done['policy']}")  # fmt: skip
    return 0


def _check_rllib_flags(args: argparse.Namespace) -> None:
    """SystemExit for a flag ``--trainer rllib`` does not take or a count out of range."""
    if args.start is not None:
        raise SystemExit(f"--start {args.start} is for --trainer sb3: an RLlib policy acts in "
                         "[-1, 1], its mean 0 the middle of the rate range or ALINEA")  # fmt: skip
    if args.runners < 1 or args.iterations < 0:
        raise SystemExit(f"--runners must be >= 1 and --iterations >= 0, got {args.runners} "
                         f"and {args.iterations}")  # fmt: skip


def _train_rllib(args: argparse.Namespace, actions: ActionSettings, argv: list[str]) -> int:
    """``--trainer rllib``: train with :func:`rampnet.train.rllib.train`, write the settings and
    ``training.json``."""
    import torch

    from rampnet.control.policies.controller import settings_path
    from rampnet.train import rllib

    env_kwargs: dict[str, Any] = {
        "reward": args.reward, "observation": args.observation,
        "duration_s": args.duration, "burn_in_s": args.burn_in,
    }  # fmt: skip
    if actions.residual:
        env_kwargs.update(action="residual", residual_scale_veh_h=actions.residual_scale_veh_h)
    env_kwargs = {k: v for k, v in env_kwargs.items() if v is not None}
    policy = args.out / "policy"
    write_settings(args, actions, policy)  # first: the checkpoint of every iteration needs it
    info = rllib.train(args, env_kwargs)
    info.update({
        "scenario": args.scenario, "settings": _settings(args), "budget_s": args.budget_s,
        "policy_settings": str(settings_path(policy)), "python": platform.python_version(),
        "torch": torch.__version__, "argv": argv,
    })  # fmt: skip
    (args.out / "training.json").write_text(json.dumps(info, indent=2))
    print(f"{info['iterations']} iterations, {info['episodes']} episodes in "
          f"{info['train_wall_s']:.0f} s -> {policy}")  # fmt: skip
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``examples/train_marl.py``: ``rampnet train`` with its own parser.

    Parameters
    ----------
    argv : sequence of str, optional
        The options (default: the command line).

    Returns
    -------
    int
        The exit code: 0, or 2 after printing a rampnet error (a missing extra, a bad
        scenario) as ``rampnet`` does.
    """
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    args = add_train_arguments(parser).parse_args(argv)
    try:
        return train(args, argv)
    except RampnetError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
