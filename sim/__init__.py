"""The SUMO world: scenarios, meters, detectors, metrics and the PettingZoo ParallelEnv.

``sim.parallel_env("glendale")`` returns the ParallelEnv, ``sim.env(...)`` its AEC form, as
PettingZoo's own environment modules do. Nothing SUMO-related is imported until it is used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pathlib import Path

    from pettingzoo import AECEnv

    from rampnet.common.scenario import Scenario
    from rampnet.sim.ramp_env import RampMeteringEnv

__all__ = ["env", "parallel_env"]


def parallel_env(scenario: Scenario | str | Path, **options: Any) -> RampMeteringEnv:
    """The ramp-metering ParallelEnv for a bundled spec or a scenario file.

    See :mod:`rampnet.sim.ramp_env` for observations, actions and rewards.
    """
    from rampnet.sim.ramp_env import RampMeteringEnv

    return RampMeteringEnv(scenario, **options)


def env(scenario: Scenario | str | Path, **options: Any) -> AECEnv:
    """The same environment in PettingZoo's AEC form (``parallel_to_aec``)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(scenario, **options))
