"""Save and load identified models as JSON.

File layout (schema ``rampnet.model``, version 1)::

    {"schema": "rampnet.model", "schema_version": 1, "kind": "sindyc" | "dmdc",
     "station_ids": [...], "meter_ids": [...], "scenario": ..., "interval_s": ...,
     "config": {...},
     "sindyc": {"u_scale": s, "variables": [...], "feature_names": [...],
                "features": [[[var, power], ...], ...],   # sparse exponents per feature
                "coefficients": [[...], ...]},           # (n, F)
     "dmdc": {"a": [[...]], "b": [[...]], "c": [...]},  # b in % per veh/h
     "fit_info": {...}, "provenance": {...}, "targets": [...] | null,
     "validation": {...} | null}

Floats are written with Python's shortest round-trip representation, so a loaded model has the
same coefficients bit for bit and, since it is rebuilt through the same constructor, the same
``predict`` and ``jacobians``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from rampnet.common.errors import ConfigError, ModelError
from rampnet.coordinator.identification.dmdc import DMDcConfig, DMDcModel
from rampnet.coordinator.identification.sindyc import SINDYcConfig, SINDYcModel, variable_names
from rampnet.coordinator.identification.targets import StationTarget, targets_from_dicts
from rampnet.coordinator.identification.validation import ValidationReport

if TYPE_CHECKING:
    from rampnet.common.scenario import Scenario

__all__ = [
    "MODEL_SCHEMA",
    "MODEL_SCHEMA_VERSION",
    "SavedModel",
    "json_ready",
    "load_model",
    "read_model_file",
    "save_model",
    "station_targets",
    "update_provenance",
]

MODEL_SCHEMA = "rampnet.model"
MODEL_SCHEMA_VERSION = 1
_KINDS = ("sindyc", "dmdc")


def json_ready(value: Any) -> Any:
    """Replace NaN / inf by None and numpy scalars and arrays by Python ones, recursively."""
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def _sparse_features(powers: np.ndarray) -> list[list[list[int]]]:
    return [[[int(k), int(row[k])] for k in np.flatnonzero(row)] for row in powers]


def save_model(
    model: SINDYcModel | DMDcModel,
    path: str | Path,
    *,
    targets: Sequence[StationTarget] | None = None,
    validation: ValidationReport | Mapping[str, Any] | None = None,
    provenance: Mapping[str, Any] | None = None,
) -> Path:
    """Write ``model`` (and what it came with) to a JSON file.

    Parameters
    ----------
    model : SINDYcModel or DMDcModel
    path : str or Path
        Destination (parent directories created).
    targets : sequence of StationTarget, optional
        Per-station target occupancies.
    validation : ValidationReport or mapping, optional
        Held-out validation figures.
    provenance : mapping, optional
        Data files, seeds, controllers (e.g. :meth:`Dataset.provenance`).

    Returns
    -------
    Path
    """
    doc: dict[str, Any] = {
        "schema": MODEL_SCHEMA,
        "schema_version": MODEL_SCHEMA_VERSION,
        "kind": model.kind,
        "station_ids": list(model.station_ids),
        "meter_ids": list(model.meter_ids),
        "scenario": model.scenario,
        "interval_s": model.interval_s,
        "config": model.config.to_dict(),
    }
    if isinstance(model, SINDYcModel):
        doc["sindyc"] = {
            "u_scale": model.u_scale,
            "variables": list(model.variable_names),
            "feature_names": list(model.feature_names),
            "features": _sparse_features(model.powers),
            "coefficients": model.coefficients.tolist(),
        }
    elif isinstance(model, DMDcModel):
        doc["dmdc"] = {"a": model.a.tolist(), "b": model.b.tolist(), "c": model.c.tolist()}
    else:
        raise ModelError(f"cannot save a {type(model).__name__}: only SINDYc and DMDc models")
    if validation is not None and isinstance(validation, ValidationReport):
        validation = validation.to_dict()
    doc["fit_info"] = json_ready(dict(model.fit_info))
    doc["provenance"] = json_ready(dict(provenance or {}))
    doc["targets"] = None if targets is None else [json_ready(t.to_dict()) for t in targets]
    doc["validation"] = None if validation is None else json_ready(dict(validation))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    return path


def update_provenance(path: str | Path, entries: Mapping[str, Any]) -> Path:
    """Add ``entries`` to the ``provenance`` of the model file ``path`` (existing keys replaced).

    The rest of the file is left as it is: the JSON is read and written back (floats round-trip
    exactly), so the model loads with the same coefficients bit for bit.

    Parameters
    ----------
    path : str or Path
        A model file written by :func:`save_model`.
    entries : mapping of str to JSON-ready values
        E.g. ``{"lineage": [...]}`` (NaN and inf are written as null, :func:`json_ready`).

    Returns
    -------
    Path
        The file rewritten.

    Raises
    ------
    ModelError
        If the file is missing, not JSON or not a model file of this schema.
    """
    path = Path(path)
    where = f"model file {str(path)!r}"
    if not path.is_file():
        raise ModelError(f"{where} does not exist")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ModelError(f"{where} is not valid JSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("schema") != MODEL_SCHEMA:
        raise ModelError(f"{where} is not a {MODEL_SCHEMA!r} file")
    provenance = doc.get("provenance")
    doc["provenance"] = {**(provenance if isinstance(provenance, dict) else {}),
                         **json_ready(dict(entries))}  # fmt: skip
    path.write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    return path


@dataclass(frozen=True)
class SavedModel:
    """Everything a model file holds.

    Attributes
    ----------
    model : SINDYcModel or DMDcModel
    targets : tuple of StationTarget or None
    validation : dict or None
        :meth:`ValidationReport.to_dict` as saved.
    provenance : dict
    path : Path
    """

    model: SINDYcModel | DMDcModel
    targets: tuple[StationTarget, ...] | None
    validation: dict[str, Any] | None
    provenance: dict[str, Any]
    path: Path

    @property
    def accepted(self) -> bool:
        """True when the file carries a validation that accepted the model."""
        return bool(self.validation and self.validation.get("accepted"))


def _field(doc: Mapping[str, Any], key: str, where: str) -> Any:
    if not isinstance(doc, Mapping):
        raise ModelError(f"{where} must be a JSON object")
    if key not in doc:
        raise ModelError(f"{where}: missing field {key!r}")
    return doc[key]


def _matrix(value: Any, where: str, shape: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ModelError(f"{where} must be a numeric array") from None
    if arr.shape != shape:
        raise ModelError(f"{where} has shape {arr.shape}, expected {shape}")
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{where} contains non-finite values")
    return arr


def _ids(value: Any, where: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not value or not all(isinstance(v, str) and v for v in value):
        raise ModelError(f"{where} must be a non-empty list of ids, got {value!r}")
    return tuple(value)


_Config = TypeVar("_Config", SINDYcConfig, DMDcConfig)


def _config(cls: type[_Config], raw: Any, where: str) -> _Config:
    try:
        return cls.from_dict(raw)
    except (ConfigError, TypeError, AttributeError) as exc:
        raise ModelError(f"{where}: field 'config' is invalid: {exc}") from None


def _build(doc: Mapping[str, Any], where: str) -> SINDYcModel | DMDcModel:
    kind = _field(doc, "kind", where)
    if kind not in _KINDS:
        raise ModelError(f"{where}: field 'kind' is {kind!r}, expected one of {_KINDS}")
    stations = _ids(_field(doc, "station_ids", where), f"{where}: field 'station_ids'")
    meters = _ids(_field(doc, "meter_ids", where), f"{where}: field 'meter_ids'")
    n, m = len(stations), len(meters)
    scenario = doc.get("scenario")
    interval = doc.get("interval_s")
    if interval is not None and not isinstance(interval, (int, float)):
        raise ModelError(f"{where}: field 'interval_s' must be a number, got {interval!r}")
    config_raw = _field(doc, "config", where)
    fit_info = doc.get("fit_info") or {}
    body = _field(doc, kind, where)
    sub = f"{where}: field '{kind}'"
    if kind == "sindyc":
        config = _config(SINDYcConfig, config_raw, where)
        features = _field(body, "features", sub)
        if not isinstance(features, list):
            raise ModelError(f"{sub}.features must be a list")
        coefficients = _matrix(
            _field(body, "coefficients", sub), f"{sub}.coefficients", (n, len(features))
        )
        powers = np.zeros((len(features), n + m), dtype=np.int64)
        for j, feat in enumerate(features):
            try:
                for var, power in feat:
                    if not (isinstance(var, int) and isinstance(power, int)) or not (
                        0 <= var < n + m and power > 0
                    ):
                        raise ValueError
                    powers[j, var] = power
            except (TypeError, ValueError):
                raise ModelError(
                    f"{sub}.features[{j}] must be [[variable index < {n + m}, power > 0], ...], "
                    f"got {feat!r}"
                ) from None
        u_scale = _field(body, "u_scale", sub)
        if not isinstance(u_scale, (int, float)) or isinstance(u_scale, bool):
            raise ModelError(f"{sub}.u_scale must be a number, got {u_scale!r}")
        variables = body.get("variables")
        if variables is not None and list(variables) != list(variable_names(stations, meters)):
            raise ModelError(
                f"{sub}.variables {variables!r} do not match the station and meter ids"
            )
        return SINDYcModel(
            station_ids=stations,
            meter_ids=meters,
            coefficients=coefficients,
            powers=powers,
            u_scale=float(u_scale),
            config=config,
            interval_s=interval,
            scenario=scenario,
            fit_info=fit_info,
        )
    return DMDcModel(
        station_ids=stations,
        meter_ids=meters,
        a=_matrix(_field(body, "a", sub), f"{sub}.a", (n, n)),
        b=_matrix(_field(body, "b", sub), f"{sub}.b", (n, m)),
        c=_matrix(_field(body, "c", sub), f"{sub}.c", (n,)),
        config=_config(DMDcConfig, config_raw, where),
        interval_s=interval,
        scenario=scenario,
        fit_info=fit_info,
    )


def read_model_file(
    path: str | Path,
    *,
    expect_stations: Sequence[str] | None = None,
    expect_meters: Sequence[str] | None = None,
    expect_kind: str | None = None,
    expect_interval_s: float | None = None,
) -> SavedModel:
    """Read a model file written by :func:`save_model`.

    Parameters
    ----------
    path : str or Path
    expect_stations, expect_meters : sequence of str, optional
        The caller's stations and meters, in its order; a file over others (or in another
        order) is rejected.
    expect_kind : {"sindyc", "dmdc"}, optional
    expect_interval_s : float, optional
        The caller's control interval (s): a model predicts one step of its own ``interval_s``,
        so a file of another interval (or of none) is rejected.

    Returns
    -------
    SavedModel

    Raises
    ------
    ModelError
        If the file is missing, not JSON, of another schema or version, misses a field, has
        wrong shapes, or does not match the expectations (the message names the field).
    """
    path = Path(path)
    where = f"model file {str(path)!r}"
    if not path.is_file():
        raise ModelError(f"{where} does not exist")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ModelError(f"{where} is not valid JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise ModelError(f"{where} must hold a JSON object")
    if doc.get("schema") != MODEL_SCHEMA:
        raise ModelError(
            f"{where}: field 'schema' is {doc.get('schema')!r}, expected {MODEL_SCHEMA!r}"
        )
    if doc.get("schema_version") != MODEL_SCHEMA_VERSION:
        raise ModelError(
            f"{where}: field 'schema_version' is {doc.get('schema_version')!r}, "
            f"this version reads {MODEL_SCHEMA_VERSION}"
        )
    if expect_kind is not None and doc.get("kind") != expect_kind:
        raise ModelError(f"{where}: field 'kind' is {doc.get('kind')!r}, expected {expect_kind!r}")
    model = _build(doc, where)
    for name, expected, actual in (
        ("station_ids", expect_stations, model.station_ids),
        ("meter_ids", expect_meters, model.meter_ids),
    ):
        if expected is not None and tuple(expected) != actual:
            raise ModelError(
                f"{where}: field {name!r} is {list(actual)}, but the caller expects "
                f"{list(expected)}"
            )
    if expect_interval_s is not None and model.interval_s != expect_interval_s:
        raise ModelError(
            f"{where}: field 'interval_s' is {model.interval_s!r} s, but the scenario's control "
            f"interval is {expect_interval_s!r} s (a model predicts one step of its own interval)"
        )
    raw_targets = doc.get("targets")
    targets = None
    if raw_targets is not None:
        if not isinstance(raw_targets, list):
            raise ModelError(f"{where}: field 'targets' must be a list")
        targets = targets_from_dicts(raw_targets)
        if tuple(t.station_id for t in targets) != model.station_ids:
            raise ModelError(
                f"{where}: field 'targets' covers stations "
                f"{[t.station_id for t in targets]}, not the model's "
                f"{list(model.station_ids)}"
            )
    validation = doc.get("validation")
    if validation is not None and not isinstance(validation, dict):
        raise ModelError(f"{where}: field 'validation' must be an object")
    provenance = doc.get("provenance") or {}
    return SavedModel(model, targets, validation, dict(provenance), path)


def load_model(
    path: str | Path,
    *,
    expect_stations: Sequence[str] | None = None,
    expect_meters: Sequence[str] | None = None,
    expect_kind: str | None = None,
    expect_interval_s: float | None = None,
    require_accepted: bool = False,
) -> SINDYcModel | DMDcModel:
    """Restore a saved model (same predictions and Jacobians, bit for bit).

    Parameters
    ----------
    path, expect_stations, expect_meters, expect_kind, expect_interval_s
        See :func:`read_model_file`.
    require_accepted : bool
        Also reject a file whose saved validation did not accept the model (or has none).

    Returns
    -------
    SINDYcModel or DMDcModel

    Raises
    ------
    ModelError
    """
    saved = read_model_file(
        path,
        expect_stations=expect_stations,
        expect_meters=expect_meters,
        expect_kind=expect_kind,
        expect_interval_s=expect_interval_s,
    )
    if require_accepted and not saved.accepted:
        reasons = (saved.validation or {}).get("reasons") or ["no validation in the file"]
        raise ModelError(
            f"model file {str(saved.path)!r} was not accepted by validation: "
            + "; ".join(map(str, reasons))
        )
    return saved.model


def station_targets(
    scenario: Scenario, model_path: str | Path | None = None, *, saved: SavedModel | None = None
) -> np.ndarray:
    """Each station's target occupancy (%) under the scenario's ``target`` setting.

    Parameters
    ----------
    scenario : Scenario
    model_path : path, optional
        For ``target = "auto"`` without a ``targets_file``: take the targets saved with this
        model (an MPC's own).
    saved : SavedModel, optional
        The model file ``model_path`` already read (:func:`read_model_file`, against the
        scenario's stations): without a ``targets_file`` its targets are taken and no file is
        read here, so that a run reads its model file once.

    Returns
    -------
    ndarray, shape (n,)
        ``target_occupancy_pct`` everywhere for ``target = "fixed"``; else the saved targets
        (whose estimation already fell back to the configured ô where data were insufficient).

    Raises
    ------
    ModelError
        If ``auto`` has no file to read, or the file has no targets or other stations.
    """
    control = scenario.control
    n = len(scenario.station_ids)
    if control.target != "auto":
        return np.full(n, control.target_occupancy_pct)
    if control.targets_file is None and saved is not None:
        path: str | Path | None = saved.path
        if tuple(saved.model.station_ids) != tuple(scenario.station_ids):
            raise ModelError(
                f"model file {str(path)!r}: field 'station_ids' is "
                f"{list(saved.model.station_ids)}, but the caller expects "
                f"{list(scenario.station_ids)}"
            )
    else:
        path = control.targets_file or model_path
        if path is None:
            raise ModelError(
                f'scenario {scenario.name!r} has target = "auto" but no targets_file (and the '
                f"controller has no model file to take targets from)"
            )
        saved = read_model_file(path, expect_stations=scenario.station_ids)
    if saved.targets is None:
        raise ModelError(f"model file {str(path)!r} holds no per-station targets")
    return np.array([t.target_pct for t in saved.targets], dtype=float)
