"""The ramp-metering ParallelEnv as an RLlib ``MultiAgentEnv`` (``rampnet train --trainer rllib``).

In the package (not in ``examples/``) so that RLlib's environment runners, Ray actors in their
own processes or on other hosts, can import it wherever rampnet is installed.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from ray.rllib.env.multi_agent_env import MultiAgentEnv

from rampnet import sim
from rampnet.agents.baseline import alinea_baseline
from rampnet.common.scenario import Scenario
from rampnet.control.policies.controller import rate_from_action
from rampnet.coordinator.identification.model_io import station_targets
from rampnet.networks import load_scenario

__all__ = ["POLICY_BOX", "RUNNER_SEED_STRIDE", "RllibRampEnv"]

#: The box the RLlib policy acts in.
POLICY_BOX = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
#: SUMO seeds of different runners are this far apart.
RUNNER_SEED_STRIDE = 1000


class RllibRampEnv(MultiAgentEnv):
    """:class:`rampnet.sim.ramp_env.RampMeteringEnv` as an RLlib ``MultiAgentEnv``.

    Unlike RLlib's ``ParallelPettingZooEnv`` it does not reset the world on construction (a
    reset runs the whole burn-in). Actions in :data:`POLICY_BOX` are mapped onto the
    environment's action box.

    Parameters
    ----------
    config : dict
        ``scenario`` (spec or file), ``env_kwargs`` (keyword arguments of
        :func:`sim.parallel_env` but ``baseline``: with ``action = "residual"`` ALINEA is built
        here, as the ``alinea`` controller builds it), ``seed`` (SUMO seed base: runner ``i``'s
        episodes run on ``seed + 1 + 1000 i``, ``+ 1`` …), ``seed_log`` (optional: a CSV file
        each reset appends ``runner,sumo_seed`` to), ``targets_pct`` (optional, under ``target =
        "auto"``: the per-station targets (%, one per station) the trainer resolved once for
        every runner; without them each env reads them from the scenario's ``targets_file``);
        RLlib adds ``worker_index``.
    """

    def __init__(self, config: dict[str, Any]) -> None:
        super().__init__()
        scenario = load_scenario(config["scenario"])
        kwargs = dict(config.get("env_kwargs", {}))
        # under target = "auto" rewards and ALINEA use the targets the controllers track
        targets = _targets(scenario, config.get("targets_pct"))
        if targets is not None:
            kwargs.setdefault("targets_pct", targets)
        if kwargs.get("action") == "residual":
            kwargs["baseline"] = alinea_baseline(scenario, targets)
        self.env = sim.parallel_env(scenario, **kwargs)
        self.possible_agents = list(self.env.possible_agents)
        self.agents = list(self.possible_agents)
        self.observation_spaces = {a: self.env.observation_space(a) for a in self.agents}
        self.action_spaces = {a: POLICY_BOX for a in self.agents}
        self.runner = int(getattr(config, "worker_index", 0))
        self._seed = int(config.get("seed", 1000)) + 1 + RUNNER_SEED_STRIDE * self.runner
        self._episodes = 0
        log = config.get("seed_log")
        self._seed_log = Path(log) if log else None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, Any]:
        # Our own seed chain (RLlib's seed argument is ignored): disjoint per runner.
        sumo_seed = self._seed + self._episodes
        obs, infos = self.env.reset(seed=sumo_seed, options=options)
        self._episodes += 1
        if self._seed_log is not None:
            with self._seed_log.open("a") as fh:  # one short line per episode, any runner
                fh.write(f"{self.runner},{sumo_seed}\n")
        self.agents = list(self.env.agents)
        return obs, infos

    def step(self, action_dict: dict[Any, Any]) -> tuple[Any, Any, Any, Any, Any]:
        actions = {}
        for agent, action in action_dict.items():
            space = self.env.action_space(agent)
            low, high = float(space.low[0]), float(space.high[0])
            actions[agent] = rate_from_action(np.asarray(action, dtype=float), -1.0, 1.0,
                                              low, high)  # fmt: skip
        obs, rewards, terminated, truncated, infos = self.env.step(actions)
        terminated["__all__"] = all(terminated.values())
        truncated["__all__"] = all(truncated.values())
        self.agents = list(self.env.agents)
        return obs, rewards, terminated, truncated, infos

    def close(self) -> None:
        self.env.close()


def _targets(scenario: Scenario, given: Sequence[float] | None) -> np.ndarray | None:
    """The per-station targets (%) under ``target = "auto"``: ``given`` (resolved once by the
    trainer) or read; None under ``"fixed"``."""
    if scenario.control.target != "auto":
        return None
    if given is not None:
        return np.array(given, dtype=float)
    return station_targets(scenario)
