"""``rampnet report``: a results folder as one self-contained HTML page and a markdown file.

For a ``rampnet compare`` folder and a ``rampnet launch`` folder alike: a verdict computed from the
figures (:mod:`rampnet.report.verdict`), the ramps' side (final backlog, mean ramp delay), the
study's three tables and the network totals as mean ± std over seeds
(:mod:`rampnet.results.tables`), with the study's published figures beside ours when the scenario is
``glendale`` (:mod:`rampnet.results.study_figures`), the figures drawn from the time series
(:mod:`rampnet.report.figures`), for a folder with an MPC the closed-loop diagnosis of its
model (:mod:`rampnet.results.diagnosis`), for a launch folder the distributed run's sections
(:mod:`rampnet.report.launch_sections`), the settings of ``runs.json``, the identified models of
``models/`` and the software versions the run recorded. Paths are shown relative to the results
folder.

Several folders of one scenario and control settings (``rampnet report A B … --out R``) make one
comparison of all their controllers (:func:`write_report`); a (controller, seed) run in two of
them is refused, naming both (:mod:`rampnet.results.merge`).
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from rampnet.common.errors import ConfigError
from rampnet.networks import cache_root
from rampnet.report.blocks import (
    Block,
    Code,
    Heading,
    Table,
    Text,
    cell,
    html_page,
    key_values,
    markdown_page,
)
from rampnet.report.figures import TIMESERIES, diagnosis_sections, figure_sections, merged_runs
from rampnet.report.launch_sections import is_launch_folder, launch_sections
from rampnet.report.learning import model_event_blocks
from rampnet.report.lineage import runs_lineage_blocks
from rampnet.report.verdict import METHOD, verdict
from rampnet.results import study_figures as study
from rampnet.results.frames import METER_COLUMNS, STATION_COLUMNS, SUMMARY_COLUMNS, upgrade_columns
from rampnet.results.merge import check_same_scenario, check_unique_runs
from rampnet.results.tables import (
    BASELINE,
    flow_gains,
    mean_std,
    mean_std_table,
    ramp_figures,
    totals_table,
)

__all__ = ["write_report"]

_AVERAGE = "Average"
#: Folder of the report's figures, under the report's folder.
FIGURES = "figures"


@dataclass(frozen=True)
class _Folder:
    """What a results folder holds, read and checked."""

    path: Path
    summary: pd.DataFrame
    stations: pd.DataFrame
    meters: pd.DataFrame
    runs: dict[str, Any] | None
    scenario: str | None
    timeseries: pd.DataFrame | None


#: Result columns an older rampnet did not write: a folder without them reads with them blank.
def _read_csv(path: Path, columns: list[str], ids: tuple[str, ...]) -> pd.DataFrame:
    """A result file, checked: every column of ``columns`` there and numeric (but ``ids``), or
    one of :data:`rampnet.results.frames.LATER_COLUMNS` missing and added blank (NaN), under
    today's names (:func:`rampnet.results.frames.upgrade_columns`)."""
    if not path.is_file():
        raise ConfigError(
            f"{path}: missing; a 'rampnet compare' results folder holds summary.csv, "
            f"stations.csv and meters.csv"
        )
    try:
        frame = pd.read_csv(path, dtype=dict.fromkeys(ids, str))
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise ConfigError(f"{path}: not a readable CSV file ({exc})") from None
    frame = upgrade_columns(frame, columns)
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ConfigError(f"{path}: missing columns {missing}")
    if frame.empty:
        raise ConfigError(f"{path}: no rows")
    for column in columns:
        if column not in ids and not pd.api.types.is_numeric_dtype(frame[column]):
            raise ConfigError(f"{path}: column {column!r} is not numeric")
    return frame


def _read_json(path: Path) -> dict[str, Any]:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not a readable JSON file ({exc})") from None
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: expected a JSON object, got {type(doc).__name__}")
    return doc


def _scenario_name(path: Path, runs: dict[str, Any] | None) -> str | None:
    """The scenario of ``runs.json``, else of the heading ``# <scenario>: …`` of tables.md."""
    if runs is not None and isinstance(runs.get("scenario"), str):
        return runs["scenario"]
    tables = path / "tables.md"
    if tables.is_file():
        first = tables.read_text(encoding="utf-8", errors="replace").partition("\n")[0]
        if first.startswith("# ") and ":" in first:
            return first[2:].partition(":")[0].strip()
    return None


def _load(path: Path) -> _Folder:
    if not path.is_dir():
        raise ConfigError(f"results folder {path} does not exist or is not a folder")
    runs = _read_json(path / "runs.json") if (path / "runs.json").is_file() else None
    return _Folder(
        path=path,
        summary=_read_csv(path / "summary.csv", SUMMARY_COLUMNS, ("controller",)),
        stations=_read_csv(path / "stations.csv", STATION_COLUMNS, ("controller", "station")),
        meters=_read_csv(path / "meters.csv", METER_COLUMNS, ("controller", "meter")),
        runs=runs,
        scenario=_scenario_name(path, runs),
        timeseries=_read_timeseries(path / TIMESERIES),
    )


def _read_timeseries(path: Path) -> pd.DataFrame | None:
    """The folder's time series, or None without one."""
    if not path.is_file():
        return None
    try:
        return pd.read_parquet(path)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: not a readable parquet file ({exc})") from None


def _with_study(table: pd.DataFrame, figures: study.StudyTable, digits: int, show: bool) -> Table:
    """Put the study's column beside each of our controllers it has figures for (if ``show``).

    Rows are matched by station or meter name; ``"–"`` where the study has no figure.
    """
    if not show:
        return Table(table, average_last=True)
    out = table.copy()
    added: list[str] = []
    for controller in table.columns:
        name = study.study_controller(controller)
        if name is None or name not in figures.values:
            continue
        column = f"study: {study.STUDY_CONTROLLERS[name]}"
        values = {**figures.values[name], _AVERAGE: figures.average[name]}
        cells = [f"{values[row]:.{digits}f}" if row in values else "–" for row in out.index]
        out.insert(out.columns.get_loc(controller) + 1, column, cells, allow_duplicates=True)
        added.append(column)
    return Table(out, tuple(added), average_last=True)


def _result_tables(folder: _Folder, show_study: bool) -> list[Block]:
    controllers = list(dict.fromkeys(folder.summary["controller"]))
    others = [c for c in controllers if c != BASELINE]
    occ = mean_std_table(folder.stations, "station", "occ_dev_pct", controllers, 2, _AVERAGE)
    green = mean_std_table(folder.meters, "meter", "green_share_pct", controllers, 1, _AVERAGE)
    blocks: list[Block] = [
        Heading(2, "Average deviation from the desired occupancy |occ − ô| per station (%)"),
        _with_study(occ, study.OCC_DEV_PCT, 2, show_study),
        Heading(2, "Average flow gain over no control per station (veh/h)"),
    ]
    if BASELINE in controllers and others:
        gains = mean_std_table(flow_gains(folder.stations), "station", "flow_gain_veh_h", others,
                               0, _AVERAGE)  # fmt: skip
        blocks += [
            Text("Gain of each seed over the no-control run of the same seed."),
            _with_study(gains, study.FLOW_GAIN_VEH_H, 0, show_study),
        ]
    else:
        blocks.append(Text(f"Not computed: it needs controller {BASELINE!r} and another one."))
    blocks += [
        Heading(2, "Average green share per meter (%)"),
        _with_study(green, study.GREEN_SHARE_PCT, 1, show_study),
        Heading(2, "Network totals over the analysis window"),
        Table(totals_table(folder.summary, controllers)),
    ]
    return blocks


def _relative(folder: Path, value: object) -> object:
    """A recorded path inside ``folder`` as a path relative to it; anything else unchanged."""
    if not isinstance(value, str) or not value:
        return value
    try:
        return Path(value).resolve().relative_to(folder.resolve()).as_posix()
    except (ValueError, OSError):
        return value


def _scenario_file(folder: Path, runs: dict[str, Any]) -> str:
    """The scenario file ``runs.json`` records, as the report shows it: ``bundled scenario
    <spec>`` for one rampnet built into its network cache (``<cache>/networks/<spec>-<key>/``),
    else its path relative to ``folder`` (``–`` when none is recorded)."""
    recorded, spec = runs.get("scenario_file"), runs.get("scenario")
    if not isinstance(recorded, str) or not recorded:
        return "–"
    path = Path(recorded)
    if isinstance(spec, str):
        built = path.parent.parent.name == "networks" and path.parent.name.startswith(
            f"{spec.replace(':', '_')}-"
        )
        if built or path.parent.parent == cache_root() / "networks":
            return f"bundled scenario {spec} (built in rampnet's network cache)"
    try:
        return Path(os.path.relpath(path.resolve(), folder.resolve())).as_posix()
    except (ValueError, OSError):  # another drive (Windows)
        return recorded


def _intro(folder: _Folder, show_study: bool, sources: Sequence[_Folder] = ()) -> list[Block]:
    controllers = list(dict.fromkeys(folder.summary["controller"]))
    seeds = sorted(set(folder.summary["seed"]))
    kind = "distributed run (rampnet launch)" if is_launch_folder(folder.path) else "comparison"
    where = "Paths below are relative to the results folder."
    if len(sources) > 1:
        kind = f"comparison of the runs of {len(sources)} results folders"
        where = ("Each folder's own sections follow under its name, with paths relative to "
                 "that folder.")  # fmt: skip
    blocks: list[Block] = [
        Heading(2, "Verdict"),
        *(Text(sentence) for sentence in verdict(folder.summary)),
        Text(METHOD),
        Text(f"A {kind} on scenario {folder.scenario or 'unknown'}: controllers "
             f"{', '.join(controllers)}; seeds {', '.join(map(str, seeds))}. {where}"),
    ]  # fmt: skip
    if len(sources) > 1:
        listed = "; ".join(f"{f.path}: {', '.join(dict.fromkeys(f.summary['controller']))}"
                           for f in sources)  # fmt: skip
        blocks.append(Text(f"Folders and their controllers: {listed}."))
    failures = (folder.runs or {}).get("failures") or []
    if failures:
        blocks.append(Text(f"{len(failures)} run(s) failed and are missing from the tables; "
                           "see the settings below."))  # fmt: skip
    blocks += _ramps(folder, controllers)
    blocks.append(Text("Cells are mean ± std over seeds (sample std; the mean alone for one "
                       "seed). An Average row averages over the stations or meters of each seed "
                       "first, so its spread is the spread over seeds."))  # fmt: skip
    if show_study:
        ran = {study.study_controller(c) for c in controllers}
        missing = [v for k, v in study.STUDY_CONTROLLERS.items() if k not in ran]
        text = (
            "Columns 'study: …' hold the study's published figures beside ours (its tables "
            f"{study.OCC_DEV_PCT.label}, {study.FLOW_GAIN_VEH_H.label} and "
            f"{study.GREEN_SHARE_PCT.label}: one run on the authors' SUMO model of the network, "
            "so no spread), matched by station and meter name; '–' where the study gives none. "
            "The study publishes no TTS or throughput."
        )
        if missing:
            text += f" It also reports {', '.join(missing)}, not run here."
        blocks.append(Text(text))
    if folder.runs is None:
        blocks.append(Text("No runs.json in the folder: the settings are not shown."))
    return blocks


def _ramps(folder: _Folder, controllers: list[str]) -> list[Block]:
    """The ramps' side at the top: vehicles still waiting to enter at the end, the waits per
    vehicle, the largest queue with its waiting vehicles, and from the time series the backlog
    at the metered ramps and their mean queue."""
    summary = folder.summary
    ramps = None if folder.timeseries is None else ramp_figures(folder.timeseries, {})
    columns: dict[str, list[str]] = {
        "insertion backlog at the end, network (veh)": [],
        "wait per vehicle, mean (s)": [],
        "wait p95 (s)": [],
        "over the wait limit (%)": [],
        "largest ramp queue incl. backlog (veh)": [],
        "ramp time per served vehicle (s)": [],
    }
    if ramps is not None:
        columns |= {"backlog at the metered ramps at the end (veh)": [],
                    "mean queue per metered ramp incl. backlog (veh)": []}  # fmt: skip
    for c in controllers:
        runs = summary[summary["controller"] == c]
        values = [
            mean_std(runs["backlog_end_veh"], 0),
            mean_std(runs["ramp_wait_mean_s"], 1),
            mean_std(runs["ramp_wait_p95_s"], 1),
            mean_std(runs["ramp_wait_over_limit_pct"], 2),
            mean_std(runs["max_ramp_queue_incl_backlog_veh"], 0),
            mean_std(runs["ramp_time_per_served_s"], 1),
        ]
        if ramps is not None:
            mine = ramps[ramps["controller"] == c]
            values += [mean_std(mine["final_backlog_veh"], 0),
                       mean_std(mine["mean_total_queue_veh"], 1)]  # fmt: skip
        for column, value in zip(columns.values(), values, strict=True):
            column.append(value)
    frame = pd.DataFrame(columns, index=pd.Index(controllers, name="controller"))
    return [
        Heading(2, "The ramps' side"),
        Text(
            "Vehicles still waiting to enter the network at the end of the analysis window "
            "(SUMO's insertion backlog: in the whole network, and at the metered ramps); each "
            "vehicle's wait at its meter, from wanting to join the ramp's queue (its planned "
            "departure when it departs there) to passing the meter, over the vehicles that "
            "passed a meter in the window, and the share of them over their meter's limit "
            "(vehicles still queued at the end are not counted: see the backlog); the largest "
            "queue of any metered ramp, on it plus waiting to enter; all time spent on metered "
            "ramps divided by the vehicles served (not a wait per vehicle: it counts the time "
            "of vehicles not yet served); and the mean vehicles per metered ramp on it or "
            "waiting to enter."
        ),
        Table(frame),
    ]


def _settings(folder: Path, runs: dict[str, Any]) -> list[Block]:
    blocks: list[Block] = [
        Heading(2, "Scenario and controller settings (runs.json)"),
        key_values({"scenario": runs.get("scenario", "–"),
                     "scenario file": _scenario_file(folder, runs),
                     "mode": runs.get("mode", "in-process (rampnet compare)")}, "setting"),
    ]  # fmt: skip
    if isinstance(runs.get("control"), dict):
        blocks += [Heading(3, "Control"), key_values(runs["control"], "setting")]
    models = runs.get("models") or {}
    controllers = runs.get("controllers") or []
    blocks += [
        Heading(3, "Controllers"),
        Table(pd.DataFrame({"model file": [_relative(folder, models.get(c, "–"))
                                           for c in controllers]},
                            index=pd.Index(controllers, name="controller")),
               numeric=False),
        Heading(3, "Runs"),
        key_values({"seeds": runs.get("seeds", []), "parallel jobs": runs.get("jobs", "–"),
                     "dither (veh/h)": runs.get("dither_veh_h", "–"),
                     "wall time of the comparison (s)": cell(runs.get("wall_s", "–"), 1)},
                    "setting"),
    ]  # fmt: skip
    per_run = runs.get("runs") or []
    if per_run:
        frame = pd.DataFrame(
            [[r.get("seed"), cell(r.get("wall_s"), 1), r.get("teleports"),
              len(r.get("law_notes") or []),
              "–" if r.get("sumo_warnings") is None else r["sumo_warnings"]] for r in per_run],
            index=pd.Index([r.get("controller") for r in per_run], name="controller"),
            columns=["seed", "wall time (s)", "teleports", "law notes", "SUMO warnings"],
        )  # fmt: skip
        blocks.append(Table(frame.astype(str)))
    failures = runs.get("failures") or []
    if failures:
        frame = pd.DataFrame(
            [[f.get("seed"), f.get("error")] for f in failures],
            index=pd.Index([f.get("controller") for f in failures], name="failed run"),
            columns=["seed", "error"],
        )
        blocks.append(Table(frame.astype(str), numeric=False))
    identification = runs.get("identification") or {}
    if identification:
        blocks.append(Heading(3, "Identification"))
        scalars = {k: v for k, v in identification.items() if not isinstance(v, dict)}
        if scalars:
            blocks.append(key_values(scalars, "training"))
        for kind, entry in identification.items():
            if isinstance(entry, dict):
                fields = {k: _relative(folder, v) for k, v in entry.items() if k != "validation"}
                blocks += [Text(f"{kind} model:"), key_values(fields, "field")]
                if "validation" in entry:
                    blocks.append(Code(str(entry["validation"])))
    return blocks


def _models(path: Path) -> list[Block]:
    # a model's validation record (<stem>.validation.json) lies beside it: not a model
    files = sorted(f for f in (path / "models").glob("*.json")
                   if not f.name.endswith(".validation.json"))  # fmt: skip
    if not files:
        return []
    rows, names = [], []
    for file in files:
        doc = _read_json(file)
        kind = doc.get("kind", "–")
        if kind == "sindyc":
            coefficients = (doc.get("sindyc") or {}).get("coefficients") or []
            terms = f"{sum(1 for row in coefficients for v in row if v != 0)} nonzero"
        else:
            terms = "linear (A, B, c)"
        validation = doc.get("validation") or {}
        verdict = ("accepted" if validation.get("accepted") else "rejected") if validation else "–"
        rows.append([kind, len(doc.get("station_ids") or []), len(doc.get("meter_ids") or []),
                     terms, verdict])  # fmt: skip
        names.append(file.relative_to(path).as_posix())
    frame = pd.DataFrame(
        rows,
        index=pd.Index(names, name="model file"),
        columns=["kind", "stations", "meters", "coefficients", "validation"],
    )
    return [Heading(2, "Identified models (models/)"), Table(frame.astype(str), numeric=False)]


def _versions(runs: dict[str, Any] | None) -> list[Block]:
    recorded = (runs or {}).get("versions")
    if not isinstance(recorded, dict) or not recorded:
        return [Heading(2, "Software versions"),
                Text("runs.json records no software versions (the rampnet that wrote this "
                     "folder did not record them).")]  # fmt: skip
    frame = pd.DataFrame({"version": [str(v) for v in recorded.values()]},
                         index=pd.Index(list(recorded), name="package"))  # fmt: skip
    return [Heading(2, "Software versions"), Text("Of the run, as runs.json records them."),
            Table(frame, numeric=False)]  # fmt: skip


def _merge(folders: Sequence[_Folder]) -> _Folder:
    """The folders' runs as one folder's: their tables and time series concatenated, one
    ``runs.json`` for the figures (:func:`rampnet.report.figures.merged_runs`).

    Raises
    ------
    ConfigError
        If the folders ran different scenarios or control settings, or a (controller, seed)
        run is in two of them; the message names both folders.
    """
    check_same_scenario([(f.path, f.scenario, (f.runs or {}).get("control")) for f in folders])
    check_unique_runs([(f.path, f.summary) for f in folders])
    series = [f.timeseries for f in folders if f.timeseries is not None]
    return _Folder(
        path=folders[0].path,
        summary=pd.concat([f.summary for f in folders], ignore_index=True),
        stations=pd.concat([f.stations for f in folders], ignore_index=True),
        meters=pd.concat([f.meters for f in folders], ignore_index=True),
        runs=merged_runs([(f.path, f.runs) for f in folders]),
        scenario=next((f.scenario for f in folders if f.scenario is not None), None),
        timeseries=pd.concat(series, ignore_index=True) if series else None,
    )


def _folder_sections(folder: _Folder, figures: Path) -> list[Block]:
    """What one folder holds beside its runs' figures: diagnosis, learning, the distributed
    run, settings, models, lineage and versions."""
    launch = launch_sections(folder.path, figures) if is_launch_folder(folder.path) else []
    return [
        *diagnosis_sections(folder.path, folder.runs, folder.timeseries, figures),
        *model_event_blocks(folder.path),
        *launch,
        *(_settings(folder.path, folder.runs) if folder.runs is not None else []),
        *_models(folder.path),
        *runs_lineage_blocks(folder.path, folder.runs),
        *_versions(folder.runs),
    ]


def _tag(index: int, path: Path) -> str:
    """A figures subfolder for the ``index``-th folder: its number and name, filename-safe."""
    name = re.sub(r"[^\w.+-]", "_", path.name) or "folder"
    return f"{index + 1}_{name}"


def _document(folders: Sequence[_Folder], out: Path) -> tuple[str, list[Block]]:
    merged = folders[0] if len(folders) == 1 else _merge(folders)
    show_study = merged.scenario == study.STUDY_SCENARIO
    figures = out / FIGURES
    if len(folders) == 1:
        title = f"rampnet report: {merged.scenario or merged.path.name}"
        own = _folder_sections(merged, figures)
    else:
        title = f"rampnet report: {merged.scenario or 'unknown scenario'}, {len(folders)} folders"
        own = []
        for i, folder in enumerate(folders):
            own += [Heading(2, f"Folder {i + 1}: {folder.path}"),
                    *_folder_sections(folder, figures / _tag(i, folder.path))]  # fmt: skip
    blocks = [
        *_intro(merged, show_study, folders),
        *_result_tables(merged, show_study),
        *figure_sections(merged.path, merged.runs, merged.timeseries, figures),
        *own,
    ]
    return title, blocks


def write_report(results_dir: Path | Sequence[Path], out: Path | None = None) -> tuple[Path, Path]:
    """Write ``report.html`` (self-contained: plots inlined) and ``report.md`` for a folder, or
    one comparison of the runs of several.

    Parameters
    ----------
    results_dir : Path or sequence of Path
        A ``rampnet compare`` or ``rampnet launch`` results folder, or several of the same
        scenario and control settings: the verdict, tables and figures then compare all their
        controllers together, and each folder's own sections (diagnosis, distributed run,
        settings, models, lineage, versions) follow under its name, its figures in
        ``figures/<n>_<folder name>/``. ``summary.csv``, ``stations.csv`` and ``meters.csv``
        are required; ``runs.json``, ``timeseries.parquet``, ``models/`` and a launch folder's
        ``distributed.json``, ``coordinator/`` and ``fault_report.json`` are optional (their
        sections are left out when absent).
    out : Path, optional
        Folder for the two files (created); default ``results_dir`` for one folder, required
        for several. The figures are drawn into its ``figures/``; the markdown links them by
        paths relative to it.

    Returns
    -------
    tuple of Path
        The HTML and the markdown file.

    Raises
    ------
    ConfigError
        The folder is missing, or a required file is missing or unreadable, or a present
        ``runs.json``, model file, ``distributed.json``, solve log or fault report is not
        readable; the message names the file. With several folders: ``out`` is not given, a
        folder is given twice, two folders ran different scenarios or control settings, or a
        (controller, seed) run is in two of them (the message names both folders).
    """
    dirs = [Path(results_dir)] if isinstance(results_dir, (str, Path)) else \
        [Path(p) for p in results_dir]  # fmt: skip
    if not dirs:
        raise ConfigError("no results folder given")
    if len(dirs) > 1 and out is None:
        raise ConfigError(f"a report of {len(dirs)} folders needs a folder to write it to "
                          "(--out)")  # fmt: skip
    resolved = [p.resolve() for p in dirs]
    for i, path in enumerate(resolved):
        if path in resolved[:i]:
            raise ConfigError(f"results folder {str(dirs[i])!r} is given twice")
    folders = [_load(p) for p in dirs]
    out = dirs[0] if out is None else Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create the report folder {out}: {exc}") from None
    title, blocks = _document(folders, out)
    html_path, md_path = out / "report.html", out / "report.md"
    html_path.write_text(html_page(title, blocks), encoding="utf-8")
    md_path.write_text(markdown_page(title, blocks, out), encoding="utf-8")
    return html_path, md_path
