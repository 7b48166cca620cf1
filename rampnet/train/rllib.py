"""RLlib multi-agent PPO on the ramp-metering ParallelEnv, one policy shared by every meter.

``rampnet train --trainer rllib`` runs this (the flags are that command's,
:mod:`rampnet.train.marl`; ``examples/train_marl.py`` is the same program). Each of
``--runners`` RLlib environment runners is a Ray actor, its own process with one SUMO (libsumo's
one-simulation-per-process rule), on a local Ray started for the run (``--runners`` CPUs) or on
a cluster (``--ray-address ray://HOST:PORT`` or ``RAY_ADDRESS``); the learner runs in this
process. Every agent maps to the one module ``shared`` (parameter sharing). Under ``target =
"auto"`` the per-station targets are resolved once here and handed to every runner's environment.

The policy acts in Box(-1, 1): mapped affinely onto the environment's own action box (onto
[r_min, r_max] veh/h with ``--action rate``, the identity with ``--action residual``), the map
``policy:PATH`` applies. Before the first update the policy head's weights are set to zero and
its bias to (0, ``--log-std-init``): the untrained policy's mean is 0 (mid-range rate; with
``--action residual`` exactly ALINEA) and it explores with std exp(log_std_init).

Episodes run on SUMO seeds ``--seed`` + 1 + 1000 × runner index + episode, disjoint from the
evaluation seeds (1–10) for ``--seed`` ≥ 10. One training iteration samples one whole episode
per runner (``batch_mode = complete_episodes``, no sample timeout). Written into ``--out``:
``policy/`` (the RLlib checkpoint; ``policy:OUT/policy`` runs it), ``policy.json`` (what it
observes and how it acts), ``training_log.csv`` (one row per iteration: episodes and env steps
so far, wall time, mean / min / max episode return), ``training_seeds.csv`` (runner and SUMO
seed of every episode started, the last one per runner possibly unfinished),
``training_curve.png`` and ``training.json``.

Ray and RLlib (the ``scale`` extra) and torch (the ``marl`` extra) are imported inside the
functions, when training starts.
"""

from __future__ import annotations

import argparse
import csv
import logging
import math
import os
import time
from pathlib import Path
from typing import Any

from rampnet.networks import load_scenario

__all__ = ["SHARED_MODULE", "train"]

#: The one module every meter maps to.
SHARED_MODULE = "shared"
_LOG_COLUMNS = ["iteration", "episodes", "env_steps", "wall_s", "return_mean", "return_min",
                "return_max"]  # fmt: skip


def _start_ray(address: str | None, runners: int) -> None:
    import ray

    if ray.is_initialized():
        return
    address = address or os.environ.get("RAY_ADDRESS") or None
    if address is None:
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        ray.init(address="local", num_cpus=max(1, runners), include_dashboard=False,
                 object_store_memory=256 * 2**20, logging_level=logging.WARNING)  # fmt: skip
    else:
        ray.init(address=address, logging_level=logging.WARNING)


def _start_at_zero_mean(algo: Any, log_std_init: float) -> None:
    """Zero the policy head's weights, bias (0, log_std_init); push to the env runners."""
    import torch

    weights = algo.learner_group.get_weights()
    module = weights[SHARED_MODULE]
    weight_key = next(k for k in module if k.startswith("pi.") and k.endswith(".weight"))
    bias_key = weight_key[: -len("weight")] + "bias"
    module[weight_key] = torch.zeros_like(torch.as_tensor(module[weight_key]))
    bias = torch.zeros_like(torch.as_tensor(module[bias_key]))
    bias[bias.shape[0] // 2 :] = log_std_init  # [means, log stds]
    module[bias_key] = bias
    algo.learner_group.set_weights(weights)
    algo.env_runner_group.sync_weights(from_worker_or_learner_group=algo.learner_group)


def _plot(rows: list[dict[str, float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    x = [r["episodes"] for r in rows]
    ax.plot(x, [r["return_mean"] for r in rows], "o-", label="mean over the iteration's episodes")
    ax.fill_between(x, [r["return_min"] for r in rows], [r["return_max"] for r in rows],
                    alpha=0.2, label="min-max")  # fmt: skip
    ax.set_xlabel("episodes")
    ax.set_ylabel("episode return (sum over agents)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def train(args: argparse.Namespace, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """Train with RLlib PPO; write the files of the module docstring; return ``training.json``.

    Parameters
    ----------
    args : Namespace
        ``rampnet train``'s flags (scenario, out, seed, runners, ray_address, iterations,
        budget_s (s), learning_rate, gamma, n_epochs, batch_size, log_std_init, no_progress).
    env_kwargs : dict
        Keyword arguments of :func:`rampnet.sim.parallel_env` (reward, duration_s and
        burn_in_s (s), action options).

    Returns
    -------
    dict
        What ``training.json`` records of the run: trainer, iterations, episodes, env steps,
        training wall time ``train_wall_s`` (s), ``stopped_by_budget``, the checkpoint folder
        and the SUMO seeds of the episodes started.
    """
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.tune.registry import register_env

    from rampnet.control.policies.rllib_env import RllibRampEnv
    from rampnet.coordinator.identification.model_io import station_targets

    scenario = load_scenario(args.scenario)
    control = scenario.control
    # under target = "auto": read once here, not once per runner
    targets = station_targets(scenario).tolist() if control.target == "auto" else None
    window = env_kwargs.get("duration_s") or control.duration_s
    steps = int(math.ceil(window / control.interval_s))
    _start_ray(args.ray_address, args.runners)
    seeds = args.out / "training_seeds.csv"
    seeds.write_text("runner,sumo_seed\n")
    register_env("rampnet", RllibRampEnv)
    config = (
        PPOConfig()
        .environment(
            "rampnet",
            env_config={
                "scenario": args.scenario,
                "env_kwargs": env_kwargs,
                "seed": args.seed,
                "seed_log": str(seeds.resolve()),
                "targets_pct": targets,
            },
        )  # fmt: skip
        .framework("torch")
        .env_runners(
            num_env_runners=args.runners,
            num_envs_per_env_runner=1,
            num_cpus_per_env_runner=1,
            rollout_fragment_length=steps,
            batch_mode="complete_episodes",
            sample_timeout_s=None,  # a glendale episode takes minutes, past RLlib's 60 s
        )  # fmt: skip
        .multi_agent(
            policies={SHARED_MODULE}, policy_mapping_fn=lambda agent_id, *a, **k: SHARED_MODULE
        )  # fmt: skip
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=[64, 64]))
        .training(
            train_batch_size_per_learner=steps * max(1, args.runners),
            minibatch_size=min(args.batch_size, steps * max(1, args.runners)),
            num_epochs=args.n_epochs,
            lr=args.learning_rate,
            gamma=args.gamma,
        )  # fmt: skip
        .learners(num_learners=0)
        .resources(num_cpus_for_main_process=0)
        .reporting(metrics_num_episodes_for_smoothing=max(1, args.runners))  # per iteration
        .debugging(seed=args.seed)
    )
    algo = config.build_algo()
    _start_at_zero_mean(algo, args.log_std_init)
    rows: list[dict[str, float]] = []
    started = time.perf_counter()
    longest = 0.0
    stopped_by_budget = False
    with (args.out / "training_log.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=_LOG_COLUMNS)
        writer.writeheader()
        for iteration in range(args.iterations):
            elapsed = time.perf_counter() - started
            if args.budget_s is not None and elapsed + longest > args.budget_s:
                stopped_by_budget = True  # the next iteration would overrun the budget
                break
            t0 = time.perf_counter()
            result = algo.train()
            longest = max(longest, time.perf_counter() - t0)
            runners = result.get("env_runners", {})
            row = {
                "iteration": iteration + 1,
                "episodes": int(runners.get("num_episodes_lifetime", 0)),
                "env_steps": int(result.get("num_env_steps_sampled_lifetime", 0)),
                "wall_s": round(time.perf_counter() - started, 2),
                "return_mean": float(runners.get("episode_return_mean", math.nan)),
                "return_min": float(runners.get("episode_return_min", math.nan)),
                "return_max": float(runners.get("episode_return_max", math.nan)),
            }
            writer.writerow(row)
            fh.flush()
            rows.append(row)
            # a checkpoint every iteration: a run cut off keeps what it learned so far
            algo.save_to_path(str((args.out / "policy").resolve()))
            if not args.no_progress:
                print(f"iteration {row['iteration']}: {row['episodes']} episodes, return "
                      f"{row['return_mean']:.1f}, {row['wall_s']:.0f} s", flush=True)  # fmt: skip
    wall_s = time.perf_counter() - started
    policy_dir = algo.save_to_path(str((args.out / "policy").resolve()))
    algo.stop()
    if rows:
        _plot(rows, args.out / "training_curve.png")
    return {
        "trainer": "rllib",
        "iterations": len(rows),
        "episodes": rows[-1]["episodes"] if rows else 0,
        "env_steps": rows[-1]["env_steps"] if rows else 0,
        "train_wall_s": round(wall_s, 1),
        "stopped_by_budget": stopped_by_budget,
        "policy": str(policy_dir),
        "training_sumo_seeds": sorted(
            int(line.split(",")[1]) for line in seeds.read_text().splitlines()[1:]
        ),
    }
