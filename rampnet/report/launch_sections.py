"""The sections of a report on a ``rampnet launch`` folder: the distributed figures of
``distributed.json`` (plans on time, latency, steps per source per meter, misses, memory), the
coordinator's solve log, the model file it used with its validation, and the fault report."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rampnet.common.errors import ConfigError
from rampnet.plots import latency_histogram, save, solve_log_plot
from rampnet.report.blocks import Block, Code, Heading, Image, Table, Text, cell, key_values

__all__ = ["is_launch_folder", "launch_sections"]

DISTRIBUTED = "distributed.json"
SOLVE_LOG = Path("coordinator") / "solve_log.csv"
MODEL = Path("coordinator") / "model.json"
STEPS = Path("bridge") / "steps.jsonl"
FAULT_REPORT = "fault_report.json"


def is_launch_folder(path: Path) -> bool:
    """Whether ``path`` holds a distributed run (its ``distributed.json``)."""
    return (path / DISTRIBUTED).is_file()


def _json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not a readable JSON file ({exc})") from None


def _ms(value: object) -> str:
    return f"{1e3 * value:.1f}" if isinstance(value, int | float) else "–"


def _latencies(path: Path) -> np.ndarray:
    """Every answered meter-step's latency (s) from the bridge's step file (torn lines skipped,
    as the fault report counts them)."""
    values: list[float] = []
    if path.is_file():
        for line in path.read_text(encoding="utf-8").splitlines():
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                continue
            values += [v for v in record.get("latency_s") or [] if isinstance(v, int | float)]
    return np.array(values, dtype=float)


def _figures(doc: dict[str, Any], folder: Path, figures: Path) -> list[Block]:
    latency = doc.get("latency_s") or {}
    share = doc.get("plan_share")
    steps = doc.get("steps")
    sources = doc.get("sources") or {}
    misses = doc.get("misses") or {}
    memory = doc.get("agent_max_rss_mib") or {}
    facts = {
        "controller": doc.get("controller"),
        "seed": doc.get("seed"),
        "steps": steps,
        "plans applied (share of meter-steps)": "–" if share is None else f"{100 * share:.1f} %",
        "steps per source (all meters)": ", ".join(f"{k} {v}" for k, v in sources.items() if v)
        or "–",
        "latency p50 / p99 / max (ms)": " / ".join(
            _ms(latency.get(k)) for k in ("p50", "p99", "max")
        ),
        "misses at the bridge (held rates)": sum(misses.values()) if misses else 0,
        "agents' plan timeout / bridge deadline (s)": f"{cell(doc.get('plan_timeout_s'))} / "
        f"{cell(doc.get('deadline_s'))}",
        "faults injected": ", ".join(doc.get("faults") or []) or "none",
        "start-up / wall time (s)": f"{cell(doc.get('startup_s'), 1)} / "
        f"{cell(doc.get('wall_s'), 1)}",
    }
    blocks: list[Block] = [
        Heading(2, "Distributed run (distributed.json)"),
        key_values(facts, "figure"),
    ]
    per_meter = doc.get("sources_per_meter") or {}
    if per_meter:
        frame = pd.DataFrame(per_meter).T.fillna(0).astype(int)
        frame = frame.loc[:, frame.sum() > 0] if frame.to_numpy().sum() else frame
        frame["misses"] = [int(misses.get(m, 0)) for m in frame.index]
        frame.index.name = "meter"
        blocks += [Heading(3, "Steps per source per meter"), Table(frame.astype(str))]
    agents = doc.get("agents") or {}
    rows = {m: [cell(a.get("max_rss_mib"), 1), cell(a.get("cpu_s"), 2), a.get("late_plans", "–"),
                a.get("exit_reason", "–")] for m, a in agents.items()}  # fmt: skip
    if rows:
        frame = pd.DataFrame(rows, index=["peak memory (MiB)", "CPU (s)", "late plans",
                                          "exit"]).T  # fmt: skip
        frame.index.name = "agent process"
        blocks += [
            Heading(3, "Per-process memory"),
            Text(
                f"The agents' peak resident memory (mean {cell(memory.get('mean'), 1)} MiB, max "
                f"{cell(memory.get('max'), 1)} MiB); the bridge and the coordinator do not record "
                "theirs."
            ),  # fmt: skip
            Table(frame.astype(str), numeric=False),
        ]
    exit_codes = doc.get("exit_codes") or {}
    if exit_codes:
        blocks += [Heading(3, "Exit codes"), key_values(exit_codes, "process")]
    answered = _latencies(folder / STEPS)
    if answered.size:
        path = save(latency_histogram(answered), figures / "latency_histogram.png")
        blocks.append(Image(path, "Latency from the bridge's measurement to each agent's applied "
                                  "rate, over every answered meter-step"))  # fmt: skip
    return blocks


def _solve_log(folder: Path, figures: Path) -> list[Block]:
    path = folder / SOLVE_LOG
    if not path.is_file():
        return [Heading(2, "Coordinator"), Text("No coordinator/solve_log.csv: the controller "
                                                "used no coordinator.")]  # fmt: skip
    try:
        log = pd.read_csv(path)
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise ConfigError(f"{path}: not a readable CSV file ({exc})") from None
    missing = [c for c in ("k", "phase", "status", "solve_time_s") if c not in log.columns]
    if missing:
        raise ConfigError(f"{path}: missing columns {missing}")
    blocks: list[Block] = [Heading(2, "Coordinator solves (coordinator/solve_log.csv)")]
    if log.empty:
        return [*blocks, Text("The solve log has no rows.")]
    times = 1e3 * pd.to_numeric(log["solve_time_s"], errors="coerce")
    status = log["status"].fillna("none").value_counts()
    blocks += [
        key_values({"steps logged": len(log),
                    "statuses": ", ".join(f"{s} {n}" for s, n in status.items()),
                    "phases": ", ".join(dict.fromkeys(log["phase"].fillna("").astype(str))),
                    "solve time median / max (ms)":
                        f"{times.median():.1f} / {times.max():.1f}" if times.notna().any()
                        else "–"}, "figure"),  # fmt: skip
        Image(save(solve_log_plot(log), figures / "solve_log.png"),
              "The coordinator's solve time per step, by solver status"),
    ]  # fmt: skip
    return blocks


def _model(folder: Path) -> list[Block]:
    path = folder / MODEL
    if not path.is_file():
        return []
    doc = _json(path)
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: expected a JSON object, got {type(doc).__name__}")
    validation = doc.get("validation") or {}
    if not validation:
        verdict = "no validation in the file"
    elif validation.get("accepted"):
        verdict = "accepted"
    else:
        verdict = "rejected: " + "; ".join(map(str, validation.get("reasons") or []))
    facts = {"file": MODEL.as_posix(), "kind": doc.get("kind"),
             "stations / meters": f"{len(doc.get('station_ids') or [])} / "
                                  f"{len(doc.get('meter_ids') or [])}",
             "validation": verdict}  # fmt: skip
    skill = validation.get("skill") or {}
    rmse = validation.get("mean_rmse_pct") or {}
    if skill:
        facts["held-out RMSE (%) by horizon"] = ", ".join(
            f"{h}: {cell(rmse.get(h), 2)}" for h in skill
        )
        facts["skill over persistence by horizon"] = ", ".join(
            f"{h}: {cell(v, 2)}" for h, v in skill.items()
        )
    return [Heading(2, "Model the coordinator used (coordinator/model.json)"),
            key_values(facts, "field")]  # fmt: skip


def _faults(folder: Path) -> list[Block]:
    path = folder / FAULT_REPORT
    if not path.is_file():
        return []
    doc = _json(path)
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: expected a JSON object, got {type(doc).__name__}")
    tts, free, change = (doc.get(k) for k in ("tts_veh_h", "tts_fault_free_veh_h",
                                               "tts_change_pct"))  # fmt: skip
    facts = {
        "faults": ", ".join(doc.get("faults") or []),
        "steps run": f"{doc.get('steps_run')} of {doc.get('steps_planned')}",
        "data lost": doc.get("data_lost"),
        "late plans discarded by agents": doc.get("late_plans"),
        "TTS vs the fault-free run (veh·h)": f"{cell(tts, 2)} vs {cell(free, 2)} "
        f"({cell(change, 2)} %)",
    }
    blocks: list[Block] = [Heading(2, "Fault report (fault_report.json)"),
                           key_values(facts, "figure")]  # fmt: skip
    rejected = doc.get("rejected") or {}
    lines = [f"{who}: {', '.join(f'{r} {n}' for r, n in (reasons or {}).items()) or 'none'}"
             for who, reasons in rejected.items()]  # fmt: skip
    if lines:
        blocks += [Text("Messages rejected, by process and reason:"), Code("\n".join(lines))]
    return blocks


def launch_sections(folder: Path, figures: Path) -> list[Block]:
    """The report's sections on the distributed run in ``folder``; figures drawn into
    ``figures``.

    Raises
    ------
    ConfigError
        ``distributed.json``, the solve log, the model or the fault report is unreadable.
    """
    doc = _json(folder / DISTRIBUTED)
    if not isinstance(doc, dict):
        raise ConfigError(f"{folder / DISTRIBUTED}: expected a JSON object")
    return [*_figures(doc, folder, figures), *_solve_log(folder, figures), *_model(folder),
            *_faults(folder)]  # fmt: skip
