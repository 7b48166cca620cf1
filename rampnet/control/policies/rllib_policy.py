"""An RLlib policy (``examples/train_marl.py --trainer rllib``) for ``policy:PATH``.

``PATH`` is the checkpoint folder the trainer writes (``OUT/policy``); the shared module is
``learner_group/learner/rl_module/shared`` in it. Its deterministic action is the mean of its
Gaussian (the first half of the module's ``action_dist_inputs``), in the box [-1, 1] the
trainer's environment maps onto the environment's own action box.

Ray (the ``scale`` extra) and torch (the ``marl`` extra) are imported only when a policy is
loaded.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rampnet.common.errors import ConfigError

__all__ = ["RLLIB_MODULE_PATH", "RllibPolicy", "is_rllib_checkpoint"]

#: The shared module inside an RLlib algorithm checkpoint.
RLLIB_MODULE_PATH = Path("learner_group") / "learner" / "rl_module" / "shared"


def is_rllib_checkpoint(path: Path) -> bool:
    """Whether ``path`` is a folder holding an RLlib checkpoint's shared module."""
    return (Path(path) / RLLIB_MODULE_PATH).is_dir()


class RllibPolicy:
    """The shared RLlib module of a checkpoint, on the CPU, acting deterministically.

    Parameters
    ----------
    path : Path
        The checkpoint folder.

    Raises
    ------
    ConfigError
        Ray or torch missing, no shared module in ``path``, or a module that cannot be loaded.
    """

    def __init__(self, path: Path) -> None:
        path = Path(path)
        if not is_rllib_checkpoint(path):
            raise ConfigError(f"{str(path)!r} is not an RLlib checkpoint with a module "
                              f"{str(RLLIB_MODULE_PATH)!r}")  # fmt: skip
        try:
            import torch
            from ray.rllib.core.columns import Columns
            from ray.rllib.core.rl_module.rl_module import RLModule
        except ImportError as exc:
            raise ConfigError(f"RLlib policies need the scale and marl extras "
                              f"(pip install 'rampnet[scale,marl]'): {exc}") from None  # fmt: skip
        torch.set_num_threads(1)
        try:
            module: Any = RLModule.from_checkpoint(str(path / RLLIB_MODULE_PATH))
        except Exception as exc:  # noqa: BLE001 - RLlib raises many kinds for a bad checkpoint
            raise ConfigError(f"{str(path)!r}: the RLlib module cannot be loaded: "
                              f"{type(exc).__name__}: {exc}") from None  # fmt: skip
        module.eval()  # a torch module: inference mode
        self._module = module
        self._obs_key = Columns.OBS
        space = self._module.observation_space
        shape = getattr(space, "shape", None)
        self.observation_shape: tuple[int, ...] = tuple(shape) if shape is not None else ()

    def actions(self, observations: np.ndarray) -> np.ndarray:
        """Deterministic actions, shape (m,), in [-1, 1] (the Gaussian's means, clipped).

        Parameters
        ----------
        observations : ndarray, shape (m, d)
        """
        import torch

        batch = {self._obs_key: torch.as_tensor(np.asarray(observations, dtype=np.float32))}
        with torch.no_grad():
            logits = self._module.forward_inference(batch)["action_dist_inputs"]
        means = logits[:, : logits.shape[1] // 2].cpu().numpy().reshape(-1)
        return np.clip(means, -1.0, 1.0)
