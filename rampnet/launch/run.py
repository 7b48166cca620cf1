"""``rampnet launch``: the distributed system on one machine (or several), from one command.

The launcher hosts the bus (a Zenoh session in router mode on a free loopback port, or on
``--listen``), writes one config file per child under ``config/``
(:mod:`rampnet.launch.child_configs`), starts the coordinator (for an MPC or a network law) and one
agent process per meter (or, with ``--agents-per-process N``, one agent host per N meters), each
as ``rampnet <role> --config FILE``, waits for all the agents' liveliness tokens, then starts the
bridge, which runs the world. When the bridge ends the run, every child
exits; on an error or Ctrl-C the launcher terminates them (then kills what is left), so no process
outlives it. It writes the same result files as ``rampnet compare``, plus ``distributed.json``
(misses, latencies, deadline share, per-process figures) and the children's logs under ``logs/``.

Every message is signed with a fresh deployment key for the run (or the one in ``--key-file``),
handed to the children in ``$RAMPNET_KEY``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import secrets
import socket
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rampnet.common.errors import BusError, ConfigError, ProtocolError
from rampnet.common.scenario import Scenario
from rampnet.common.wire.bus import BusConfig, Inbox, Presence, free_tcp_endpoint
from rampnet.common.wire.protocol import Codec, NetworkState, key_chunk, load_key
from rampnet.control.episode import EpisodeResult, run_episode
from rampnet.control.preflight import ModelVerdict, preflight
from rampnet.launch.child_configs import ChildFile, child_configs, write_child_configs
from rampnet.launch.children import Children
from rampnet.launch.config import LaunchConfig
from rampnet.launch.distributed_results import assemble_run
from rampnet.launch.fault_plan import ProcessEvent
from rampnet.launch.fault_report import format_fault_report, write_fault_report
from rampnet.results.folder import save_run_trajectory, write_results
from rampnet.results.versions import software_versions
from rampnet.sim.gui import require_display

__all__ = ["LaunchOutput", "launch"]


@dataclass
class LaunchOutput:
    """A finished distributed run."""

    out: Path
    result: EpisodeResult
    summary: Any
    distributed: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class _Buses:
    """The launcher's own session (a router) and how its children join it."""

    host: BusConfig
    child: BusConfig


@dataclass(frozen=True)
class _ChildrenRun:
    """How the children's run went: the bridge's exit code, and the time until all were up."""

    bridge_code: int
    startup_s: float


def launch(
    scenario: Scenario,
    config: LaunchConfig,
    out: Path,
    *,
    progress: bool = True,
    baseline_tts_veh_h: float | None = None,
) -> LaunchOutput:
    """Run the distributed system for one seed and write the result files into ``out``.

    Parameters
    ----------
    scenario : Scenario
        With any duration / burn-in override already applied (the children get the same).
    config : LaunchConfig
    out : Path
        Results folder (created).
    progress : bool
        Show a progress bar over the steps (from the bridge's state messages).
    baseline_tts_veh_h : float, optional
        With faults: the fault-free run's TTS for the report (default: run it in-process).

    Raises
    ------
    ConfigError
        If ``config.dashboard``'s address cannot be served on (the port in use: naming it).
        If the scenario does not fit its network or the controller does not fit the scenario
        (:func:`rampnet.control.preflight.preflight`: before anything starts or ``out`` is created),
        e.g. a model its validation rejected without ``config.allow_rejected`` (ModelError),
        or ``config.gui`` without a display (:func:`rampnet.sim.gui.require_display`).
    BusError
        If a process does not show up in time (naming it, with its error), or the bridge fails
        (naming its error; after a planned ``kill-bridge`` too: the fault report is written
        first).
    """
    verdicts = preflight(scenario, [config.controller], allow_rejected=config.allow_rejected)
    if config.gui:
        require_display()  # the bridge inherits $DISPLAY
    if config.dashboard is not None:
        _check_free(*config.dashboard)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    key = (load_key(config.key_file) if config.key_file else None) or secrets.token_bytes(32)
    buses = _buses(config)
    files = write_child_configs(out / "config", child_configs(scenario, config, out, buses.child))
    children = Children(
        out / "logs", {**os.environ, "RAMPNET_KEY": key.hex(), "PYTHONUNBUFFERED": "1"}
    )
    run = _run_children(scenario, config, buses.host, Codec(key), files, children, started,
                        progress)  # fmt: skip
    if run.bridge_code != 0:
        if config.reports_faults:
            report = write_fault_report(out, scenario, config, children.exit_codes(),
                                        children.events, None)  # fmt: skip
            print(format_fault_report(report))
        error = children.last_error("bridge")
        raise BusError(f"the bridge exited with code {run.bridge_code}"
                       + (f" ({error})" if error else "")
                       + f"; see {children.log_path('bridge')}")  # fmt: skip
    return _write_outputs(scenario, config, out, children, started, run.startup_s, progress,
                          baseline_tts_veh_h, verdicts)  # fmt: skip


def _buses(config: LaunchConfig) -> _Buses:
    listen = config.listen or (free_tcp_endpoint(),)
    child_endpoint = listen[0].replace("0.0.0.0", "127.0.0.1").replace("[::]", "[::1]")
    host = BusConfig(mode="router", listen=listen, connect=config.connect,
                     multicast_scouting=False, prefix=config.prefix)  # fmt: skip
    # Children keep trying the router for as long as the launcher waits for them: 200 starting at
    # once on 2 cores can keep a router from answering a first handshake in time.
    child = BusConfig(mode="client", connect=(child_endpoint,), multicast_scouting=False,
                      prefix=config.prefix,
                      connect_timeout_s=min(config.start_timeout_s, 86400.0))  # fmt: skip
    return _Buses(host, child)


def _run_children(
    scenario: Scenario,
    config: LaunchConfig,
    bus: BusConfig,
    codec: Codec,
    files: Sequence[ChildFile],
    children: Children,
    started: float,
    progress: bool,
) -> _ChildrenRun:
    """Host the bus; start the coordinator and agents, then the bridge once all are up; follow
    the bridge to its end. On any error (or Ctrl-C) every child is stopped at once."""
    keys = bus.keys
    inbox = Inbox()
    try:
        with bus.open() as session:
            subs = [
                session.liveliness().declare_subscriber(
                    keys.all_alive(), inbox.liveliness_callback(), history=True
                ),
                session.declare_subscriber(keys.state, inbox.callback("state")),
            ]
            token = session.liveliness().declare_token(keys.alive("launcher", "main"))
            if config.dashboard is not None:
                _start_dashboard(config, bus, children, progress)
            for child in files:
                if child.role != "bridge":
                    children.start(child)
            need_coordinator = any(child.role == "coordinator" for child in files)
            _wait_tokens(inbox, bus, scenario, need_coordinator, children,
                         config.start_timeout_s)  # fmt: skip
            if config.dashboard is not None:
                _wait_serving(*config.dashboard, children, config.start_timeout_s)
            startup_s = time.perf_counter() - started
            bridge = children.start(next(child for child in files if child.role == "bridge"))
            _follow(bridge, inbox, codec, scenario, children, config.faults.events, progress)
            children.stop()
            token.undeclare()
            for sub in subs:
                sub.undeclare()
    except BaseException:
        children.stop(grace_s=0.0)
        raise
    return _ChildrenRun(bridge.returncode, startup_s)


#: The dashboard's child name (its log is ``logs/dashboard.log``).
DASHBOARD = "dashboard"


def _check_free(host: str, port: int) -> None:
    """Raise ConfigError naming ``host:port`` if the dashboard could not serve on it."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            why = "the port is in use" if exc.errno == 98 else exc.strerror or str(exc)
            raise ConfigError(f"--dashboard {host}:{port}: cannot serve on it: {why}") from None


def _start_dashboard(config: LaunchConfig, bus: BusConfig, children: Children,
                     progress: bool) -> None:  # fmt: skip
    """Start ``rampnet dashboard`` on the launcher's bus (a client of its router)."""
    if config.dashboard is None:
        return
    host, port = config.dashboard
    endpoint = bus.listen[0].replace("0.0.0.0", "127.0.0.1").replace("[::]", "[::1]")
    bind = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
    args = ["dashboard", "--bind", bind, "--connect", endpoint, "--mode", "client",
            "--no-multicast", "--prefix", bus.prefix, "--exit-after-end", "1"]  # fmt: skip
    children.start_command(DASHBOARD, args)
    if progress:
        print(f"dashboard: http://{bind}/ (read-only; log {children.log_path(DASHBOARD)})",
              flush=True)  # fmt: skip


def _wait_serving(host: str, port: int, children: Children, timeout_s: float) -> None:
    """Until the dashboard accepts connections on ``host:port``.

    Raises
    ------
    BusError
        If it exits first (with its error) or time runs out.
    """
    give_up = time.monotonic() + timeout_s
    target = "127.0.0.1" if host == "0.0.0.0" else "::1" if host == "::" else host
    while True:
        if DASHBOARD in children.dead():
            raise BusError(f"the dashboard exited: {children.last_error(DASHBOARD)}; see "
                           f"{children.log_path(DASHBOARD)}")  # fmt: skip
        try:
            with socket.create_connection((target, port), timeout=0.5):
                return
        except OSError:
            if time.monotonic() > give_up:
                raise BusError(
                    f"the dashboard does not serve on {host}:{port} after "
                    f"{timeout_s:g} s; see {children.log_path(DASHBOARD)}"
                ) from None
            time.sleep(0.2)


def _wait_tokens(
    inbox: Inbox,
    bus: BusConfig,
    scenario: Scenario,
    need_coordinator: bool,
    children: Children,
    timeout_s: float,
) -> None:
    """Until every agent's token (and the coordinator's) is up.

    Raises
    ------
    BusError
        If a child exits first (naming it, its exit code and its error) or time runs out.
    """
    agents, coordinators = Presence(bus.keys, "agent"), Presence(bus.keys, "coordinator")
    wanted = [key_chunk(m) for m in scenario.meter_ids]
    give_up = time.monotonic() + timeout_s
    while agents.missing(wanted) or (need_coordinator and not coordinators.up):
        dead = children.dead()
        if dead:
            lines = [f"{name} (exit code {code}): {children.last_error(name)}"
                     for name, code in dead.items()]  # fmt: skip
            raise BusError("processes exited before the run started: " + "; ".join(lines)
                           + f"; see {children.logs}")  # fmt: skip
        if time.monotonic() > give_up:
            raise BusError(
                f"after {timeout_s:g} s still no liveliness token from agents "
                f"{agents.missing(wanted)}"
                + (" nor the coordinator" if need_coordinator and not coordinators.up else "")
            )
        item = inbox.get(0.2)
        if item is not None and item.channel == "alive":
            agents.update(item) or coordinators.update(item)


def _follow(
    bridge: subprocess.Popen[bytes],
    inbox: Inbox,
    codec: Codec,
    scenario: Scenario,
    children: Children,
    events: Sequence[ProcessEvent],
    progress: bool,
) -> None:
    """Until the bridge exits: progress from its state messages; fault events at their step."""
    from tqdm import tqdm

    control = scenario.control
    metered_burn_in = control.burn_in_steps - 1 if control.burn_in != "dark" else 0
    bar = tqdm(
        total=control.steps + metered_burn_in,  # a metered burn-in's steps come first
        desc=f"launch {scenario.name}",
        unit="step",
        disable=not progress,
    )
    try:
        while bridge.poll() is None:
            item = inbox.get(0.5)
            if item is None or item.channel != "state":
                continue
            try:
                state = codec.decode(item.payload, NetworkState)
            except ProtocolError:
                continue
            bar.update(1)
            for event in events:
                if event.k == state.k:
                    children.apply(event)
    finally:
        bar.close()


def _write_outputs(
    scenario: Scenario,
    config: LaunchConfig,
    out: Path,
    children: Children,
    started: float,
    startup_s: float,
    progress: bool,
    baseline_tts_veh_h: float | None,
    verdicts: dict[str, ModelVerdict],
) -> LaunchOutput:
    """Read the finished run back and write every result file (and the fault report)."""
    spec = config.controller
    run = assemble_run(scenario, config, out, children)
    result, distributed = run.result, run.distributed
    result.wall_s = time.perf_counter() - started
    distributed["wall_s"] = result.wall_s
    distributed["startup_s"] = startup_s
    save_run_trajectory(result, out, 0.0)
    summary = write_results(out, scenario, [spec.label], [result])
    (out / "distributed.json").write_text(json.dumps(distributed, indent=1, default=str))
    runs = {
        "scenario": scenario.name,
        "scenario_file": str(scenario.path),
        "control": dataclasses.asdict(scenario.control),
        "controllers": [spec.label],
        "models": {spec.label: str(spec.model_path)} if spec.is_mpc else {},
        "allow_rejected": config.allow_rejected,
        "model_validation": {label: v.to_dict() for label, v in verdicts.items()},
        "seeds": [config.seed],
        "mode": "distributed",
        "gui": {"delay_ms": config.gui_delay_ms} if config.gui else None,
        "wall_s": result.wall_s,
        "versions": software_versions(),
        "runs": [
            {
                "controller": spec.label,
                "seed": config.seed,
                "wall_s": result.wall_s,
                "teleports": int(sum(m.teleports for m in result.measurements)),
                "law_notes": [list(n) for n in result.notes],
            }
        ],
    }
    (out / "runs.json").write_text(json.dumps(runs, indent=2, default=str))
    if config.reports_faults:
        if baseline_tts_veh_h is None:
            baseline_tts_veh_h = run_episode(scenario, spec, config.seed).metrics.tts_veh_h
        report = write_fault_report(out, scenario, config, children.exit_codes(),
                                    children.events, result,
                                    baseline_tts_veh_h=baseline_tts_veh_h)  # fmt: skip
        distributed["fault_report"] = report
        if progress:
            print(format_fault_report(report))
    return LaunchOutput(out, result, summary, distributed)
