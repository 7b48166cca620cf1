"""The fault report of a distributed run with injected faults.

Written by the launcher as ``fault_report.json`` and ``fault_report.md`` into the results folder:
the faults, steps run, per meter the steps on each source (a plan's: ``mpc``, ``metaline``,
``hero-master`` …; ``local`` fallback; ``hold`` = a miss at the bridge), messages rejected by
each process by reason, data lost, and the run's TTS against the fault-free run of the same
controller and seed (in-process, which reproduces a fault-free distributed run; see
``tests/rampnet/test_launch.py``).

Data lost counts records a process finished but that are not readable on disk afterwards: bridge
step lines that are torn or unreadable, and states the coordinator logged as received but that
are missing from its data segments. It must be 0 whatever was killed.
"""

from __future__ import annotations

import csv
import json
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rampnet.common.errors import RampnetError
from rampnet.common.scenario import Scenario
from rampnet.common.wire.protocol import PLAN_SOURCES
from rampnet.results.tables import markdown_table
from rampnet.sim.bridge import STEPS_FILE

if TYPE_CHECKING:
    from rampnet.control.episode import EpisodeResult
    from rampnet.launch.config import LaunchConfig

__all__ = ["bridge_steps", "coordinator_data_loss", "format_fault_report", "write_fault_report"]


def bridge_steps(path: Path) -> tuple[list[dict[str, Any]], int]:
    """Readable step records (first line excluded) and the number of unreadable lines."""
    if not path.is_file():
        return [], 0
    good, bad = [], 0
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            good.append(json.loads(line))
        except json.JSONDecodeError:
            bad += 1
    return [r for r in good if r.get("k") is not None], bad


def coordinator_data_loss(folder: Path) -> dict[str, Any]:
    """States the coordinator logged (``solve_log.csv``) against those in its data segments.

    Returns
    -------
    dict
        ``logged_states``, ``recorded_states``, ``unreadable_segments`` (names and errors),
        ``lost`` (logged but in no segment), and from ``coordinator.json`` ``rejected``,
        ``dropped`` and ``exit_reason``; empty if ``folder`` does not exist.
    """
    if not folder.is_dir():
        return {}
    from rampnet.coordinator.identification.dataset import load_trajectory

    logged = 0
    log = folder / "solve_log.csv"
    if log.is_file():
        with log.open(newline="", encoding="utf-8") as fh:
            logged = sum(1 for _ in csv.DictReader(fh))
    recorded, unreadable = 0, []
    for path in sorted((folder / "data").glob("segment_*.npz")):
        try:
            recorded += len(load_trajectory(path).x)
        except (RampnetError, OSError, ValueError) as exc:
            unreadable.append(f"{path.name}: {exc}")
    # Each segment's first state is recorded but answers no step of its own before a restart;
    # a logged state is lost only if it is in neither.
    stats_path = folder / "coordinator.json"
    stats = json.loads(stats_path.read_text()) if stats_path.is_file() else {}
    return {"logged_states": logged, "recorded_states": recorded,
            "unreadable_segments": unreadable, "lost": max(0, logged - recorded),
            "rejected": stats.get("rejected", {}), "dropped": stats.get("dropped", {}),
            "exit_reason": stats.get("exit_reason")}  # fmt: skip


def write_fault_report(
    out: Path,
    scenario: Scenario,
    config: LaunchConfig,
    exit_codes: dict[str, int | None],
    events: list[dict[str, object]],
    result: EpisodeResult | None,
    *,
    baseline_tts_veh_h: float | None = None,
) -> dict[str, Any]:
    """Build, write (JSON and markdown) and return the fault report of the run in ``out``.

    Parameters
    ----------
    out : Path
        The run's results folder.
    scenario : Scenario
    config : LaunchConfig
    exit_codes : dict
        Per child, its exit code (None: still running).
    events : list of dict
        Process events the launcher carried out.
    result : EpisodeResult or None
        The run (None when the bridge died and there is no complete run).
    baseline_tts_veh_h : float, optional
        TTS of the fault-free run (veh·h), which the report compares with; the report never
        simulates, so without it (None) the comparison stays empty.
    """
    steps, torn = bridge_steps(out / "bridge" / STEPS_FILE)
    meters = scenario.meter_ids
    per_meter: dict[str, Counter[str]] = {m: Counter() for m in meters}
    for record in steps:
        for meter, source in zip(meters, record["sources"], strict=True):
            per_meter[meter][source] += 1
    agents = {p.stem: json.loads(p.read_text()) for p in sorted((out / "agents").glob("*.json"))}
    agent_rejected: Counter[str] = Counter()
    for stats in agents.values():
        agent_rejected.update(stats.get("rejected", {}))
    bridge_path = out / "bridge" / "bridge.json"
    bridge = json.loads(bridge_path.read_text()) if bridge_path.is_file() else {}
    coordinator = coordinator_data_loss(out / "coordinator")
    report: dict[str, Any] = {
        "scenario": scenario.name,
        "controller": config.controller.label,
        "seed": config.seed,
        "faults": config.faults.describe(),
        "events": events,
        "steps_run": len(steps),
        "steps_planned": scenario.control.steps,
        "completed": result is not None,
        "sources_per_meter": {m: dict(c) for m, c in per_meter.items()},
        "local_fallback_steps": {m: c["local"] for m, c in per_meter.items()},
        "misses": {m: c["hold"] for m, c in per_meter.items()},
        "rejected": {
            "agents": dict(agent_rejected),
            "bridge": bridge.get("rejected", {}),
            "coordinator": coordinator.get("rejected", {}),
        },  # fmt: skip
        "late_plans": sum(int(a.get("late_plans", 0)) for a in agents.values()),
        "dropped_by_fault_layer": {
            "coordinator": coordinator.get("dropped", {}),
            "bridge": bridge.get("dropped", {}),
        },  # fmt: skip
        "data_lost": torn
        + int(coordinator.get("lost", 0))
        + len(coordinator.get("unreadable_segments", [])),
        "coordinator_data": coordinator,
        "exit_codes": exit_codes,
        "agent_exit_reasons": {m: a.get("exit_reason") for m, a in agents.items()},
        "tts_veh_h": result.metrics.tts_veh_h if result is not None else None,
        "tts_fault_free_veh_h": None,
    }
    if result is not None and baseline_tts_veh_h is not None:
        report["tts_fault_free_veh_h"] = baseline_tts_veh_h
        report["tts_change_pct"] = 100.0 * (result.metrics.tts_veh_h / baseline_tts_veh_h - 1)
    (out / "fault_report.json").write_text(json.dumps(report, indent=1, default=str))
    (out / "fault_report.md").write_text(format_fault_report(report) + "\n")
    return report


def format_fault_report(report: dict[str, Any]) -> str:
    """The report as markdown (also what the launcher prints)."""
    lines = [
        f"# Fault report: {report['controller']} on {report['scenario']}, seed {report['seed']}",
        "",
        f"- faults: {'; '.join(report['faults']) or 'none'}",
        f"- steps run: {report['steps_run']} of {report['steps_planned']}"
        + ("" if report["completed"] else " (run did not complete)"),
        f"- data lost: {report['data_lost']}",
        f"- late plans discarded by agents: {report['late_plans']}",
    ]
    if report.get("tts_fault_free_veh_h") is not None:
        lines.append(f"- TTS {report['tts_veh_h']:.2f} veh·h vs fault-free "
                     f"{report['tts_fault_free_veh_h']:.2f} veh·h "
                     f"({report['tts_change_pct']:+.2f} %)")  # fmt: skip
    per_meter = [
        [meter, sum(sources.get(s, 0) for s in PLAN_SOURCES), sources.get("local", 0),
         sources.get("hold", 0)]
        for meter, sources in report["sources_per_meter"].items()
    ]  # fmt: skip
    lines += ["", markdown_table(per_meter, ["meter", "plan", "local fallback", "hold (miss)"])]
    lines += ["", "Rejected messages by reason:"]
    for who, counts in report["rejected"].items():
        text = ", ".join(f"{k} {v}" for k, v in sorted(counts.items())) or "none"
        lines.append(f"- {who}: {text}")
    return "\n".join(lines)
