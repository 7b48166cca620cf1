"""The report's section on learning in the loop: every candidate model the gate judged.

An MPC with ``+learn`` (:mod:`rampnet.coordinator.identification.online`) records each verdict
where it was made: in-process in its run file (``runs/<label>_seed<k>.json``, the step's
``solver[j].model_event``), distributed in the coordinator's ``model_events.jsonl``. This module
reads them back and lists them, swaps and rejections alike, with the figures that decided them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd

from rampnet.common.errors import ConfigError
from rampnet.coordinator.process import MODEL_EVENTS_FILE
from rampnet.report.blocks import Block, Heading, Table, Text, cell

__all__ = ["model_events", "model_event_blocks"]

_HEADERS = (
    "run",
    "step k",
    "verdict",
    "version after",
    "1-step RMSE cand. / current / persistence (%)",
    "N-step RMSE cand. / current / persistence (%)",
    "fitted on (steps)",
    "reason",
)


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not a readable JSON file ({exc})") from None


def model_events(folder: Path) -> dict[str, list[dict[str, Any]]]:
    """Every verdict of an online learner in a results folder, per run.

    Parameters
    ----------
    folder : Path
        A ``rampnet compare`` or ``rampnet launch`` results folder.

    Returns
    -------
    dict
        Run name (``<label> seed <k>``, or ``coordinator`` for a launch folder) to its events in
        step order; empty when no run learnt.

    Raises
    ------
    ConfigError
        If a run file or the events file is not readable (naming it).
    """
    runs: dict[str, list[dict[str, Any]]] = {}
    for path in sorted((folder / "runs").glob("*.json")):
        record = _read_json(path)
        solver = record.get("solver", []) if isinstance(record, dict) else []
        events = [s["model_event"] for s in solver if isinstance(s, dict) and "model_event" in s]
        if events:
            runs[f"{record.get('controller')} seed {record.get('seed')}"] = events
    lines = folder / "coordinator" / MODEL_EVENTS_FILE
    if lines.is_file():
        try:
            runs["coordinator"] = [json.loads(line) for line in lines.read_text().splitlines()]
        except (OSError, json.JSONDecodeError) as exc:
            raise ConfigError(f"{lines}: not readable JSON lines ({exc})") from None
    return runs


def _triple(event: dict[str, Any], horizon: str) -> str:
    return " / ".join(cell(event.get(f"{who}_rmse_{horizon}_pct"), 3)
                      for who in ("candidate", "current", "persistence"))  # fmt: skip


def model_event_blocks(folder: Path) -> list[Block]:
    """The section: one table row per verdict, and a count of swaps; nothing if no run learnt."""
    runs = model_events(folder)
    if not runs:
        return []
    rows = [
        [name, cell(e.get("k")), "swapped in" if e.get("accepted") else "rejected",
         cell(e.get("version")), _triple(e, "1"), _triple(e, "n"), cell(e.get("fit_steps")),
         str(e.get("reason", ""))]
        for name, events in runs.items()
        for e in events
    ]  # fmt: skip
    frame = pd.DataFrame(rows, columns=list(_HEADERS)).set_index("run")
    swaps = sum(bool(e.get("accepted")) for events in runs.values() for e in events)
    total = sum(len(events) for events in runs.values())
    return [
        Heading(2, "Learning in the loop: every candidate model"),
        Text(
            f"{total} candidates judged over {len(runs)} runs, {swaps} swapped in. A candidate "
            "(the starting model plus a correction fitted on the latest steps) replaces the "
            "current model only if it predicts the latest held-out steps better, one step and N "
            "steps ahead (RMSE over every station); the model version after each verdict is the "
            "one that plans from that step on (the time series' model_version)."
        ),
        Table(frame, numeric=False),
    ]
