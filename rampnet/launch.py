"""``rampnet launch``: the distributed system on one machine (or several), from one command.

The launcher hosts the bus (a Zenoh session in router mode on a free loopback port, or on
``--listen``), starts the coordinator (for an MPC controller) and one agent process per meter,
waits for all their liveliness tokens, then starts the bridge, which runs the world. When the
bridge ends the run, every child exits; on an error or Ctrl-C the launcher terminates them (then
kills what is left), so no process outlives it. It writes the same result files as
``rampnet compare``, plus ``distributed.json`` (misses, latencies, deadline share, per-process
figures) and the children's logs under ``logs/``.

Every message is signed with a fresh deployment key for the run (or the one in ``--key-file``),
handed to the children in ``$RAMPNET_KEY``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import secrets
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.law_spec import meter_target
from common.errors import BusError, ProtocolError, SimulationError
from common.scenario import Scenario
from common.wire.bus import BusConfig, Inbox, Presence, free_tcp_endpoint
from common.wire.protocol import Codec, NetworkState, key_chunk, load_key
from rampnet.compare import save_run_trajectory, write_results
from rampnet.controllers import ControllerSpec
from rampnet.fault_plan import FaultPlan, ProcessEvent
from rampnet.fault_report import format_fault_report, write_fault_report
from rampnet.launch_config import LaunchConfig
from rampnet.runner import EpisodeResult
from sim.bridge import STEPS_FILE, read_steps

__all__ = ["LaunchOutput", "launch"]


@dataclass
class LaunchOutput:
    """A finished distributed run."""

    out: Path
    result: EpisodeResult
    summary: Any
    distributed: dict[str, Any] = field(default_factory=dict)


class _Children:
    """The launched processes, their logs, and a clean stop for all of them."""

    def __init__(self, logs: Path, env: dict[str, str]) -> None:
        self.logs = logs
        self.env = env
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.args: dict[str, list[str]] = {}
        self.events: list[dict[str, object]] = []
        logs.mkdir(parents=True, exist_ok=True)

    def apply(self, event: ProcessEvent) -> None:
        """Kill (SIGKILL) or restart (same command line) a child."""
        proc = self.procs.get(event.target)
        if event.action == "kill" and proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        elif event.action == "restart" and (proc is None or proc.poll() is not None):
            self.start(event.target, self.args[event.target])
        self.events.append({"event": str(event), "wall_unix_s": time.time()})

    def start(self, name: str, args: Sequence[str]) -> subprocess.Popen[bytes]:
        log = (self.logs / f"{name.replace(':', '_').replace(' ', '_')}.log").open("ab")
        proc = subprocess.Popen(
            [sys.executable, "-m", "rampnet.cli", *args],
            stdout=log,
            stderr=subprocess.STDOUT,
            env=self.env,
            start_new_session=True,  # Ctrl-C reaches the launcher only; it stops the children
        )
        log.close()
        self.procs[name] = proc
        self.args[name] = list(args)
        return proc

    def exit_codes(self) -> dict[str, int | None]:
        return {n: p.poll() for n, p in self.procs.items()}

    def dead(self) -> dict[str, int]:
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def stop(self, grace_s: float = 10.0) -> None:
        """Wait up to ``grace_s`` for every child, then SIGTERM, then SIGKILL."""
        end = time.monotonic() + grace_s
        for sig in (None, signal.SIGTERM, signal.SIGKILL):
            alive = [p for p in self.procs.values() if p.poll() is None]
            if not alive:
                return
            for p in alive:
                if sig is not None:
                    p.send_signal(sig)
            for p in alive:
                try:
                    p.wait(timeout=max(0.1, end - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
            end = time.monotonic() + 5.0


def _scenario_args(scenario: Scenario) -> list[str]:
    control = scenario.control
    return [
        "--scenario",
        str(scenario.path),
        "--duration",
        repr(control.duration_s),
        "--burn-in",
        repr(control.burn_in_s),
    ]


def _fault_args(config: LaunchConfig, role: str) -> list[str]:
    return [a for r, spec in config.faults.bus if r == role for a in ("--inject", str(spec))]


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
    BusError
        If a process does not show up in time or the bridge fails (after a planned
        ``kill-bridge`` too: the fault report is written first).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    key = load_key(config.key_file) if config.key_file is not None else secrets.token_bytes(32)
    env = {**os.environ, "RAMPNET_KEY": key.hex(), "PYTHONUNBUFFERED": "1"}
    listen = config.listen or (free_tcp_endpoint(),)
    child_endpoint = listen[0].replace("0.0.0.0", "127.0.0.1").replace("[::]", "[::1]")
    host_bus = BusConfig(
        mode="router",
        listen=listen,
        connect=config.connect,
        multicast_scouting=False,
        prefix=config.prefix,
    )
    child_bus = BusConfig(
        mode="client", connect=(child_endpoint,), multicast_scouting=False, prefix=config.prefix
    )
    keys = host_bus.keys
    spec = config.controller
    scenario_args = _scenario_args(scenario)
    children = _Children(out / "logs", env)
    coordinator_cmd: list[str] = []
    if spec.is_mpc:
        coordinator_cmd = [
            "coordinator",
            *scenario_args,
            *child_bus.cli_args(),
            "--kind",
            "sindyc" if spec.law == "sindyc-mpc" else "dmdc",
            "--state",
            str(out / "coordinator"),
            *(["--model", str(spec.model_path)] if spec.model_path else []),
            *(["--learn-online"] if config.learn_online else []),
            "--min-steps",
            str(config.min_steps),
            "--refit-every",
            str(config.refit_every),
            "--bridge-grace",
            repr(config.bridge_grace_s),
            *_slow_args(config.faults),
            *_fault_args(config, "coordinator"),
        ]
    law = spec.local_law.label
    targets = spec.station_targets(scenario)
    inbox = Inbox()
    codec = Codec(key)
    agents = Presence(keys, "agent")
    coordinators = Presence(keys, "coordinator")
    try:
        with host_bus.open() as session:
            subs = [
                session.liveliness().declare_subscriber(
                    keys.all_alive(), inbox.liveliness_callback(), history=True
                ),
                session.declare_subscriber(keys.state, inbox.callback("state")),
            ]
            token = session.liveliness().declare_token(keys.alive("launcher", "main"))
            if coordinator_cmd:
                children.start("coordinator", coordinator_cmd)
            for meter in scenario.meter_ids:
                children.start(
                    f"agent:{meter}",
                    [
                        "agent",
                        *scenario_args,
                        *child_bus.cli_args(),
                        "--meter",
                        meter,
                        "--law",
                        law,
                        "--plan-timeout",
                        repr(config.plan_timeout_s),
                        "--stats",
                        str(out / "agents" / f"{key_chunk(meter)}.json"),
                        "--bridge-grace",
                        repr(config.bridge_grace_s),
                        *_target_args(scenario, meter, targets),
                        *([] if spec.is_mpc else ["--no-plans"]),
                        *_fault_args(config, "agent"),
                    ],
                )
            wanted = [key_chunk(m) for m in scenario.meter_ids]
            _wait_tokens(
                inbox,
                agents,
                coordinators,
                wanted,
                bool(coordinator_cmd),
                children,
                config.start_timeout_s,
            )
            ready_s = time.perf_counter() - started
            bridge = children.start(
                "bridge",
                [
                    "bridge",
                    *scenario_args,
                    *child_bus.cli_args(),
                    "--seed",
                    str(config.seed),
                    "--out",
                    str(out / "bridge"),
                    "--deadline",
                    repr(config.deadline_s),
                    "--pace",
                    repr(config.pace_s),
                    *(["--expect-coordinator"] if coordinator_cmd else []),
                    *_fault_args(config, "bridge"),
                ],
            )
            _follow(bridge, inbox, codec, scenario, children, config.faults.events, progress)
            children.stop()
            token.undeclare()
            for sub in subs:
                sub.undeclare()
    except BaseException:
        children.stop(grace_s=0.0)
        raise
    if bridge.returncode != 0:
        if config.reports_faults:
            report = write_fault_report(out, scenario, config, children.exit_codes(),
                                        children.events, None)  # fmt: skip
            print(format_fault_report(report))
        raise BusError(
            f"the bridge exited with code {bridge.returncode}; see {out / 'logs' / 'bridge.log'}"
        )
    result, distributed = _assemble(scenario, spec, config, out, children)
    result.wall_s = time.perf_counter() - started
    distributed["wall_s"] = result.wall_s
    distributed["startup_s"] = ready_s
    save_run_trajectory(result, out, 0.0)
    summary = write_results(out, scenario, [spec.label], [result])
    (out / "distributed.json").write_text(json.dumps(distributed, indent=1, default=str))
    runs = {
        "scenario": scenario.name,
        "scenario_file": str(scenario.path),
        "control": dataclasses.asdict(scenario.control),
        "controllers": [spec.label],
        "models": {spec.label: str(spec.model_path)} if spec.is_mpc else {},
        "seeds": [config.seed],
        "mode": "distributed",
        "wall_s": result.wall_s,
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
        report = write_fault_report(out, scenario, config, children.exit_codes(),
                                    children.events, result,
                                    baseline_tts_veh_h=baseline_tts_veh_h)  # fmt: skip
        distributed["fault_report"] = report
        if progress:
            print(format_fault_report(report))
    return LaunchOutput(out, result, summary, distributed)


def _wait_tokens(
    inbox: Inbox,
    agents: Presence,
    coordinators: Presence,
    wanted: list[str],
    need_coordinator: bool,
    children: _Children,
    timeout_s: float,
) -> None:
    give_up = time.monotonic() + timeout_s
    while agents.missing(wanted) or (need_coordinator and not coordinators.up):
        dead = children.dead()
        if dead:
            raise BusError(f"processes exited before the run started: {dead}; see {children.logs}")
        if time.monotonic() > give_up:
            raise BusError(
                f"after {timeout_s:g} s still no liveliness token from agents "
                f"{agents.missing(wanted)}"
                + (" nor the coordinator" if need_coordinator and not coordinators.up else "")
            )
        item = inbox.get(0.2)
        if item is not None and item.channel == "alive":
            agents.update(item) or coordinators.update(item)


def _target_args(scenario: Scenario, meter: str, targets: np.ndarray | None) -> list[str]:
    target = meter_target(scenario, scenario.meter_ids.index(meter), targets)
    return [] if target is None else ["--target", repr(target)]


def _slow_args(faults: FaultPlan) -> list[str]:
    if not faults.slow_s:
        return []
    steps = faults.slow_steps
    return ["--solve-delay", repr(faults.slow_s), "--slow-steps", f"{steps[0]}-{steps[-1]}"]


def _follow(
    bridge: subprocess.Popen[bytes],
    inbox: Inbox,
    codec: Codec,
    scenario: Scenario,
    children: _Children,
    events: Sequence[ProcessEvent],
    progress: bool,
) -> None:
    """Until the bridge exits: progress from its state messages; fault events at their step."""
    from tqdm import tqdm

    bar = tqdm(
        total=scenario.control.steps,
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


def _solver_rows(path: Path) -> dict[int, dict[str, object]]:
    import csv

    if not path.is_file():
        return {}
    rows = {}
    with path.open(newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            info: dict[str, object] = {"status": row["status"], "phase": row["phase"]}
            for name in ("solve_time_s", "objective"):
                if row.get(name):
                    info[name] = float(row[name])
            if row.get("iterations"):
                info["iterations"] = int(float(row["iterations"]))
            rows[int(row["k"])] = info  # a restarted coordinator's later row wins
    return rows


def _assemble(
    scenario: Scenario,
    spec: ControllerSpec,
    config: LaunchConfig,
    out: Path,
    children: _Children,
) -> tuple[EpisodeResult, dict[str, Any]]:
    records = read_steps(out / "bridge" / STEPS_FILE)
    if not records or records[0]["k"] is not None:
        raise SimulationError(f"{out / 'bridge' / STEPS_FILE} has no initial measurement")
    steps = records[1:]
    window = sum(r["measurement"].k >= 0 for r in steps)  # a "law" burn-in has steps k < 0
    if window != scenario.control.steps:
        raise SimulationError(
            f"the bridge recorded {window} of {scenario.control.steps} "
            f"analysis steps; see {out / 'logs' / 'bridge.log'}"
        )
    solver = _solver_rows(out / "coordinator" / "solve_log.csv")
    result = EpisodeResult(
        controller=spec.label,
        seed=config.seed,
        scenario=scenario,
        measurements=[r["measurement"] for r in records],
        notes=[(j, meter, note) for j, r in enumerate(steps) for meter, note in r["notes"]],
        sources=[tuple(r["sources"]) for r in steps],
        solver=[solver.get(r["k"], {}) for r in steps],
    )
    sources = np.array([r["sources"] for r in steps])
    latency = np.array(
        [[np.nan if v is None else v for v in r["latency_s"]] for r in steps], dtype=float
    )
    answered = latency[np.isfinite(latency)]
    agents_stats = {
        p.stem: json.loads(p.read_text()) for p in sorted((out / "agents").glob("*.json"))
    }
    bridge_info = json.loads((out / "bridge" / "bridge.json").read_text())
    rss = [a["max_rss_mib"] for a in agents_stats.values()]
    distributed = {
        "controller": spec.label,
        "seed": config.seed,
        "plan_timeout_s": config.plan_timeout_s,
        "deadline_s": config.deadline_s,
        "faults": config.faults.describe(),
        "steps": len(steps),
        "sources": {s: int((sources == s).sum()) for s in ("mpc", "local", "hold")},
        "sources_per_meter": {
            m: {s: int((sources[:, i] == s).sum()) for s in ("mpc", "local", "hold")}
            for i, m in enumerate(scenario.meter_ids)
        },
        "plan_share": float((sources == "mpc").mean()) if spec.is_mpc else None,
        "latency_s": {
            "p50": float(np.percentile(answered, 50)) if answered.size else None,
            "p99": float(np.percentile(answered, 99)) if answered.size else None,
            "max": float(answered.max()) if answered.size else None,
        },
        "misses": bridge_info.get("misses", {}),
        "rejected_by_bridge": bridge_info.get("rejected", {}),
        "rejected_by_agents": {m: a["rejected"] for m, a in agents_stats.items() if a["rejected"]},
        "agent_max_rss_mib": {
            "mean": float(np.mean(rss)) if rss else None,
            "max": float(np.max(rss)) if rss else None,
        },
        "exit_codes": children.exit_codes(),
        "events": children.events,
        "agents": agents_stats,
    }
    return result, distributed
