"""benchmarks/many_agents.py without SUMO: the figures it reads from a run's folder, both ways,
its table, and its memory guard stopping a run."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

_BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(_BENCH))

from many_agents import (  # noqa: E402
    Watch,
    markdown,
    parse_args,
    run_figures,
    steady_latency,
    step_latencies,
    table_from,
    watch,
    write_step_latencies,
)


def _run_folder(root: Path, hosts: bool) -> Path:
    """A finished 4-agent run as the launcher leaves it: processes or two hosts of two."""
    (root / "agents").mkdir(parents=True)
    (root / "bridge").mkdir()
    (root / "hosts").mkdir()
    for i in range(1, 5):
        stats = {"meter": f"M{i}", "steps": 3, "max_rss_mib": 20.0 if hosts else 40.0 + i,
                 "cpu_s": 0.5 if hosts else 1.0}  # fmt: skip
        if hosts:
            stats["host"] = {"name": f"host:{(i - 1) // 2}", "agents": 2, "max_rss_mib": 40.0}
        (root / "agents" / f"M{i}.json").write_text(json.dumps(stats))
    if hosts:
        for h in range(2):
            (root / "hosts" / f"host-{h}.json").write_text(json.dumps(
                {"name": f"host:{h}", "max_rss_mib": 40.0 + h, "cpu_s": 1.0,
                 "failed": ["M2"] if h == 0 else []}))  # fmt: skip
    (root / "bridge" / "bridge.json").write_text(json.dumps({"wall_s": 12.0}))
    (root / "distributed.json").write_text(json.dumps({
        "steps": 3, "startup_s": 2.5, "wall_s": 20.0, "plan_share": 0.9,
        "latency_s": {"p50": 0.004, "p99": 0.02, "max": 0.03},
        "misses": {"M2": 1}, "sources": {"metaline": 10, "local": 1, "hold": 1},
        "exit_codes": {"bridge": 0, "host:0": 1 if hosts else 0}}))  # fmt: skip
    return root


def test_figures_of_a_run_of_agent_processes(tmp_path: Path) -> None:
    row = run_figures(_run_folder(tmp_path / "run", hosts=False))
    assert row["agents"] == row["agent_processes"] == 4
    assert row["latency_p99_ms"] == pytest.approx(20.0) and row["misses"] == 1
    assert row["rss_per_agent_mean_mib"] == pytest.approx(42.5)
    assert row["rss_per_process_max_mib"] == 44.0
    assert row["rss_agent_processes_total_mib"] == pytest.approx(170.0)
    assert row["agent_cpu_s_total"] == 4.0 and row["exit_codes_nonzero"] == {}


def test_figures_of_a_run_of_agent_hosts(tmp_path: Path) -> None:
    row = run_figures(_run_folder(tmp_path / "run", hosts=True))
    assert row["agents"] == 4 and row["agent_processes"] == 2
    assert row["rss_per_agent_mean_mib"] == 20.0  # each agent's share of its host
    assert row["rss_per_process_mean_mib"] == pytest.approx(40.5)
    assert row["rss_agent_processes_total_mib"] == pytest.approx(81.0)
    assert row["agent_cpu_s_total"] == 2.0  # the hosts' CPU, not the agents' shares again
    assert row["failed_agents"] == ["M2"] and row["exit_codes_nonzero"] == {"host:0": 1}
    args = parse_args(["--out", str(tmp_path), "--modes", "1,2"])
    assert args.modes == [1, 2] and args.scenario == "corridor:200"
    rows = [{**row, "agents_per_process": n, "wall_s": 30.0, "load_before": 1.0, "load_max": 2.0,
             "load_after": 1.5, "exit_code": 0, "stopped": ""} for n in args.modes]  # fmt: skip
    table = markdown(rows, args)
    assert "| | N = 1 | N = 2 |" in table
    assert "| plan latency p99 (ms) | 20.0 | 20.0 |" in table
    assert "| load (1 min) before / max / after | 1.00 / 2.00 / 1.50 |" in table


def test_a_run_past_the_memory_limit_is_stopped(tmp_path: Path) -> None:
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    seen = Watch()
    started = time.perf_counter()
    try:
        watch(proc, tmp_path, started, 0.1, -1e9, seen)  # whatever it uses is past the limit
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
    assert proc.returncode == -15 and seen.stopped.startswith("stopped at")
    assert seen.samples >= 1 and seen.tree_rss_peak_mib > 1.0 and seen.agents_pss_peak_mib == 0
    assert time.perf_counter() - started < 30


def test_step_latencies_leave_out_the_first_steps_and_rebuild_the_table(tmp_path: Path) -> None:
    run = tmp_path / "run"
    (run / "bridge").mkdir(parents=True)
    steps = [{"k": None, "measurement": {}}]  # the initial measurement: no latencies
    steps += [{"k": k, "latency_s": [1.0, 1.2, None]} for k in (-1, 0, 1)]  # start-up
    steps += [{"k": k, "latency_s": [0.01 * (k + 1), 0.02 * (k + 1)]} for k in (2, 3)]
    (run / "bridge" / "steps.jsonl").write_text("".join(json.dumps(s) + "\n" for s in steps))
    rows = step_latencies(run)
    assert [r["k"] for r in rows] == [-1, 0, 1, 2, 3]
    assert rows[0]["missed"] == 1 and rows[0]["max_ms"] == pytest.approx(1200.0)
    out = tmp_path / "out"
    out.mkdir()
    write_step_latencies(rows, out / "N1_latency_steps.csv")
    steady = steady_latency(out / "N1_latency_steps.csv")
    # steps 2 and 3 only: 30, 40, 60, 80 ms
    assert steady["latency_steady_max_ms"] == pytest.approx(80.0)
    assert steady["latency_steady_p50_ms"] == pytest.approx(50.0)
    row = {
        "agents_per_process": 1,
        "wall_s": 30.0,
        "load_before": 1.0,
        "load_max": 2.0,
        "load_after": 1.5,
        "exit_code": 0,
        "stopped": "",
        "latency_p99_ms": 1200.0,
    }
    args = parse_args(["--out", str(out), "--scenario", "corridor:4", "--duration", "600"])
    (out / "many_agents.json").write_text(json.dumps(
        {"runs": [row], "args": {k: str(v) for k, v in vars(args).items()}}))  # fmt: skip
    table = table_from(args)
    assert "`corridor:4`" in table and "window 600 s" in table
    assert "| plan latency p50 from step 2 on (ms) | 50.0 |" in table
