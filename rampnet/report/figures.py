"""The report's figures, drawn from the folder's time series with the scenario and the model
files of its runs (so an older folder gets the current views too)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd

from rampnet.common.errors import RampnetError
from rampnet.plots import CAPTIONS, PlotContext, critical_from_model, plot_context, write_plots
from rampnet.report.blocks import Block, Heading, Image, Text

__all__ = ["TIMESERIES", "figure_sections", "model_path"]

TIMESERIES = "timeseries.parquet"
#: The copy of the model file a distributed run's coordinator used.
_LAUNCH_MODEL = Path("coordinator") / "model.json"


def model_path(folder: Path, recorded: str) -> Path | None:
    """The model file ``runs.json`` records, as given or relative to ``folder``; None if absent."""
    for candidate in (Path(recorded), folder / recorded):
        if candidate.is_file():
            return candidate
    return None


def _critical(folder: Path, runs: dict[str, Any]) -> dict[str, Any]:
    """Controller label -> its model file's critical occupancy per station."""
    paths = {c: model_path(folder, str(p)) for c, p in (runs.get("models") or {}).items()}
    if runs.get("mode") == "distributed" and (folder / _LAUNCH_MODEL).is_file():
        paths = dict.fromkeys(paths or runs.get("controllers") or [], folder / _LAUNCH_MODEL)
    found = {}
    for controller, path in paths.items():
        if path is None:
            continue
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            continue  # the models section names an unreadable file
        if isinstance(doc, dict) and (critical := critical_from_model(doc)):
            found[controller] = critical
    return found


def _context(folder: Path, runs: dict[str, Any] | None) -> tuple[PlotContext, str | None]:
    """The plot context of the folder's scenario, or an empty one and why."""
    if runs is None:
        return PlotContext(), "no runs.json: the scenario's lines and freeways are left out"
    from rampnet.networks import load_scenario

    spec = runs.get("scenario_file")
    if not (isinstance(spec, str) and Path(spec).is_file()):
        spec = runs.get("scenario")
    if not isinstance(spec, str):
        return PlotContext(), "runs.json names no scenario: its lines and freeways are left out"
    try:
        scenario = load_scenario(spec)
        return plot_context(scenario, _critical(folder, runs)), None
    except RampnetError as exc:
        return PlotContext(), f"the scenario could not be loaded ({exc}): its lines are left out"


def figure_sections(folder: Path, runs: dict[str, Any] | None, ts: pd.DataFrame | None,
                    figures: Path) -> list[Block]:  # fmt: skip
    """The ramps' and the stations' figures of ``folder``, drawn into ``figures``.

    Parameters
    ----------
    folder : Path
        The results folder (for the model files its ``runs.json`` names).
    runs : dict or None
        Its ``runs.json``.
    ts : DataFrame or None
        Its ``timeseries.parquet``; None: no figures, no block.
    figures : Path
        Folder for the PNG files.
    """
    if ts is None:
        return []
    context, note = _context(folder, runs)
    written = {p.name: p for p in write_plots(ts, figures, context=context)}
    blocks: list[Block] = [Heading(2, "Figures")]
    if note:
        blocks.append(Text(f"Note: {note}."))
    if "ramp_time_veh_s" not in ts.columns:
        blocks.append(Text("This time series records no ramp time per step (an older rampnet "
                           "wrote it): the TTS figure shows the network only."))  # fmt: skip
    blocks += [Image(written[name], caption) for name, caption in CAPTIONS.items()]
    return blocks
