"""A learned model's lineage as report blocks and as text.

``rampnet learn`` (:mod:`rampnet.train.learn`) records in every model file it writes, under
``provenance.lineage``, one entry per identification round the model's data came from: the
round's controller (ALINEA for round 0, then the MPC on the previous round's model), its seeds
(fitted on and held out), dither (veh/h), input kind, weight in the model's pooled fit, results
folder, and the validation figures of that round's model on its held-out runs (1-step and N-step
RMSE of the model and of persistence, %). This module reads that list back and renders it: as a
table (:func:`lineage_frame`), as markdown text (:func:`lineage_text`, what ``rampnet identify``
prints) and as report blocks (:func:`lineage_blocks`; :func:`runs_lineage_blocks` for every model
file a results folder's ``runs.json`` names, the report's section).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from rampnet.common.errors import ConfigError
from rampnet.report.blocks import Block, Heading, Table, Text, cell
from rampnet.results.tables import markdown_table

__all__ = [
    "lineage_blocks",
    "lineage_frame",
    "lineage_text",
    "read_lineage",
    "runs_lineage_blocks",
]


def read_lineage(path: str | Path) -> list[dict[str, Any]] | None:
    """The lineage a model file records (``provenance.lineage``), or None if it records none.

    Parameters
    ----------
    path : str or Path
        A model JSON file (:func:`rampnet.coordinator.identification.model_io.save_model`).

    Returns
    -------
    list of dict or None
        One entry per round, in round order.

    Raises
    ------
    ConfigError
        If the file is missing, not readable JSON, or its lineage is not a list of objects (the
        message names the file).
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"model file {str(path)!r}: not a readable JSON file ({exc})") from None
    provenance = doc.get("provenance") if isinstance(doc, dict) else None
    lineage = provenance.get("lineage") if isinstance(provenance, dict) else None
    if lineage is None:
        return None
    if not isinstance(lineage, list) or not all(isinstance(e, dict) for e in lineage):
        raise ConfigError(f"model file {str(path)!r}: provenance.lineage must be a list of objects")
    return lineage


def _seeds(value: object) -> str:
    return ",".join(map(str, value)) if isinstance(value, list) and value else "–"


def _error(entry: Mapping[str, Any], part: str, key: str) -> str:
    figures = entry.get(part)
    value = figures.get(key) if isinstance(figures, dict) else None
    return cell(float(value), 3) if isinstance(value, (int, float)) else "–"


def lineage_frame(lineage: Sequence[Mapping[str, Any]], folder: Path | None = None) -> pd.DataFrame:
    """The lineage as a table, one row per round (index ``round``).

    Parameters
    ----------
    lineage : sequence of mapping
        :func:`read_lineage`'s entries.
    folder : Path, optional
        Show recorded paths inside this folder relative to it.

    Returns
    -------
    DataFrame
        Columns: the round's controller, fit and held-out seeds, dither (veh/h), input kind,
        weight, results folder, the round model's 1-step and N-step RMSE on the round's
        held-out runs with persistence's beside them (%), its N-step RMSE on ALINEA's held-out
        runs (%), and whether its validation accepted it. Every cell is text.
    """
    horizon = next((int(e["holdout"]["horizon"]) for e in lineage
                    if isinstance(e.get("holdout"), dict)
                    and isinstance(e["holdout"].get("horizon"), int)), None)  # fmt: skip
    n = f"{horizon}-step" if horizon else "N-step"
    rows = []
    for entry in lineage:
        accepted = entry.get("accepted")
        rows.append({
            "controller": cell(entry.get("controller")),
            "fit seeds": _seeds(entry.get("fit_seeds")),
            "held-out seeds": _seeds(entry.get("holdout_seeds")),
            "dither (veh/h)": cell(entry.get("dither_veh_h")),
            "input": cell(entry.get("input_kind")),
            "weight": cell(entry.get("weight")),
            "results folder": cell(_relative(folder, entry.get("results_folder"))),
            "1-step RMSE (%)": _error(entry, "holdout", "one_step_pct"),
            "persistence 1-step (%)": _error(entry, "holdout", "persistence_one_step_pct"),
            f"{n} RMSE (%)": _error(entry, "holdout", "n_step_pct"),
            f"persistence {n} (%)": _error(entry, "holdout", "persistence_n_step_pct"),
            f"{n} RMSE on ALINEA's held-out runs (%)": _error(entry, "alinea_holdout",
                                                               "n_step_pct"),
            "accepted": "–" if accepted is None else ("yes" if accepted else "no"),
        })  # fmt: skip
    index = pd.Index([str(e.get("round", i)) for i, e in enumerate(lineage)], name="round")
    return pd.DataFrame(rows, index=index)


def lineage_text(lineage: Sequence[Mapping[str, Any]]) -> str:
    """The lineage as a markdown table, for a terminal (``rampnet identify``)."""
    frame = lineage_frame(lineage)
    rows = [[label, *cells] for label, cells in frame.iterrows()]
    return markdown_table(rows, [frame.index.name, *frame.columns])


def _relative(folder: Path | None, value: object) -> object:
    if folder is None or not isinstance(value, str) or not value:
        return value
    try:
        return Path(value).resolve().relative_to(folder.resolve()).as_posix()
    except (ValueError, OSError):
        return value


_EXPLAINED = (
    "The identification rounds the model's data came from (rampnet learn): round 0 ALINEA with "
    "dither, each later round the MPC on the previous round's model with dither around its "
    "plans, on fresh seeds. The data of all rounds was pooled with the weights shown. Errors "
    "are open-loop rollout RMSE, mean over stations, of each round's model on that round's "
    "held-out runs (persistence: x(k+l) = x(k)), and on the held-out ALINEA runs of round 0."
)


def lineage_blocks(model_path: str | Path, folder: Path | None = None) -> list[Block]:
    """Report blocks of a model file's lineage: a heading, a sentence and the table.

    Parameters
    ----------
    model_path : str or Path
        A model JSON file.
    folder : Path, optional
        The results folder of the report: paths inside it are shown relative to it.

    Returns
    -------
    list of Block
        Empty when the file records no lineage.

    Raises
    ------
    ConfigError
        If the file is not readable (:func:`read_lineage`).
    """
    path = Path(model_path)
    lineage = read_lineage(path)
    if not lineage:
        return []
    return [
        Heading(3, f"Lineage of {_relative(folder, str(path))}"),
        Text(_EXPLAINED),
        Table(lineage_frame(lineage, folder), numeric=False),
    ]


def _model_file(folder: Path, value: object) -> Path | None:
    """A model path recorded in runs.json as a file: as recorded, else inside ``folder``."""
    if not isinstance(value, str) or not value or value == "None":
        return None
    path = Path(value)
    if not path.is_absolute() and not path.exists() and (folder / path).exists():
        return folder / path
    return path


def runs_lineage_blocks(folder: Path, runs: Mapping[str, Any] | None) -> list[Block]:
    """The lineage of every model file a results folder's ``runs.json`` names (``models``).

    Parameters
    ----------
    folder : Path
        The results folder.
    runs : mapping or None
        Its ``runs.json`` (None: no section).

    Returns
    -------
    list of Block
        A section with each model's lineage (a sentence for a named file that is gone); empty
        when no named model records a lineage.

    Raises
    ------
    ConfigError
        If a named model file exists but is not readable.
    """
    models = (runs or {}).get("models")
    if not isinstance(models, dict):
        return []
    blocks: list[Block] = []
    for label, value in models.items():
        path = _model_file(folder, value)
        if path is None:
            continue
        if not path.is_file():
            blocks.append(Text(f"The model file of {label} ({value}) is gone: its lineage, if "
                               "any, is not shown."))  # fmt: skip
            continue
        mine = lineage_blocks(path, folder)
        if mine:
            blocks += [Text(f"Controller {label}:"), *mine]
    if not any(isinstance(b, Table) for b in blocks):
        return []
    return [Heading(2, "Model lineage (rampnet learn)"), *blocks]
