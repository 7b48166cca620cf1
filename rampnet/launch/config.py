"""The settings of a distributed run (``rampnet launch``), for the launcher and its reports.

Settings the launcher hands on to a child take their defaults from the child's own config class,
so each default is written once.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from rampnet.agents.agent_process import AgentConfig
from rampnet.common.errors import ConfigError
from rampnet.common.wire.bus import BusConfig
from rampnet.control.specs import ControllerSpec
from rampnet.coordinator.config import CoordinatorConfig
from rampnet.launch.fault_plan import FaultPlan
from rampnet.sim.bridge import BridgeConfig
from rampnet.sim.gui import gui_settings

__all__ = ["LaunchConfig"]


@dataclass(frozen=True)
class LaunchConfig:
    """Settings of a distributed run.

    Parameters
    ----------
    controller : ControllerSpec
        A local law (every agent runs it, no coordinator), or an MPC or a network law (HERO,
        METALINE): the coordinator plans it and the agents run their fallback law
        (:attr:`~rampnet.control.specs.ControllerSpec.local_law`: ALINEA, ``alinea+q`` for HERO).
    seed : int
        SUMO seed.
    plan_timeout_s : float
        Agents' wait for a plan after their measurement (wall s).
    deadline_s : float
        Bridge's wait for applied rates after publishing a measurement (wall s).
    listen, connect : tuple of str
        Zenoh endpoints of the launcher's bus (default: listen on a free loopback port).
    prefix : str
        Deployment prefix of the keys.
    learn_online : bool
        The coordinator starts without a model and runs its whole life cycle (MPC only).
    min_steps, refit_every : int
        With ``learn_online``: steps recorded before the first fit, and refit period (0: never).
    key_file : Path, optional
        Deployment key (default: a fresh random key per run).
    faults : FaultPlan
        Bus faults, process kills and restarts, a slow coordinator (see
        :mod:`rampnet.launch.fault_plan`). With any, a fault report is written and printed.
    pace_s : float
        Least wall time per control step (s; 0: as fast as the processes go). A paced run gives
        restarted processes real time to come back, as in the field.
    bridge_grace_s : float
        How long agents and coordinator wait for a bridge that went away before exiting (s).
    fault_report : bool
        Write the fault report even without injected faults (e.g. with a rogue publisher on the
        bus).
    start_timeout_s : float
        How long to wait for every token (s).
    allow_rejected : bool
        Run the MPC on a model file its validation rejected (else refused before any start).
    gui : bool
        The bridge runs its world in ``sumo-gui`` (``--gui``; :attr:`BridgeConfig.gui`); the
        bridge process needs a display (``$DISPLAY``, which it inherits).
    gui_delay_ms : float
        The GUI's delay between SUMO steps (ms, ``--gui-delay``); only with ``gui``.
    dashboard : (str, int) or None
        ``(host, port)`` to serve ``rampnet dashboard`` on for the run (``--dashboard``), started
        with the children, on the launcher's bus, stopped a second after the end; None: none.
    agents_per_process : int
        Agents per process (``--agents-per-process``, >= 1): 1, one ``rampnet agent`` process per
        meter; N > 1, ceil(meters / N) ``rampnet agent-host`` processes of N agents each (the
        last may have fewer), each agent with its own Zenoh session, thread and failure domain
        (:mod:`rampnet.agents.agent_host`); ``kill-agent``/``restart-agent`` faults then stop and
        start the agent inside its host.
    """

    controller: ControllerSpec
    seed: int = BridgeConfig.seed
    plan_timeout_s: float = AgentConfig.plan_timeout_s
    deadline_s: float = BridgeConfig.deadline_s
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    prefix: str = BusConfig.prefix
    learn_online: bool = CoordinatorConfig.learn_online
    min_steps: int = CoordinatorConfig.min_steps
    refit_every: int = CoordinatorConfig.refit_every
    key_file: Path | None = None
    faults: FaultPlan = field(default_factory=FaultPlan)
    pace_s: float = BridgeConfig.pace_s
    bridge_grace_s: float = AgentConfig.bridge_grace_s
    fault_report: bool = False
    start_timeout_s: float = 180.0
    allow_rejected: bool = False
    gui: bool = BridgeConfig.gui
    gui_delay_ms: float = BridgeConfig.gui_delay_ms
    dashboard: tuple[str, int] | None = None
    agents_per_process: int = 1

    @property
    def reports_faults(self) -> bool:
        return self.fault_report or not self.faults.empty

    def __post_init__(self) -> None:
        n = self.agents_per_process
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ConfigError(f"agents_per_process (--agents-per-process) must be an integer >= 1, "
                              f"got {n!r}")  # fmt: skip
        if self.dashboard is not None:
            host, port = self.dashboard
            port_ok = isinstance(port, int) and not isinstance(port, bool) and 1 <= port <= 65535
            if not isinstance(host, str) or not host or not port_ok:
                raise ConfigError(f"dashboard must be (host, port 1-65535), got {self.dashboard!r}")
        gui_settings(self.gui, self.gui_delay_ms)  # a bad delay, or one without the GUI
        if self.deadline_s <= self.plan_timeout_s:
            raise ConfigError(
                f"the bridge's deadline ({self.deadline_s} s) must exceed the agents' plan "
                f"timeout ({self.plan_timeout_s} s)"
            )
        if self.controller.law == "district-mpc":
            raise ConfigError(
                f"controller {self.controller.label!r}: the district MPC runs in-process "
                f"(rampnet compare) only; rampnet launch has no district coordinators yet"
            )
        if self.learn_online and not self.controller.is_mpc:
            raise ConfigError(
                f"--learn-online needs an MPC controller; {self.controller.label!r} learns no model"
            )
        if self.controller.is_mpc and self.controller.model_path is None and not self.learn_online:
            raise ConfigError(
                f"controller {self.controller.label!r} needs a model file "
                f"({self.controller.law}:model.json) or --learn-online"
            )
        if not 0.0 <= self.pace_s <= 3600.0:
            raise ConfigError(f"pace_s must be in [0, 3600] s, got {self.pace_s!r}")
        needs_coordinator = self.faults.slow_s > 0 or any(
            e.target == "coordinator" for e in self.faults.events
        )
        if needs_coordinator and not self.controller.uses_coordinator:
            raise ConfigError(f"coordinator faults need an MPC or a network-law controller, not "
                              f"{self.controller.label!r}")  # fmt: skip
