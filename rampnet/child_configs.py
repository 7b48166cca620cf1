"""The config object of every process ``rampnet launch`` starts, and their files.

The launcher turns its :class:`~rampnet.launch_config.LaunchConfig` into one validated config
object per child (:class:`ChildConfigs`) and writes each as a JSON file under the run's folder
(``config/coordinator.json``, ``config/agent-<meter>.json``, ``config/bridge.json``); a child is
started as ``rampnet <role> --config FILE`` and reads nothing else (bar the deployment key, which
stays in the environment).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from agents.agent_process import AgentConfig, AgentProcessConfig
from agents.law_spec import meter_target
from common.configfile import write_config
from common.scenario import Scenario
from common.wire.bus import BusConfig
from common.wire.protocol import key_chunk
from coordinator.config import CoordinatorConfig, CoordinatorProcessConfig
from networks import ScenarioRef
from rampnet.controllers import MPC_KINDS
from rampnet.launch_config import LaunchConfig
from sim.bridge import BridgeConfig, BridgeProcessConfig

__all__ = ["ChildConfigs", "ChildFile", "child_configs", "write_child_configs"]

ChildRole = Literal["coordinator", "agent", "bridge"]


@dataclass(frozen=True)
class ChildConfigs:
    """Every child's config object of one launch.

    Attributes
    ----------
    coordinator : CoordinatorProcessConfig or None
        None for a local-law controller (no coordinator runs); else it plans the MPC or the
        network law (HERO, METALINE).
    agents : dict of str to AgentProcessConfig
        By meter id, in scenario order.
    bridge : BridgeProcessConfig
    """

    coordinator: CoordinatorProcessConfig | None
    agents: dict[str, AgentProcessConfig]
    bridge: BridgeProcessConfig


@dataclass(frozen=True)
class ChildFile:
    """A child as the launcher starts it: ``rampnet <role> --config <path>``."""

    name: str
    role: ChildRole
    path: Path


def child_configs(
    scenario: Scenario, config: LaunchConfig, out: Path, bus: BusConfig
) -> ChildConfigs:
    """The children's config objects for a run of ``scenario`` into ``out``.

    Parameters
    ----------
    scenario : Scenario
        With the run's window applied (the children load it from its file with that window).
    config : LaunchConfig
    out : Path
        The run's folder; the children's outputs go under it.
    bus : BusConfig
        How the children join the launcher's bus.
    """
    spec = config.controller
    ref = ScenarioRef.of(scenario)
    coordinator = None
    if spec.uses_coordinator:
        coordinator = CoordinatorProcessConfig(
            scenario=ref,
            coordinator=_coordinator_config(config),
            state_dir=out / "coordinator",
            bus=bus,
            faults=config.faults.for_role("coordinator"),
        )
    station_targets = spec.station_targets(scenario)
    targets = None if station_targets is None else station_targets.tolist()
    agents = {
        meter: AgentProcessConfig(
            scenario=ref,
            agent=AgentConfig(
                meter_id=meter,
                law=spec.local_law,
                expect_plans=spec.uses_coordinator,
                plan_timeout_s=config.plan_timeout_s,
                bridge_grace_s=config.bridge_grace_s,
                target_pct=meter_target(scenario, i, targets),
                policy_path=spec.model_path if spec.law == "policy" else None,
            ),
            bus=bus,
            faults=config.faults.for_role("agent"),
            stats_path=out / "agents" / f"{key_chunk(meter)}.json",
        )
        for i, meter in enumerate(scenario.meter_ids)
    }
    bridge = BridgeProcessConfig(
        scenario=ref,
        bridge=BridgeConfig(
            seed=config.seed,
            deadline_s=config.deadline_s,
            expect_coordinator=spec.uses_coordinator,
            pace_s=config.pace_s,
        ),
        out=out / "bridge",
        bus=bus,
        faults=config.faults.for_role("bridge"),
    )
    return ChildConfigs(coordinator, agents, bridge)


def _coordinator_config(config: LaunchConfig) -> CoordinatorConfig:
    """What the coordinator plans with: the MPC on its model, or the network law (HERO,
    METALINE) with its settings file."""
    spec = config.controller
    if spec.is_network_law:
        settings = None if spec.settings_path is None else spec.settings_path.resolve()
        return CoordinatorConfig(
            planner=spec.law,  # type: ignore[arg-type]
            law_settings=settings,
            queue_override=spec.queue_override,
            bridge_grace_s=config.bridge_grace_s,
        )
    return CoordinatorConfig(
        kind=MPC_KINDS[spec.law],
        model_path=spec.model_path,
        learn_online=config.learn_online,
        min_steps=config.min_steps,
        refit_every=config.refit_every,
        bridge_grace_s=config.bridge_grace_s,
        mpc=spec.mpc_config,
        mpc_preset=spec.preset,  # type: ignore[arg-type]
    )


def write_child_configs(folder: Path, configs: ChildConfigs) -> list[ChildFile]:
    """Write each child's config into ``folder``; the children in start order (coordinator,
    agents, bridge), named as the fault plan names them (``coordinator``, ``agent:<meter>``,
    ``bridge``)."""
    files = []
    if configs.coordinator is not None:
        path = write_config(folder / "coordinator.json", configs.coordinator)
        files.append(ChildFile("coordinator", "coordinator", path))
    for meter, agent in configs.agents.items():
        path = write_config(folder / f"agent-{key_chunk(meter)}.json", agent)
        files.append(ChildFile(f"agent:{meter}", "agent", path))
    files.append(
        ChildFile("bridge", "bridge", write_config(folder / "bridge.json", configs.bridge))
    )
    return files
