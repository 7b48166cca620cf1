"""What a distributed run leaves on disk, read back as one result.

The bridge's ``steps.jsonl`` gives the episode (measurements, sources, notes), the coordinator's
``solve_log.csv`` each step's solver record, the launcher's ``config/targets.json`` the targets the
run tracked, and the agents' and the bridge's counters the distributed figures (sources, misses,
latencies, rejections, memory) for ``distributed.json``.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rampnet.common.errors import SimulationError
from rampnet.common.scenario import Scenario
from rampnet.common.wire.protocol import PLAN_SOURCES, SOURCES
from rampnet.control.episode import EpisodeResult
from rampnet.coordinator.process import MODEL_EVENTS_FILE
from rampnet.launch.child_configs import CONFIG_DIR, read_run_targets
from rampnet.launch.children import Children
from rampnet.launch.config import LaunchConfig
from rampnet.sim.bridge import STEPS_FILE, read_steps

__all__ = ["DistributedRun", "assemble_run"]


@dataclass(frozen=True)
class DistributedRun:
    """A finished distributed run read back from its folder.

    Attributes
    ----------
    result : EpisodeResult
        As the in-process runner gives it (same files, same metrics).
    distributed : dict
        Sources, misses, latencies, rejections, exit codes, per-agent counters.
    """

    result: EpisodeResult
    distributed: dict[str, Any]


def _solver_rows(path: Path) -> dict[int, dict[str, object]]:
    if not path.is_file():
        return {}
    rows = {}
    with path.open(newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            info: dict[str, object] = {"status": row["status"], "phase": row["phase"]}
            for name in ("solve_time_s", "objective"):
                if row.get(name):
                    info[name] = float(row[name])
            for name in ("iterations", "model_version"):
                if row.get(name):
                    info[name] = int(float(row[name]))
            rows[int(row["k"])] = info  # a restarted coordinator's later row wins
    events = path.with_name(MODEL_EVENTS_FILE)
    if events.is_file():  # the online learner's verdicts, at the step each was judged
        for line in events.read_text(encoding="utf-8").splitlines():
            event = json.loads(line)
            rows.setdefault(int(event["k"]), {})["model_event"] = event
    return rows


def assemble_run(
    scenario: Scenario, config: LaunchConfig, out: Path, children: Children
) -> DistributedRun:
    """The run the children left in ``out``, with the distributed figures.

    The result measures from the per-station targets the launcher resolved for the run and
    wrote beside the children's configs (``out/config/targets.json``, see
    :func:`rampnet.launch.child_configs.write_child_configs`); only a folder without that file
    has them resolved again from the controller.

    Raises
    ------
    SimulationError
        If the bridge's step file misses its initial measurement or any step.
    ConfigError
        If the run's targets file is malformed or for other stations.
    """
    spec = config.controller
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
    written = read_run_targets(out / CONFIG_DIR)
    targets = spec.station_targets(scenario) if written is None else written.for_scenario(scenario)
    result = EpisodeResult(
        controller=spec.label,
        seed=config.seed,
        scenario=scenario,
        measurements=[r["measurement"] for r in records],
        # as in-process: each note with k of the interval its rate ran
        notes=[(r["measurement"].k, meter, note) for r in steps for meter, note in r["notes"]],
        sources=[tuple(r["sources"]) for r in steps],
        solver=[solver.get(r["k"], {}) for r in steps],
        station_targets_pct=targets,
    )
    sources = np.array([r["sources"] for r in steps])
    kinds = (*SOURCES, "hold")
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
        "sources": {s: int((sources == s).sum()) for s in kinds},
        "sources_per_meter": {
            m: {s: int((sources[:, i] == s).sum()) for s in kinds}
            for i, m in enumerate(scenario.meter_ids)
        },
        "plan_share": (
            float(np.isin(sources, PLAN_SOURCES).mean()) if spec.uses_coordinator else None
        ),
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
    return DistributedRun(result, distributed)
