"""The report's figures, drawn from the folder's time series with the scenario and the model
files of its runs (so an older folder gets the current views too), and for a folder with an MPC
the closed-loop diagnosis of its model (:mod:`rampnet.results.diagnosis`): a table per MPC and
one figure."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from rampnet.common.errors import RampnetError
from rampnet.plots import CAPTIONS, PlotContext, critical_from_model, plot_context, write_plots
from rampnet.plots.prediction import prediction_errors_plot
from rampnet.plots.queue_estimate import (
    estimated_meters,
    queue_estimate_errors,
    queue_estimate_plot,
)
from rampnet.plots.style import save
from rampnet.report.blocks import Block, Heading, Image, Table, Text, cell
from rampnet.results.diagnosis import ALL_STATIONS, Diagnosis, diagnose_folder, mpc_controllers

__all__ = [
    "DIAGNOSIS_FIGURE",
    "DIAGNOSIS_HEADING",
    "TIMESERIES",
    "diagnosis_sections",
    "figure_sections",
    "merged_runs",
    "model_path",
]

TIMESERIES = "timeseries.parquet"
#: Heading of the diagnosis section, and the file of its figure (in the report's figures/).
DIAGNOSIS_HEADING = "Model predictions along the MPC's own runs"
DIAGNOSIS_FIGURE = "prediction_errors.png"
#: The copy of the model file a distributed run's coordinator used.
_LAUNCH_MODEL = Path("coordinator") / "model.json"


def model_path(folder: Path, recorded: str) -> Path | None:
    """The model file ``runs.json`` records, as given or relative to ``folder``; None if absent."""
    for candidate in (Path(recorded), folder / recorded):
        if candidate.is_file():
            return candidate
    return None


def merged_runs(folders: Sequence[tuple[Path, dict[str, Any] | None]]) -> dict[str, Any] | None:
    """One ``runs.json`` for the figures of several folders' runs drawn together.

    Parameters
    ----------
    folders : sequence of (Path, dict or None)
        Each results folder with its ``runs.json`` (None without one).

    Returns
    -------
    dict or None
        The first ``runs.json``'s scenario and scenario file, every folder's controllers and
        failures, and per controller its model file found from its folder (a distributed
        run's ``coordinator/model.json`` for its controllers); None when no folder has a
        ``runs.json``.
    """
    present = [(path, runs) for path, runs in folders if runs is not None]
    if not present:
        return None
    merged: dict[str, Any] = {
        "scenario": present[0][1].get("scenario"),
        "scenario_file": present[0][1].get("scenario_file"),
        "controllers": [],
        "models": {},
        "failures": [],
    }
    for path, runs in present:
        merged["controllers"] += list(runs.get("controllers") or [])
        merged["failures"] += list(runs.get("failures") or [])
        for controller, recorded in (runs.get("models") or {}).items():
            found = model_path(path, str(recorded))
            merged["models"][controller] = str(found.resolve()) if found else str(recorded)
        if runs.get("mode") == "distributed" and (path / _LAUNCH_MODEL).is_file():
            for controller in runs.get("controllers") or []:
                merged["models"][controller] = str((path / _LAUNCH_MODEL).resolve())
    return merged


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
    blocks += _queue_estimate_blocks(ts, context, figures)
    return blocks


#: What the report says of the queues when no meter declared queue loops.
EXACT_QUEUE_NOTE = "exact queue count (no queue loops declared)"


def _queue_estimate_blocks(ts: pd.DataFrame, context: PlotContext, figures: Path) -> list[Block]:
    """How the controllers saw the ramps' queues: the loops' estimate against the truth per
    meter (a table and a figure), or the note that they read the exact count."""
    blocks: list[Block] = [Heading(3, "Queues from detectors")]
    meters = estimated_meters(ts)
    if not meters:
        blocks.append(Text(f"The controllers read the {EXACT_QUEUE_NOTE}."))
        return blocks
    errors = queue_estimate_errors(ts, context)
    frame = pd.DataFrame(
        {
            "intervals": [str(n) for n in errors["intervals"]],
            "p95 error (veh)": [cell(float(v), 1) for v in errors["p95_error_veh"]],
            "max error (veh)": [cell(float(v), 1) for v in errors["max_error_veh"]],
            "storage between the loops (veh)": [cell(float(v), 0) for v in errors["storage_veh"]],
            "p95 error (% of storage)": [
                cell(float(v), 1) for v in errors["p95_error_pct_of_storage"]
            ],
        },
        index=pd.Index(list(errors["meter"]), name="meter"),
    )
    blocks.append(Text(
        "The controllers read each of these meters' queue from its queue and passage loops "
        "(count balance corrected by the entrance loop's occupancy, rampnet.sim.queue_estimate); "
        "the metrics keep SUMO's exact counts. Error of the estimate against the true vehicles "
        "between the loops at the end of every interval of every run:"
    ))  # fmt: skip
    blocks.append(Table(frame, numeric=False))
    others = [m for m in dict.fromkeys(ts.loc[ts["element"] == "meter", "id"]) if m not in meters]
    if others:
        blocks.append(Text(f"Meters {', '.join(others)}: {EXACT_QUEUE_NOTE}."))
    path = save(queue_estimate_plot(ts, context), figures / "queue_estimate.png")
    caption = ("Queue estimated from the loops against the true vehicles between them, per "
               "meter (dotted: ±10 % of the storage between the loops)")  # fmt: skip
    blocks.append(Image(path, caption))
    return blocks


def _diagnosis_table(diagnosis: Diagnosis, controller: str) -> Table:
    """One MPC's errors: a row per model version and station (the pooled row last)."""
    errors = diagnosis.errors[diagnosis.errors["controller"] == controller]
    n = diagnosis.horizons[controller]
    rows = [
        [
            e.model_version,
            e.predicted_by,
            e.n_1step,
            cell(e.rmse_model_1step_pct, 2),
            cell(e.rmse_persistence_1step_pct, 2),
            e.better_1step,
            e.n_Nstep,
            cell(e.rmse_model_Nstep_pct, 2),
            cell(e.rmse_persistence_Nstep_pct, 2),
            e.better_Nstep,
        ]
        for e in errors.itertuples()
    ]
    columns = ["model version", "predicted by", "1-step: steps", "model 1-step RMSE (%)",
               "persistence 1-step RMSE (%)", "better 1-step", f"{n}-step: steps",
               f"model {n}-step RMSE (%)", f"persistence {n}-step RMSE (%)",
               f"better {n}-step"]  # fmt: skip
    frame = pd.DataFrame(rows, columns=columns, index=pd.Index(errors["station"], name="station"))
    return Table(frame.astype(str))


def diagnosis_sections(
    folder: Path, runs: dict[str, Any] | None, ts: pd.DataFrame | None, figures: Path
) -> list[Block]:
    """The closed-loop diagnosis of the folder's MPC controllers (none without one).

    Per MPC, per model version and station, the 1-step and N-step RMSE (%) of the model's
    predictions along the MPC's own run and of persistence's, and which is better
    (:func:`rampnet.results.diagnosis.diagnose_folder`), as a table; one figure of them all,
    drawn into ``figures``.

    Parameters
    ----------
    folder : Path
        The results folder (for the model files its ``runs.json`` names).
    runs : dict or None
        Its ``runs.json``; None: no section.
    ts : DataFrame or None
        Its ``timeseries.parquet``; None: no section.
    figures : Path
        Folder for the PNG file.
    """
    if ts is None or runs is None or not mpc_controllers(runs, ts):
        return []
    blocks: list[Block] = [
        Heading(2, DIAGNOSIS_HEADING),
        Text(
            "How well each MPC's model predicted the occupancy along the MPC's own run "
            "(analysis window, every seed pooled): the model of the run's model file applied "
            "to the recorded occupancies x(k) and inputs u(k) (the input it was identified on: "
            "applied rates or served flows), one step ahead and rolled out N steps (N the "
            "MPC's horizon), against persistence, which predicts x(k) by x(k−1) and x(k−N). "
            "RMSE over the same steps for both (occupancy %); 'better' is the smaller. Rows by "
            "the model version that planned the predicted step; a version without a model "
            "file is judged on the plan's own recorded predictions ('predicted by: plan')."
        ),
    ]
    try:
        diagnosis = diagnose_folder(folder, ts=ts, runs=runs)
    except RampnetError as exc:
        return [*blocks, Text(f"Not computed: {exc}")]
    for controller, n in diagnosis.horizons.items():
        blocks += [Heading(3, f"{controller} (N = {n})"), _diagnosis_table(diagnosis, controller)]
    if ALL_STATIONS in set(diagnosis.errors["station"]):
        blocks.append(Text(f"The row '{ALL_STATIONS}' pools every station's errors."))
    blocks += [Text(f"Note: {note}.") for note in diagnosis.notes]
    if not diagnosis.errors.empty:
        path = save(prediction_errors_plot(diagnosis.errors), figures / DIAGNOSIS_FIGURE)
        blocks.append(Image(path, "Prediction error (RMSE, occupancy %) of each MPC's model "
                                  "along its own run, 1 and N steps ahead, against persistence "
                                  "(hatched), per station"))  # fmt: skip
    return blocks
