"""Trained policies as controllers.

A Stable-Baselines3 zip or an RLlib checkpoint is ``policy:PATH`` in ``compare``
(:class:`PolicyController`) and an agent's law in ``launch`` (:class:`PolicyStateLaw`);
:mod:`rampnet.control.policies.rllib_env` is the env as RLlib trains it.
"""

from rampnet.control.policies.controller import PolicyController, load_policy
from rampnet.control.policies.state_law import PolicyStateLaw

__all__ = ["PolicyController", "PolicyStateLaw", "load_policy"]
