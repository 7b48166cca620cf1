"""The distributed system on separate hosts (Linux network namespaces) under real link faults.

Each process runs on its own host: a network namespace with one veth link to a switch (a Linux
bridge in a hub namespace), addresses on 10.77.0.0/24 only inside those namespaces. The Zenoh
router (``rampnet router``) runs on host ``router``, the bridge (the world) on ``bridge``, the
coordinator on ``coord`` and agent i on ``agent<i>``; every process is started with
``ip netns exec <namespace> python -m rampnet.cli <role> --config FILE`` as a client of the
router, multicast scouting off. The faults come from outside rampnet: a link cut and restore
(``ip link set … down`` / ``up``) and a bandwidth limit (``tc tbf``) on the coordinator's and on
one agent's link, delay, jitter and loss through a userspace TCP proxy (``tcp_proxy.py``, on the
router's host) between a host and the router, and the router killed and started again mid-run.
Needs root::

    python examples/hosts/run_hosts.py --scenario single --duration 2400 --burn-in 360 \\
        --out results/hosts

Written into ``--out``: one folder per case (the run's files as ``rampnet launch`` writes them
with a fault report: configs, logs, ``bridge/steps.jsonl``, ``coordinator/``, ``agents/``,
``fault_report.md``), ``hosts_matrix.csv`` / ``.md`` (per case: steps run, steps on local
fallback, misses (holds), plans discarded (stale when they reached the agent; ``late_plans``
those of them for the step just answered), data lost, TTS
against the fault-free run, and for a windowed fault the local steps of the faulted host during
the window and its plan steps after it), ``hosts_steps.csv`` (per case, step and meter: source
and latency), ``hosts_matrix.png`` and ``machine.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import secrets
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the harness's modules beside it
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # examples/fault_matrix.py

from fault_cases import Case, default_cases  # noqa: E402
from fault_matrix import default_model  # noqa: E402
from hosts_tables import CaseRun, load_case_run, markdown, plot, step_rows, summary_row  # noqa: E402
from netns import Hosts, can_make_namespaces, cleanup_stale  # noqa: E402

from rampnet.common.errors import BusError, ConfigError, SimulationError  # noqa: E402
from rampnet.common.scenario import Scenario  # noqa: E402
from rampnet.common.wire.bus import BRIDGE_GRACE_S, BusConfig  # noqa: E402
from rampnet.control.specs import MPC_KINDS, ControllerSpec  # noqa: E402
from rampnet.launch.child_configs import ChildFile, child_configs, write_child_configs  # noqa: E402
from rampnet.launch.children import Children  # noqa: E402
from rampnet.launch.config import LaunchConfig  # noqa: E402
from rampnet.launch.distributed_results import assemble_run  # noqa: E402
from rampnet.launch.fault_report import format_fault_report, write_fault_report  # noqa: E402
from rampnet.networks import load_scenario  # noqa: E402
from rampnet.sim.bridge import STEPS_FILE  # noqa: E402

PROXY = Path(__file__).resolve().parent / "tcp_proxy.py"
PORT, PROXY_PORT = 7447, 7448


def host_of(child: ChildFile, meters: tuple[str, ...]) -> str:
    """The host a child runs on: ``coord``, ``bridge`` or ``agent<i>`` (1-based, scenario
    order)."""
    if child.role == "coordinator":
        return "coord"
    if child.role == "bridge":
        return "bridge"
    return f"agent{meters.index(child.name.split(':', 1)[1]) + 1}"


def _read_new_steps(path: Path, offset: int) -> tuple[list[dict[str, Any]], int]:
    """Complete lines of the bridge's step file after byte ``offset``; the new offset."""
    if not path.is_file():
        return [], offset
    with path.open("rb") as fh:
        fh.seek(offset)
        chunk = fh.read()
    end = chunk.rfind(b"\n") + 1
    records = [json.loads(line) for line in chunk[:end].splitlines() if line.strip()]
    return records, offset + end


class _Router:
    """The router process on host ``router``, which the harness may kill and start again."""

    def __init__(self, hosts: Hosts, env: dict[str, str], log: Path) -> None:
        self.hosts, self.env, self.log = hosts, env, log
        self.endpoint = f"tcp/{hosts.address('router')}:{PORT}"
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self, wait_s: float = 0.0) -> None:
        """Start it; with ``wait_s``, wait up to that long until it listens.

        Raises
        ------
        BusError
            If it exits or does not listen within ``wait_s``.
        """
        lines = self.log.read_text().count("router: listening") if self.log.is_file() else 0
        with self.log.open("ab") as fh:
            self.proc = subprocess.Popen(
                [*self.hosts.exec_prefix("router"), sys.executable, "-m", "rampnet.cli", "router",
                 "--listen", self.endpoint, "--no-multicast"],
                stdout=fh, stderr=subprocess.STDOUT, env=self.env, start_new_session=True,
            )  # fmt: skip
        give_up = time.monotonic() + wait_s
        while wait_s > 0 and self.log.read_text().count("router: listening") == lines:
            if self.proc.poll() is not None or time.monotonic() > give_up:
                raise BusError(f"the router did not come up on {self.endpoint}; see {self.log}")
            time.sleep(0.1)

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.kill()


def _start_proxy(hosts: Hosts, case: Case, env: dict[str, str], out: Path) -> subprocess.Popen:
    router = hosts.address("router")
    with (out / "logs" / "proxy.log").open("ab") as fh:
        return subprocess.Popen(
            [*hosts.exec_prefix("router"), sys.executable, str(PROXY),
             "--listen", f"{router}:{PROXY_PORT}", "--target", f"{router}:{PORT}",
             "--delay", str(case.delay_s), "--jitter", str(case.jitter_s),
             "--loss", str(case.loss), "--stats", str(out / "proxy.json")],
            stdout=fh, stderr=subprocess.STDOUT, env=env, start_new_session=True,
        )  # fmt: skip


def _fault_actions(case: Case, hosts: Hosts, router: _Router) -> dict[int, list[Callable[[], str]]]:
    """Per step, what the harness does when the bridge records it (each returns a label)."""

    def act(fn: Callable[[], None], label: str) -> Callable[[], str]:
        def run() -> str:
            fn()
            return label

        return run

    host = case.host
    if case.kind == "cut":
        return {
            case.start: [act(lambda: hosts.cut(host), f"{host} link down")],
            case.end: [act(lambda: hosts.restore(host), f"{host} link up")],
        }
    if case.kind == "limit":
        limited = f"{host} link limited to {case.rate_kbit:g} kbit/s"
        return {
            case.start: [act(lambda: hosts.limit(host, case.rate_kbit), limited)],
            case.end: [act(lambda: hosts.unlimit(host), f"{host} limit off")],
        }

    def restart() -> None:
        router.kill()
        time.sleep(case.down_s)
        router.start()

    if case.kind == "router":
        return {case.start: [act(restart, f"router killed, started {case.down_s:g} s later")]}
    return {}


def run_case(
    scenario: Scenario,
    spec: ControllerSpec,
    case: Case,
    out: Path,
    *,
    seed: int = 1,
    pace_s: float = 1.0,
    bridge_grace_s: float = BRIDGE_GRACE_S,
    baseline_tts_veh_h: float | None = None,
    timeout_s: float = 900.0,
) -> CaseRun:
    """Run the distributed system on namespace hosts with one fault case.

    Parameters
    ----------
    scenario : Scenario
        With its window applied.
    spec : ControllerSpec
        An MPC (with its model file) or a network law: the coordinator runs.
    case : Case
    out : Path
        The case's results folder (created).
    seed : int
        SUMO seed.
    pace_s : float
        Least wall time per control step (s), so that wall-clock faults span steps.
    bridge_grace_s : float
        How long agents and coordinator wait, on the bus, for a bridge whose token is gone (s).
    baseline_tts_veh_h : float, optional
        TTS of the fault-free run for the report (None: this is the fault-free run, compared
        with itself).
    timeout_s : float
        Longest wall time for the run (s); then every process is stopped.

    Raises
    ------
    NamespaceError
        If the hosts cannot be made.
    """
    out.mkdir(parents=True, exist_ok=True)
    (out / "logs").mkdir(exist_ok=True)
    meters = scenario.meter_ids
    names = ["router", "bridge", "coord", *(f"agent{i + 1}" for i in range(len(meters)))]
    config = LaunchConfig(spec, seed=seed, pace_s=pace_s, fault_report=True,
                          bridge_grace_s=bridge_grace_s)  # fmt: skip
    key = secrets.token_bytes(32)
    env = {**os.environ, "RAMPNET_KEY": key.hex(), "PYTHONUNBUFFERED": "1"}
    started = time.perf_counter()
    events: list[dict[str, Any]] = []
    steps: list[dict[str, Any]] = []
    proxy_stats = None
    with Hosts(names) as hosts:
        router = _Router(hosts, env, out / "logs" / "router.log")
        bus = BusConfig(mode="client", connect=(router.endpoint,), multicast_scouting=False)
        configs = child_configs(scenario, config, out, bus)
        if case.kind == "proxy":
            proxied = dataclasses.replace(
                bus, connect=(f"tcp/{hosts.address('router')}:{PROXY_PORT}",)
            )
            if case.host == "coord" and configs.coordinator is not None:
                configs = dataclasses.replace(
                    configs, coordinator=dataclasses.replace(configs.coordinator, bus=proxied)
                )
            else:
                meter = meters[int(case.host.removeprefix("agent")) - 1]
                agents = dict(configs.agents)
                agents[meter] = dataclasses.replace(agents[meter], bus=proxied)
                configs = dataclasses.replace(configs, agents=agents)
        files = write_child_configs(out / "config", configs)
        children = Children(out / "logs", env, wrap=lambda c: hosts.exec_prefix(host_of(c, meters)))
        proxy = None
        try:
            router.start(wait_s=60.0)
            if case.kind == "proxy":
                proxy = _start_proxy(hosts, case, env, out)
            for child in files:
                children.start(child)
            bridge = children.procs["bridge"]
            actions = _fault_actions(case, hosts, router)
            offset, give_up = 0, time.monotonic() + timeout_s
            while True:
                done = bridge.poll() is not None
                new, offset = _read_new_steps(out / "bridge" / STEPS_FILE, offset)
                for record in new:
                    steps.append(record)
                    k = record.get("k")
                    for action in actions.pop(k, []) if k is not None else []:
                        label = action()
                        events.append({"k": k, "event": label, "wall_s":
                                       round(time.perf_counter() - started, 2)})  # fmt: skip
                if done:
                    break
                if time.monotonic() > give_up:
                    events.append({"k": None, "event": f"timeout after {timeout_s:g} s"})
                    break
                time.sleep(0.1)
            for action_list in actions.values():  # a run that ended before a restore
                for action in action_list:
                    events.append({"k": None, "event": action() + " (after the run)"})
            children.stop(grace_s=15.0)
        finally:
            children.stop(grace_s=0.0)
            router.stop()
            if proxy is not None:
                proxy.send_signal(signal.SIGTERM)
                try:
                    proxy.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proxy.kill()
    wall_s = time.perf_counter() - started
    if (out / "proxy.json").is_file():
        proxy_stats = json.loads((out / "proxy.json").read_text())
    try:
        result = assemble_run(scenario, config, out, children).result
    except (SimulationError, OSError, KeyError, json.JSONDecodeError):
        result = None
    baseline = baseline_tts_veh_h
    if baseline is None and result is not None:
        baseline = result.metrics.tts_veh_h
    report = write_fault_report(out, scenario, config, children.exit_codes(), children.events,
                                result, baseline_tts_veh_h=baseline)  # fmt: skip
    report["faults"] = [case.describe()]
    report["events"] = events
    (out / "fault_report.json").write_text(json.dumps(report, indent=1, default=str))
    (out / "fault_report.md").write_text(format_fault_report(report) + "\n")
    (out / "case.json").write_text(json.dumps({**dataclasses.asdict(case), "wall_s": wall_s}))
    return CaseRun(case, report, [s for s in steps if s.get("k") is not None], events, wall_s,
                   proxy_stats)  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="single")
    parser.add_argument("--controller", default="dmd-mpc",
                        help="an MPC (model file, or shipped) or a network law: the coordinator "
                        "runs")  # fmt: skip
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--duration", type=float, help="analysis window (s)")
    parser.add_argument("--burn-in", type=float, help="burn-in (s)")
    parser.add_argument("--pace", type=float, default=2.0, help="least wall s per step")
    parser.add_argument("--bridge-grace", type=float, default=BRIDGE_GRACE_S,
                        help="agents' and coordinator's wait for a gone bridge (s)")  # fmt: skip
    parser.add_argument("--cases", help="comma-separated case names (default: all)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--tabulate-only", action="store_true",
                        help="run nothing: tabulate and plot the cases in --out")  # fmt: skip
    args = parser.parse_args(argv)

    def stop(signum: int, frame: object) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, stop)  # so the hosts are torn down on a supervisor's stop too
    ok, why = can_make_namespaces()
    if not ok and not args.tabulate_only:
        print(f"run_hosts: {why}", file=sys.stderr)
        return 3
    removed = cleanup_stale()
    if removed:
        print(f"removed stale namespaces: {', '.join(removed)}")
    scenario = load_scenario(args.scenario)
    changes = {k: v for k, v in (("duration_s", args.duration), ("burn_in_s", args.burn_in)) if v}
    scenario = scenario.with_control(**changes) if changes else scenario
    spec = ControllerSpec.parse(args.controller)
    if spec.is_mpc and spec.model_path is None:
        model = default_model(scenario.name, MPC_KINDS[spec.law])
        if model is None:
            parser.error(f"{args.controller} needs a model file for {scenario.name}")
        spec = dataclasses.replace(spec, model_path=model)
    if not spec.uses_coordinator:
        parser.error(f"--controller {args.controller!r} runs no coordinator; give an MPC or a "
                     f"network law")  # fmt: skip
    try:
        cases = default_cases(scenario.control.steps)
    except ConfigError as exc:
        parser.error(str(exc))
    if args.cases:
        wanted = [c.strip() for c in args.cases.split(",")]
        unknown = [w for w in wanted if w not in {c.name for c in cases} | {c.slug for c in cases}]
        if unknown:
            parser.error(f"unknown cases {unknown}; cases: {[c.slug for c in cases]}")
        cases = [c for c in cases if c.name in wanted or c.slug in wanted]
        if cases[0].kind != "none":
            cases.insert(0, default_cases(scenario.control.steps)[0])  # the baseline
    started = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    runs: list[CaseRun] = []
    baseline: float | None = None
    load = [os.getloadavg()[0]]
    for case in tqdm(cases, desc="host fault cases", unit="case", disable=args.tabulate_only):
        if args.tabulate_only:
            if (args.out / case.slug / "case.json").is_file():
                runs.append(load_case_run(case, args.out / case.slug))
            continue
        run = run_case(scenario, spec, case, args.out / case.slug, seed=args.seed,
                       pace_s=args.pace, bridge_grace_s=args.bridge_grace,
                       baseline_tts_veh_h=baseline)  # fmt: skip
        load.append(os.getloadavg()[0])
        if case.kind == "none":
            baseline = run.report["tts_veh_h"]
        runs.append(run)
        tqdm.write(f"{case.name}: {run.report['steps_run']}/{run.report['steps_planned']} steps, "
                   f"{run.wall_s:.0f} s")  # fmt: skip
    meters = scenario.meter_ids
    table = pd.DataFrame([summary_row(r, meters) for r in runs])
    table.to_csv(args.out / "hosts_matrix.csv", index=False)
    pd.DataFrame([row for r in runs for row in step_rows(r, meters)]).to_csv(
        args.out / "hosts_steps.csv", index=False
    )
    (args.out / "hosts_matrix.md").write_text(markdown(table))
    plot(runs, meters, args.out / "hosts_matrix.png")
    if args.tabulate_only:
        print(markdown(table))
        return 0
    machine = {"platform": platform.platform(), "python": platform.python_version(),
               "cpus": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M"),
               "command": " ".join(sys.argv), "controller": spec.label,
               "model": str(spec.model_path), "scenario": scenario.name,
               "steps": scenario.control.steps, "pace_s": args.pace,
               "load_1min": {"start": load[0], "max": max(load), "end": load[-1]},
               "proxy": {r.case.name: r.proxy for r in runs if r.proxy is not None},
               "events": {r.case.name: r.events for r in runs},
               "wall_s": round(time.perf_counter() - started, 1)}  # fmt: skip
    (args.out / "machine.json").write_text(json.dumps(machine, indent=1) + "\n")
    print(markdown(table))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
