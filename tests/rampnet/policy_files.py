"""Policy files for the tests: untrained Stable-Baselines3 PPO zips of given spaces."""

from __future__ import annotations

from pathlib import Path

import gymnasium
import numpy as np

__all__ = ["save_policy"]


class _Spaces(gymnasium.Env):
    """Spaces only: enough for SB3 to build and save an (untrained) policy."""

    def __init__(self, observation_space: gymnasium.Space, action_space: gymnasium.Space):
        self.observation_space, self.action_space = observation_space, action_space


def save_policy(
    path: Path,
    observation_space: gymnasium.Space,
    *,
    low: float = -1.0,
    high: float = 1.0,
    zero_mean: bool = False,
) -> Path:
    """An untrained PPO policy; with ``zero_mean`` its mean action is exactly 0 everywhere."""
    import torch
    from stable_baselines3 import PPO

    action_space = gymnasium.spaces.Box(low, high, shape=(1,), dtype=np.float32)
    model = PPO("MlpPolicy", _Spaces(observation_space, action_space), device="cpu", seed=0)
    if zero_mean:
        with torch.no_grad():
            for parameter in model.policy.action_net.parameters():
                parameter.zero_()
    model.save(path)
    return path
