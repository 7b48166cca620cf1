"""One console line per model ``rampnet compare`` fitted itself: what its validation said."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rampnet.common.errors import ConfigError

__all__ = ["validation_line"]


def _pct(value: Any) -> str:
    """A recorded RMSE (%) with 2 decimals, or ``–`` where none was recorded (non-finite)."""
    return "–" if not isinstance(value, (int, float)) else f"{value:.2f} %"


def validation_line(record_path: Path) -> str:
    """The verdict of a model's validation record (``<stem>.validation.json``) in one line.

    Parameters
    ----------
    record_path : Path
        The record :func:`rampnet.coordinator.identification.identify.identify` writes beside
        the model.

    Returns
    -------
    str
        ``<kind> model <file>: accepted|rejected (<reasons>) by its validation; on <n> held-out
        trajectories 1-step RMSE <a> % vs persistence <b> %, <N>-step RMSE <c> % vs persistence
        <d> % (mean over stations)``, N the horizon validation judges it on (control steps);
        ``–`` for an error not recorded (no window that long, or not finite).

    Raises
    ------
    ConfigError
        If the record is not readable or lacks a field; the message names the file.
    """
    try:
        doc = json.loads(Path(record_path).read_text(encoding="utf-8"))
        validation = doc["validation"]
        horizon = int(validation["config"]["reject_horizon"])
        model, rmse = validation["mean_rmse_pct"], validation["mean_persistence_rmse_pct"]
        errors = ", ".join(
            f"{h}-step RMSE {_pct(model[str(h)])} vs persistence {_pct(rmse[str(h)])}"
            for h in dict.fromkeys((1, horizon))
        )
        reasons = "; ".join(validation["reasons"])
        verdict = "accepted" if validation["accepted"] else f"rejected ({reasons})"
        held = len(validation["trajectories"])
        kind, path = doc["kind"], doc["model"]
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"{record_path}: not a readable validation record ({exc})") from None
    return (f"{kind} model {path}: {verdict} by its validation; on {held} held-out trajectories "
            f"{errors} (mean over stations)")  # fmt: skip
