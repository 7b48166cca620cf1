"""The config object of every process ``rampnet launch`` starts, and their files.

The launcher turns its :class:`~rampnet.launch.config.LaunchConfig` into one validated config
object per child (:class:`ChildConfigs`) and writes each as a JSON file under the run's folder
(``config/coordinator.json``, ``config/agent-<meter>.json``, ``config/bridge.json``); a child is
started as ``rampnet <role> --config FILE`` and reads nothing else (bar the deployment key, which
stays in the environment). With ``agents_per_process`` N > 1 the agents' files are written all
the same, and ``config/host-<i>.json`` (:class:`~rampnet.agents.agent_host.AgentHostConfig`) lists
the files of host ``i``'s agents: the launcher starts the hosts (``rampnet agent-host``), not the
agents.

The per-station targets of the run (``target = "auto"``) are resolved once, here: each agent's
config holds its station's, and ``targets.json`` (:class:`RunTargets`) beside the children's
configs holds every station's, from which the run's result is measured
(:mod:`rampnet.launch.distributed_results`), so the launcher reads the targets or model file once.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from rampnet.agents.agent_host import AgentHostConfig
from rampnet.agents.agent_process import AgentConfig, AgentProcessConfig
from rampnet.agents.law_spec import meter_target
from rampnet.common.configfile import read_config, write_config
from rampnet.common.errors import ConfigError
from rampnet.common.scenario import Scenario
from rampnet.common.wire.bus import BusConfig
from rampnet.common.wire.protocol import key_chunk
from rampnet.control.specs import MPC_KINDS
from rampnet.coordinator.config import CoordinatorConfig, CoordinatorProcessConfig
from rampnet.launch.config import LaunchConfig
from rampnet.networks import ScenarioRef
from rampnet.sim.bridge import BridgeConfig, BridgeProcessConfig

__all__ = [
    "CONFIG_DIR",
    "TARGETS_FILE",
    "HOSTS_DIR",
    "ChildConfigs",
    "ChildFile",
    "HostPlan",
    "RunTargets",
    "child_configs",
    "host_plans",
    "read_run_targets",
    "write_child_configs",
]

ChildRole = Literal["coordinator", "agent", "agent-host", "bridge"]
#: The folder under a run's folder the launcher writes the children's configs into.
CONFIG_DIR = "config"
#: The folder under a run's folder the agent hosts write their figures into.
HOSTS_DIR = "hosts"
#: The file beside the children's configs with the run's per-station targets.
TARGETS_FILE = "targets.json"


@dataclass(frozen=True)
class RunTargets:
    """The per-station targets one launch tracks, resolved once by the launcher.

    Attributes
    ----------
    station_ids : tuple of str
        The scenario's stations, in order.
    targets_pct : tuple of float or None
        Each station's target occupancy (%) under ``target = "auto"``; None under ``"fixed"``
        (the scenario's one target).
    """

    station_ids: tuple[str, ...]
    targets_pct: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.targets_pct is not None and len(self.targets_pct) != len(self.station_ids):
            raise ConfigError(
                f"RunTargets: {len(self.targets_pct)} targets for {len(self.station_ids)} "
                f"stations {list(self.station_ids)}"
            )

    @property
    def array(self) -> np.ndarray | None:
        """The targets as an array of shape (n,) (%), or None."""
        return None if self.targets_pct is None else np.array(self.targets_pct, dtype=float)

    def for_scenario(self, scenario: Scenario) -> np.ndarray | None:
        """:attr:`array`, checked against ``scenario``'s stations.

        Raises
        ------
        ConfigError
            If the stations are not the scenario's, in order.
        """
        if self.station_ids != tuple(scenario.station_ids):
            raise ConfigError(
                f"run targets are for stations {list(self.station_ids)}, not scenario "
                f"{scenario.name!r}'s {list(scenario.station_ids)}"
            )
        return self.array


def read_run_targets(folder: Path) -> RunTargets | None:
    """The run targets :func:`write_child_configs` wrote into ``folder``; None if it wrote none.

    Raises
    ------
    ConfigError
        If the file is there but unreadable or malformed (naming the file and the field).
    """
    path = Path(folder) / TARGETS_FILE
    return read_config(path, RunTargets) if path.is_file() else None


@dataclass(frozen=True)
class HostPlan:
    """One agent host of a launch: the agents it runs and where its files go.

    Attributes
    ----------
    name : str
        Its child name, ``host:<i>``.
    meters : tuple of str
        The meters of its agents, in scenario order.
    stats_path : Path
        Its figures (``hosts/host-<i>.json`` under the run's folder).
    log_dir : Path
        The folder of the per-agent logs (the run's ``logs/``).
    """

    name: str
    meters: tuple[str, ...]
    stats_path: Path
    log_dir: Path


def host_plans(meters: tuple[str, ...], per_process: int, out: Path) -> tuple[HostPlan, ...]:
    """The agent hosts of a run into ``out``: consecutive meters, ``per_process`` a host (the
    last host takes the rest); none for ``per_process`` 1 (one process per agent)."""
    if per_process <= 1:
        return ()
    groups = [meters[i : i + per_process] for i in range(0, len(meters), per_process)]
    return tuple(
        HostPlan(f"host:{i}", tuple(group), out / HOSTS_DIR / f"host-{i}.json", out / "logs")
        for i, group in enumerate(groups)
    )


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
    targets : RunTargets or None
        The run's per-station targets, resolved once (each agent's config holds its station's);
        None: not resolved (nothing is written for them).
    hosts : tuple of HostPlan
        The agent hosts that run the agents (``agents_per_process`` > 1); empty: one process per
        agent.
    """

    coordinator: CoordinatorProcessConfig | None
    agents: dict[str, AgentProcessConfig]
    bridge: BridgeProcessConfig
    targets: RunTargets | None = None
    hosts: tuple[HostPlan, ...] = ()


@dataclass(frozen=True)
class ChildFile:
    """A child as the launcher starts it: ``rampnet <role> --config <path>``.

    Attributes
    ----------
    name : str
        Its name (``coordinator``, ``agent:<meter>``, ``host:<i>``, ``bridge``).
    role : {"coordinator", "agent", "agent-host", "bridge"}
    path : Path
        Its config file.
    agents : tuple of str
        An agent host's meters (empty for the other roles).
    """

    name: str
    role: ChildRole
    path: Path
    agents: tuple[str, ...] = ()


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
    resolved = spec.station_targets(scenario)  # the one read of the targets for the run
    targets = None if resolved is None else [float(t) for t in resolved]
    run_targets = RunTargets(
        tuple(scenario.station_ids), None if targets is None else tuple(targets)
    )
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
            gui=config.gui,
            gui_delay_ms=config.gui_delay_ms,
        ),
        out=out / "bridge",
        bus=bus,
        faults=config.faults.for_role("bridge"),
    )
    hosts = host_plans(tuple(scenario.meter_ids), config.agents_per_process, out)
    return ChildConfigs(coordinator, agents, bridge, run_targets, hosts)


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
        online=spec.online,
    )


def write_child_configs(folder: Path, configs: ChildConfigs) -> list[ChildFile]:
    """Write each child's config into ``folder``; the children in start order (coordinator,
    agents or agent hosts, bridge), named as the fault plan names them (``coordinator``,
    ``agent:<meter>``, ``bridge``; a host ``host:<i>``). The run's targets, when resolved, go to
    ``folder/targets.json`` (:func:`read_run_targets`). Each agent's file is written with or
    without hosts; with hosts, ``host-<i>.json`` lists its agents' files."""
    if configs.targets is not None:
        write_config(folder / TARGETS_FILE, configs.targets)
    files = []
    if configs.coordinator is not None:
        path = write_config(folder / "coordinator.json", configs.coordinator)
        files.append(ChildFile("coordinator", "coordinator", path))
    agent_files = {}
    for meter, agent in configs.agents.items():
        agent_files[meter] = write_config(folder / f"agent-{key_chunk(meter)}.json", agent)
        if not configs.hosts:
            files.append(ChildFile(f"agent:{meter}", "agent", agent_files[meter]))
    for i, host in enumerate(configs.hosts):
        host_config = AgentHostConfig(
            agents=tuple(agent_files[m] for m in host.meters),
            name=host.name,
            stats_path=host.stats_path,
            log_dir=host.log_dir,
            commands=True,
        )
        path = write_config(folder / f"host-{i}.json", host_config)
        files.append(ChildFile(host.name, "agent-host", path, host.meters))
    files.append(
        ChildFile("bridge", "bridge", write_config(folder / "bridge.json", configs.bridge))
    )
    return files
