"""Benchmark: ``rampnet launch`` with many agents, one process per agent and in agent hosts
(issue 29, "Many agents").

For each ``--agents-per-process`` value of ``--modes`` (default ``1,50``: 200 agent processes,
then 4 hosts of 50), one after the other, the same ``rampnet launch`` (scenario, controller, seed,
window) runs while this script watches it from outside:

* start-up: launch start → every agent's token up (the launcher's ``startup_s``), → the world's
  initial measurement (the first line of the bridge's ``steps.jsonl``), → the first control step
  recorded (its second line);
* plan latency: the bridge's measurement published → applied rate received, p50 / p99 / max over
  every step and meter (``distributed.json``), and the misses (steps a meter held its rate because
  its agent did not answer by the deadline: ``misses``, source ``hold``);
* memory: each agent process's or host's peak RSS (``/proc/<pid>/status`` VmHWM, from the
  agents' and hosts' stats files), per agent (a host's divided by its agents) and the sum over
  the agent-side processes; sampled every ``--every`` s from outside, the resident memory of the
  whole process tree (RSS counts shared pages once per process) and the machine's used memory
  over its value before the run (each page once: what the run costs the machine, give or take
  what other work on the machine does meanwhile), and every ``--pss-every`` s the agent-side
  processes' proportional set size (PSS: shared pages split between their users);
* wall time, and the load average before, during (max) and after.

With a local law as controller no plan is made; the default, ``metaline``, is the coordinator's
network law: it plans every meter each step without a model file (``sindyc-mpc`` and
``dmd-mpc`` need one, and none is shipped for ``corridor:200``), so the agents wait for plans and
the plan path is what is measured. A run that takes more than ``--max-gib`` of the machine's
memory (its used memory over its value before the run) is stopped (SIGTERM to the launcher,
which stops its children) and recorded as stopped.

Written into ``--out``: ``many_agents.csv`` (one row per run), ``many_agents.json`` (the rows,
the commands, the memory samples' summary, the machine), ``many_agents.md`` (the table) and per
run ``N<n>_distributed.json``, ``N<n>_hosts.json`` and the launch's output ``N<n>_launch.log``;
the runs' own folders go under ``--work`` (large: SUMO outputs, 200 logs). The scenario's
network is built (on first use) before the first run, so no start-up figure includes it.

Usage::

    python benchmarks/many_agents.py --out benchmarks/results/many_agents
    python benchmarks/many_agents.py --scenario corridor:20 --modes 1,5 --duration 1200 \\
        --out results/many_agents_small
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import psutil

sys.path.insert(0, str(Path(__file__).resolve().parent))

from soak_sampler import BridgeProgress, process_tree_memory  # noqa: E402

MIB = 2**20


@dataclass
class Watch:
    """What the sampler saw of one run (times from the launch's start, s; memory in MiB)."""

    t_world_s: float | None = None
    t_first_step_s: float | None = None
    tree_rss_peak_mib: float = 0.0
    agents_rss_peak_mib: float = 0.0
    agents_pss_peak_mib: float = 0.0
    used_peak_mib: float = 0.0
    load_max: float = 0.0
    processes_peak: int = 0
    samples: int = 0
    stopped: str = ""
    series: list[dict[str, float]] = field(default_factory=list)


def machine_info() -> dict[str, str]:
    """Platform, CPU model and count, memory, Python, Zenoh, and the load at the start."""
    from importlib.metadata import version

    cpu = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            cpu = next((ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")),
                       cpu)  # fmt: skip
    except OSError:
        pass
    vm = psutil.virtual_memory()
    return {
        "platform": platform.platform(),
        "cpu": cpu,
        "cpus": str(os.cpu_count()),
        "memory_gib": f"{vm.total / 2**30:.1f}",
        "available_gib_at_start": f"{vm.available / 2**30:.1f}",
        "python": platform.python_version(),
        "eclipse-zenoh": version("eclipse-zenoh"),
        "eclipse-sumo": version("eclipse-sumo"),
        "load_1min_at_start": f"{os.getloadavg()[0]:.2f}",
    }


def _used_mib() -> float:
    vm = psutil.virtual_memory()
    return (vm.total - vm.available) / MIB


def _pss_mib(pids: list[int]) -> float:
    """Proportional set size of ``pids`` together (MiB; a process gone counts 0)."""
    total = 0.0
    for pid in pids:
        try:
            total += psutil.Process(pid).memory_full_info().pss / MIB
        except (psutil.Error, AttributeError):
            continue
    return total


def watch(launch: subprocess.Popen[bytes], run_dir: Path, t0: float, every_s: float,
          max_mib: float, seen: Watch, pss_every_s: float = 10.0) -> None:  # fmt: skip
    """Sample the launch's process tree until it ends; stop it when the machine's used memory
    has grown by more than ``max_mib`` (MiB) since the start."""
    progress = BridgeProgress(run_dir / "bridge" / "steps.jsonl")
    roles: dict[int, str] = {}
    base = _used_mib()
    next_pss = 0.0
    while launch.poll() is None:
        now = time.perf_counter() - t0
        progress.poll()
        if seen.t_world_s is None and progress.records >= 1:
            seen.t_world_s = now
        if seen.t_first_step_s is None and progress.records >= 2:
            seen.t_first_step_s = now
        procs = process_tree_memory(launch.pid, roles)
        tree = sum(p.rss_mib for p in procs)
        agents = sum(p.rss_mib for p in procs if p.role.startswith("agent"))
        used = _used_mib() - base
        load = os.getloadavg()[0]
        pss = None
        if now >= next_pss:
            pss = _pss_mib([p.pid for p in procs if p.role.startswith("agent")])
            seen.agents_pss_peak_mib = max(seen.agents_pss_peak_mib, pss)
            next_pss = now + pss_every_s
        seen.tree_rss_peak_mib = max(seen.tree_rss_peak_mib, tree)
        seen.agents_rss_peak_mib = max(seen.agents_rss_peak_mib, agents)
        seen.used_peak_mib = max(seen.used_peak_mib, used)
        seen.load_max = max(seen.load_max, load)
        seen.processes_peak = max(seen.processes_peak, len(procs))
        seen.samples += 1
        seen.series.append({"t_s": round(now, 2), "tree_rss_mib": round(tree, 1),
                            "agents_rss_mib": round(agents, 1), "used_mib": round(used, 1),
                            "agents_pss_mib": -1.0 if pss is None else round(pss, 1),
                            "processes": len(procs), "records": progress.records,
                            "load_1min": load})  # fmt: skip
        if used > max_mib and not seen.stopped:
            seen.stopped = (f"stopped at {now:.0f} s: the machine's used memory grew by "
                            f"{used:.0f} MiB, past {max_mib:.0f} MiB")  # fmt: skip
            launch.send_signal(signal.SIGTERM)
        time.sleep(every_s)


def mean(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


def _percentile_ms(value: float | None) -> float | None:
    return None if value is None else 1000.0 * value


def run_figures(run_dir: Path) -> dict[str, Any]:
    """The figures a finished run left in ``run_dir`` (its ``distributed.json``, the agents' and
    hosts' stats files): latency (ms), misses, memory (MiB), start-up and wall time (s)."""
    dist = json.loads((run_dir / "distributed.json").read_text())
    agents = [json.loads(p.read_text()) for p in sorted((run_dir / "agents").glob("*.json"))]
    hosts = [json.loads(p.read_text()) for p in sorted((run_dir / "hosts").glob("*.json"))]
    bridge = json.loads((run_dir / "bridge" / "bridge.json").read_text())
    per_agent = [float(a["max_rss_mib"]) for a in agents]
    # a host's figures, else each agent process's
    per_process = [float(h["max_rss_mib"]) for h in hosts] if hosts else per_agent
    cpu_s = [float(x["cpu_s"]) for x in (hosts or agents)]
    lat = dist["latency_s"]
    misses = dist.get("misses", {})
    return {
        "steps": dist["steps"],
        "agents": len(agents),
        "agent_processes": len(per_process),
        "startup_tokens_s": dist.get("startup_s"),
        "latency_p50_ms": _percentile_ms(lat["p50"]),
        "latency_p99_ms": _percentile_ms(lat["p99"]),
        "latency_max_ms": _percentile_ms(lat["max"]),
        "misses": int(sum(misses.values())),
        "meters_missed": len([m for m, n in misses.items() if n]),
        "hold_steps": int(dist["sources"].get("hold", 0)),
        "local_steps": int(dist["sources"].get("local", 0)),
        "plan_share": dist.get("plan_share"),
        "rss_per_agent_mean_mib": mean(per_agent),
        "rss_per_agent_max_mib": max(per_agent) if per_agent else None,
        "rss_per_process_mean_mib": mean(per_process),
        "rss_per_process_max_mib": max(per_process) if per_process else None,
        "rss_agent_processes_total_mib": sum(per_process),
        "agent_cpu_s_total": sum(cpu_s),
        "launch_wall_s": dist.get("wall_s"),
        "bridge_wall_s": bridge.get("wall_s"),
        "failed_agents": sorted({m for h in hosts for m in h.get("failed", [])}),
        "exit_codes_nonzero": {n: c for n, c in dist.get("exit_codes", {}).items() if c},
    }


#: Steps left out of the steady-state latency: the first plans meet processes still starting up.
WARM_STEPS = 2


def step_latencies(run_dir: Path) -> list[dict[str, Any]]:
    """Per control step, the plan latency over the meters that answered (ms: p50, p99, max, min)
    and the misses, from the bridge's ``steps.jsonl``."""
    rows = []
    with (run_dir / "bridge" / "steps.jsonl").open() as fh:
        for line in fh:
            step = json.loads(line)
            if step.get("k") is None or "latency_s" not in step:
                continue
            lat = [1e3 * x for x in step["latency_s"] if x is not None]
            rows.append({"k": step["k"], "answered": len(lat),
                         "missed": len(step["latency_s"]) - len(lat),
                         "p50_ms": _pct(lat, 50), "p99_ms": _pct(lat, 99),
                         "max_ms": max(lat, default=None), "min_ms": min(lat, default=None),
                         "values_ms": lat})  # fmt: skip
    return rows


def _pct(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def write_step_latencies(rows: list[dict[str, Any]], path: Path) -> None:
    """``N<n>_latency_steps.csv``: one row per step and meter answer (k, latency ms)."""
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["k", "latency_ms"])
        for r in rows:
            writer.writerows([r["k"], f"{v:.3f}"] for v in r["values_ms"])


def steady_latency(path: Path) -> dict[str, float | None]:
    """p50 / p99 / max of the latencies of ``N<n>_latency_steps.csv`` from step ``WARM_STEPS``
    on (ms): the plan path once every process is up."""
    with path.open() as fh:
        values = [float(r["latency_ms"]) for r in csv.DictReader(fh)
                  if int(r["k"]) >= WARM_STEPS]  # fmt: skip
    return {"latency_steady_p50_ms": _pct(values, 50), "latency_steady_p99_ms": _pct(values, 99),
            "latency_steady_max_ms": max(values, default=None)}  # fmt: skip


def one_run(args: argparse.Namespace, n: int) -> tuple[dict[str, Any], list[str]]:
    """One ``rampnet launch`` with ``--agents-per-process n``, watched; its row and command."""
    run_dir = args.work / f"N{n}"
    if run_dir.exists():
        shutil.rmtree(run_dir)
    cmd = [sys.executable, "-m", "rampnet.cli", "launch", "--scenario", args.scenario,
           "--controller", args.controller, "--seed", str(args.seed),
           "--duration", repr(args.duration), "--burn-in", repr(args.burn_in),
           "--agents-per-process", str(n), "--start-timeout", repr(args.start_timeout),
           "--out", str(run_dir), "--no-progress", *args.launch_arg]  # fmt: skip
    seen = Watch()
    load_before = os.getloadavg()[0]
    available = psutil.virtual_memory().available / MIB
    print(f"N={n}: {' '.join(cmd)} (available {available / 1024:.1f} GiB, load "
          f"{load_before:.2f})", flush=True)  # fmt: skip
    log_path = args.out / f"N{n}_launch.log"
    t0 = time.perf_counter()
    with log_path.open("w") as log:
        launch = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
        sampler = threading.Thread(target=watch, args=(launch, run_dir, t0, args.every,
                                                       args.max_gib * 1024, seen,
                                                       args.pss_every))  # fmt: skip
        sampler.start()
        code = launch.wait()
        sampler.join()
    wall = time.perf_counter() - t0
    row: dict[str, Any] = {
        "agents_per_process": n,
        "exit_code": code,
        "stopped": seen.stopped,
        "wall_s": wall,
        "t_world_s": seen.t_world_s,
        "t_first_step_s": seen.t_first_step_s,
        "tree_rss_peak_mib": seen.tree_rss_peak_mib,
        "agents_rss_peak_sampled_mib": seen.agents_rss_peak_mib,
        "agents_pss_peak_sampled_mib": seen.agents_pss_peak_mib,
        "machine_used_peak_mib": seen.used_peak_mib,
        "processes_peak": seen.processes_peak,
        "load_before": load_before,
        "load_max": seen.load_max,
        "load_after": os.getloadavg()[0],
    }
    if code == 0 and (run_dir / "distributed.json").is_file():
        row.update(run_figures(run_dir))
        shutil.copy(run_dir / "distributed.json", args.out / f"N{n}_distributed.json")
        steps_csv = args.out / f"N{n}_latency_steps.csv"
        write_step_latencies(step_latencies(run_dir), steps_csv)
        row.update(steady_latency(steps_csv))
        hosts = {p.stem: json.loads(p.read_text()) for p in (run_dir / "hosts").glob("*.json")}
        if hosts:
            (args.out / f"N{n}_hosts.json").write_text(json.dumps(hosts, indent=1))
    samples = args.out / f"N{n}_samples.csv"
    if seen.series:
        with samples.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(seen.series[0]))
            writer.writeheader()
            writer.writerows(seen.series)
    return row, cmd


def _fmt(value: Any, digits: int = 1) -> str:
    if value is None or value == "":
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def markdown(rows: list[dict[str, Any]], args: argparse.Namespace) -> str:
    """The table of the runs (one column per ``--agents-per-process``)."""
    names = [
        ("agent_processes", "agent processes (agents / hosts)", 0),
        ("startup_tokens_s", "start-up: launch → all agent tokens up (s)", 1),
        ("t_world_s", "launch → world ready (s)", 1),
        ("t_first_step_s", "launch → first step recorded (s)", 1),
        ("latency_p50_ms", "plan latency p50 (ms)", 1),
        ("latency_p99_ms", "plan latency p99 (ms)", 1),
        ("latency_max_ms", "plan latency max (ms)", 1),
        ("latency_steady_p50_ms", f"plan latency p50 from step {WARM_STEPS} on (ms)", 1),
        ("latency_steady_p99_ms", f"plan latency p99 from step {WARM_STEPS} on (ms)", 1),
        ("misses", "misses (meter-steps held)", 0),
        ("local_steps", "meter-steps on local fallback", 0),
        ("rss_per_agent_mean_mib", "peak RSS per agent, mean (MiB)", 1),
        ("rss_per_process_mean_mib", "peak RSS per agent process / host, mean (MiB)", 1),
        ("rss_per_process_max_mib", "peak RSS per agent process / host, max (MiB)", 1),
        ("rss_agent_processes_total_mib", "peak RSS, sum over agent processes (MiB)", 0),
        ("agents_pss_peak_sampled_mib", "PSS, sum over agent processes, peak sampled (MiB)", 0),
        ("tree_rss_peak_mib", "RSS, sum over every process of the run, peak sampled (MiB)", 0),
        ("machine_used_peak_mib", "machine's used memory over before the run, peak (MiB)", 0),
        ("agent_cpu_s_total", "agents' CPU time, total (s)", 1),
        ("wall_s", "wall time (s)", 1),
        ("load_before", "load (1 min) before / max / after", 2),
    ]
    head = "| | " + " | ".join(f"N = {r['agents_per_process']}" for r in rows) + " |"
    lines = [f"`{args.scenario}`, `{args.controller}`, seed {args.seed}, burn-in "
             f"{args.burn_in:g} s, window {args.duration:g} s (one run per mode, one after the "
             f"other):", "", head, "|---" * (len(rows) + 1) + "|"]  # fmt: skip
    for key, name, digits in names:
        if key == "load_before":
            cells = [f"{r['load_before']:.2f} / {r['load_max']:.2f} / {r['load_after']:.2f}"
                     for r in rows]  # fmt: skip
        else:
            cells = [_fmt(r.get(key), digits) for r in rows]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    for r in rows:
        if r.get("stopped") or r.get("exit_code"):
            lines.append(f"\nN = {r['agents_per_process']}: exit code {r['exit_code']}"
                         f"{'; ' + r['stopped'] if r['stopped'] else ''}")  # fmt: skip
    return "\n".join(lines) + "\n"


def cool_down(load: float, max_s: float) -> float:
    """Wait until the 1-minute load average is below ``load`` (a run's start-up storm fades) or
    ``max_s`` (s) passed; the time waited (s)."""
    started = time.monotonic()
    while os.getloadavg()[0] >= load and time.monotonic() - started < max_s:
        time.sleep(5.0)
    return time.monotonic() - started


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="corridor:200")
    p.add_argument("--controller", default="metaline")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--burn-in", type=float, default=240.0, help="s (default: 2 intervals)")
    p.add_argument("--duration", type=float, default=2400.0, help="s (default: 20 steps)")
    p.add_argument("--modes", default="1,50", help="--agents-per-process values, in run order")
    p.add_argument("--start-timeout", type=float, default=900.0,
                   help="launch's wait for every token (s)")  # fmt: skip
    p.add_argument("--every", type=float, default=1.0, help="sampling period (s)")
    p.add_argument("--cool-load", type=float, default=3.0,
                   help="before each run but the first, wait for a 1-minute load below "
                   "this")  # fmt: skip
    p.add_argument("--cool-max-s", type=float, default=300.0, help="... but at most this (s)")
    p.add_argument("--pss-every", type=float, default=10.0, help="PSS sampling period (s)")
    p.add_argument("--max-gib", type=float, default=16.0,
                   help="stop a run that takes more of the machine's memory than this "
                   "(GiB)")  # fmt: skip
    p.add_argument("--launch-arg", action="append", default=[],
                   help="one more argument of rampnet launch (repeatable: "
                   "--launch-arg=--pace=1)")  # fmt: skip
    p.add_argument("--work", type=Path, default=Path("/tmp/many_agents_runs"),
                   help="where the runs' own folders go")  # fmt: skip
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--table-from", action="store_true",
                   help="no runs: rebuild many_agents.md from --out's many_agents.json and "
                   "N<n>_latency_steps.csv")  # fmt: skip
    args = p.parse_args(argv)
    args.modes = [int(m) for m in args.modes.split(",")]
    return args


def table_from(args: argparse.Namespace) -> str:
    """The table again from a kept ``--out`` folder (the steady latencies from its CSVs)."""
    doc = json.loads((args.out / "many_agents.json").read_text())
    rows = doc["runs"]
    for row in rows:
        steps_csv = args.out / f"N{row['agents_per_process']}_latency_steps.csv"
        if steps_csv.is_file():
            row.update(steady_latency(steps_csv))
    kept = doc["args"]
    args.scenario, args.controller = kept["scenario"], kept["controller"]
    args.seed, args.burn_in, args.duration = int(kept["seed"]), float(kept["burn_in"]), float(
        kept["duration"])  # fmt: skip
    return markdown(rows, args)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    if args.table_from:
        table = table_from(args)
        (args.out / "many_agents.md").write_text(table)
        print(table)
        return
    args.out.mkdir(parents=True, exist_ok=True)
    args.work.mkdir(parents=True, exist_ok=True)
    machine = machine_info()
    from rampnet.networks import load_scenario

    load_scenario(args.scenario)  # built now (on first use), so no run's start-up includes it
    rows, commands = [], []
    for i, n in enumerate(args.modes):
        if i:
            cool_down(args.cool_load, args.cool_max_s)
        row, cmd = one_run(args, n)
        rows.append(row)
        commands.append(" ".join(cmd[2:]).replace("rampnet.cli", "rampnet", 1))
        print(json.dumps(row, default=str), flush=True)
    fields = sorted({k for r in rows for k in r}, key=lambda k: (k != "agents_per_process", k))
    with (args.out / "many_agents.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        writer.writerows({k: json.dumps(v) if isinstance(v, (list, dict)) else v
                          for k, v in r.items()} for r in rows)  # fmt: skip
    doc = {"script": "python benchmarks/many_agents.py " + " ".join(sys.argv[1:]),
           "args": {k: str(v) for k, v in vars(args).items()}, "commands": commands,
           "runs": rows, "machine": machine}  # fmt: skip
    (args.out / "many_agents.json").write_text(json.dumps(doc, indent=1, default=str))
    (args.out / "machine.txt").write_text("".join(f"{k}: {v}\n" for k, v in machine.items()))
    table = markdown(rows, args)
    (args.out / "many_agents.md").write_text(table)
    print(table)


if __name__ == "__main__":
    main()
