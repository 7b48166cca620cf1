"""How well an MPC's model predicted the traffic along the MPC's own closed loop.

Pure functions over a results folder: its time series (``timeseries.parquet``) and the model
files its ``runs.json`` names; nothing is simulated. For every MPC controller of the folder, per
station and per model version, the model's 1-step and N-step prediction errors against those of
persistence, the forecast that nothing changes.

Conventions (those of :func:`rampnet.results.frames.timeseries_frame` and
:mod:`rampnet.coordinator.identification.dataset`): row k of a station holds its occupancy
x(k) (%), averaged over control interval k; row k of a meter holds the rate applied *during*
interval k (veh/h) and the vehicles it served then. The model is x(k+1) = F(x(k), u(k)) with
u(k) the input over interval k + 1, so for the predicted row k:

* 1-step: x̂(k) = F(x(k-1), u(k-1)), u(k-1) read on row k;
* N-step: F rolled out N times from x(k-N) on the recorded inputs of rows k-N+1 … k;
* persistence: x(k-1) (1-step) and x(k-N) (N-step).

What u is follows the model file's ``fit_info["input_kind"]``: the applied rate (``"rate"``, the
default) or the served flow ``discharged_veh * 3600 / T`` (``"served"``, T the interval in s);
i.e. the model is judged on the input it was identified on. (The ``rampnet`` preset feeds its
model the served flow its ramp-queue model predicts, the ``study`` preset the rate; the MPC's own
plan predictions, ``mpc_pred1_pct`` / ``mpc_predN_pct``, are reported beside as ``plan``.)

Model versions: a time series of an MPC that learns in the loop has a column ``model_version``
(on its network rows, from the solver record), the version that made the plan which ran each
step (so the version of row k is the one whose 1-step prediction row k is). Errors are grouped
by the version recorded on the predicted row; steps without one (no model planned them) are
left out. Without the column, or with it blank throughout (a model that does not learn), every
row is version ``"0"``, the run's model file (``runs.json`` ``models``). A later version's
model file is looked up in ``runs.json`` under ``model_versions`` (``{controller: {version:
file}}``); a version without a readable file is judged on the plan's own recorded predictions
instead (``predicted_by = "plan"``).

N is the MPC's horizon: read from the recorded plan predictions (the N-step column starts N - 1
steps after the 1-step one), else from a distributed run's ``coordinator/mpc_config.json``, else
:data:`DEFAULT_HORIZON`. Only predicted rows of the analysis window (k >= 0) count; every error
of a group is over the same rows for the model and for persistence.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rampnet.common.errors import ConfigError, RampnetError
from rampnet.coordinator.model import DynamicsModel

__all__ = [
    "ALL_STATIONS",
    "DEFAULT_HORIZON",
    "ERROR_COLUMNS",
    "PREDICTION_COLUMNS",
    "Diagnosis",
    "VersionModel",
    "closed_loop_predictions",
    "diagnose",
    "diagnose_folder",
    "mpc_controllers",
    "mpc_horizon",
    "prediction_errors",
    "version_models",
]

#: N of the N-step errors when the folder records no MPC horizon (MPCConfig's default).
DEFAULT_HORIZON = 4
#: The ``station`` of the row pooling every station of a (controller, version).
ALL_STATIONS = "all stations"
#: The version of every row of a time series without a ``model_version`` column.
FIRST_VERSION = "0"
#: A distributed run's copy of its MPC settings (``rampnet.coordinator.process.MPC_CONFIG_FILE``).
_LAUNCH_MPC_CONFIG = Path("coordinator") / "mpc_config.json"
_LAUNCH_MODEL = Path("coordinator") / "model.json"

#: Columns of :func:`closed_loop_predictions`: one row per (seed, predicted step k, station).
PREDICTION_COLUMNS = [
    "controller",
    "seed",
    "k",
    "station",
    "model_version",
    "predicted_by",
    "actual_pct",
    "model_1step_pct",
    "model_Nstep_pct",
    "persistence_1step_pct",
    "persistence_Nstep_pct",
    "plan_1step_pct",
    "plan_Nstep_pct",
]
#: Columns of :func:`prediction_errors`: one row per (controller, model version, station).
ERROR_COLUMNS = [
    "controller",
    "model_version",
    "station",
    "predicted_by",
    "horizon",
    "n_1step",
    "rmse_model_1step_pct",
    "rmse_persistence_1step_pct",
    "better_1step",
    "n_Nstep",
    "rmse_model_Nstep_pct",
    "rmse_persistence_Nstep_pct",
    "better_Nstep",
    "bias_model_1step_pct",
    "rmse_plan_1step_pct",
    "rmse_plan_Nstep_pct",
]


@dataclass(frozen=True)
class VersionModel:
    """The model of one model version of an MPC run, as the diagnosis uses it.

    Attributes
    ----------
    version : str
        The version (``"0"``: the run's model file).
    model : DynamicsModel or None
        The model, None where no model file was found (the plan's predictions are used).
    path : str or None
        Its model file.
    input_kind : {"rate", "served"}
        What the model's u is (its ``fit_info["input_kind"]``).
    note : str or None
        Why there is no model (the file is missing or unreadable).
    """

    version: str
    model: DynamicsModel | None
    path: str | None = None
    input_kind: str = "rate"
    note: str | None = None

    @property
    def predicted_by(self) -> str:
        """``"model file"`` or, without a model, ``"plan"``."""
        return "model file" if self.model is not None else "plan"


@dataclass(frozen=True)
class Diagnosis:
    """The closed-loop prediction diagnosis of a results folder's MPC runs.

    Attributes
    ----------
    errors : DataFrame
        :data:`ERROR_COLUMNS`, per controller, model version and station (and
        :data:`ALL_STATIONS` pooling them), RMSE in %.
    predictions : DataFrame
        :data:`PREDICTION_COLUMNS`, the predictions the errors are computed from (%).
    horizons : dict of str to int
        N of each controller.
    models : dict of str to dict of str to VersionModel
        The model of each controller's versions.
    """

    errors: pd.DataFrame
    predictions: pd.DataFrame
    horizons: dict[str, int]
    models: dict[str, dict[str, VersionModel]]

    @property
    def notes(self) -> list[str]:
        """One line per version judged on the plan's predictions, saying why."""
        return [
            f"{controller} version {v.version}: {v.note}"
            for controller, versions in self.models.items()
            for v in versions.values()
            if v.note
        ]


def _version_text(value: Any) -> str | None:
    """A ``model_version`` cell as text (``1.0`` -> ``"1"``); None where none is recorded."""
    if value is None or (isinstance(value, float | np.floating) and not np.isfinite(value)):
        return None
    if isinstance(value, float | np.floating) and float(value).is_integer():
        return str(int(value))
    if isinstance(value, np.integer):
        return str(int(value))
    return str(value)


def _versions(rows: pd.DataFrame) -> pd.Series:
    """The model version of each (seed, k) of one controller's rows (any element's record):
    :data:`FIRST_VERSION` everywhere when the rows record none (no ``model_version`` column, or
    one blank throughout: a model that does not learn); else the recorded one, and steps
    without one (no model planned them) are left out."""
    recorded = (
        rows.dropna(subset=["model_version"]) if "model_version" in rows.columns else rows.iloc[:0]
    )
    if recorded.empty:
        index = pd.MultiIndex.from_frame(rows[["seed", "k"]].drop_duplicates())
        return pd.Series(FIRST_VERSION, index=index, dtype=object)
    first = recorded.groupby(["seed", "k"])["model_version"].first()
    return first.map(_version_text).dropna()


def mpc_controllers(runs: Mapping[str, Any] | None, ts: pd.DataFrame) -> list[str]:
    """The MPC controllers of a folder: those ``runs.json`` gives a model entry and the time
    series holds, in the order of ``runs.json``'s ``controllers`` (else of ``models``)."""
    if not runs:
        return []
    models = runs.get("models") or {}
    if not isinstance(models, Mapping):
        return []
    order = [c for c in runs.get("controllers") or [] if c in models] or list(models)
    present = set(ts["controller"])
    return [c for c in order if c in present]


def _first_k(column: pd.Series, k: pd.Series) -> pd.Series:
    """Per seed, the first step k at which ``column`` is finite."""
    finite = k[np.isfinite(column.to_numpy(dtype=float))]
    return finite.groupby(level=0).min()


def mpc_horizon(
    ts: pd.DataFrame,
    controller: str,
    folder: Path | None = None,
    runs: Mapping[str, Any] | None = None,
) -> int:
    """The MPC's horizon N (control steps) as the folder records it (see the module docstring).

    Parameters
    ----------
    ts : DataFrame
        The time series.
    controller : str
    folder : Path, optional
        The results folder (for a distributed run's ``coordinator/mpc_config.json``).
    runs : mapping, optional
        Its ``runs.json``.

    Returns
    -------
    int
        N >= 1: first finite ``mpc_predN_pct`` step - first finite ``mpc_pred1_pct`` step + 1
        (the smallest over seeds), else the distributed run's configured horizon, else
        :data:`DEFAULT_HORIZON`.
    """
    rows = ts[(ts["controller"] == controller) & (ts["element"] == "station")]
    if {"mpc_pred1_pct", "mpc_predN_pct"} <= set(rows.columns) and not rows.empty:
        by_seed = rows.set_index("seed")
        one = _first_k(by_seed["mpc_pred1_pct"], by_seed["k"])
        far = _first_k(by_seed["mpc_predN_pct"], by_seed["k"])
        both = one.index.intersection(far.index)
        if len(both):
            return max(1, int((far[both] - one[both]).min()) + 1)
    if folder is not None and (runs or {}).get("mode") == "distributed":
        try:
            doc = json.loads((folder / _LAUNCH_MPC_CONFIG).read_text(encoding="utf-8"))
            horizon = doc.get("horizon") if isinstance(doc, dict) else None
            if isinstance(horizon, int) and not isinstance(horizon, bool) and horizon >= 1:
                return horizon
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            pass
    return DEFAULT_HORIZON


def _recorded_path(folder: Path, recorded: object) -> Path | None:
    """A model file ``runs.json`` records, as given or relative to ``folder``; None if absent."""
    if not isinstance(recorded, str) or not recorded or recorded == "None":
        return None
    for candidate in (Path(recorded), folder / recorded):
        if candidate.is_file():
            return candidate
    return None


def _load_version(version: str, recorded: object, path: Path | None) -> VersionModel:
    """The model of ``version`` from ``path`` (``recorded`` as ``runs.json`` has it)."""
    from rampnet.coordinator.identification.model_io import read_model_file

    if path is None:
        what = (
            "no model file recorded"
            if not recorded or recorded == "None"
            else (f"model file {recorded!r} not found")
        )
        return VersionModel(version, None, None, note=f"{what}; judged on the plan's predictions")
    try:
        saved = read_model_file(path)
    except RampnetError as exc:
        return VersionModel(
            version, None, str(path), note=f"{exc}; judged on the plan's predictions"
        )
    kind = saved.model.fit_info.get("input_kind", "rate")
    return VersionModel(version, saved.model, str(path), kind if kind == "served" else "rate")


def version_models(
    folder: Path, runs: Mapping[str, Any], controller: str, versions: Sequence[str]
) -> dict[str, VersionModel]:
    """The model of each of ``versions`` of ``controller``, from the files ``runs.json`` names.

    Version ``"0"`` is ``runs["models"][controller]`` (for a distributed run whose file is gone,
    its coordinator's copy ``coordinator/model.json``); a later version's file is
    ``runs["model_versions"][controller][version]``. Paths are taken as given or relative to
    ``folder``. A distributed run's ``coordinator/model.json`` stands in for version ``"0"``
    only when that is the only version (a coordinator that learns replaces it).

    Parameters
    ----------
    folder : Path
    runs : mapping
        The folder's ``runs.json``.
    controller : str
    versions : sequence of str

    Returns
    -------
    dict of str to VersionModel
        By version; a version without a readable file has ``model`` None and a ``note``.
    """
    recorded_files: dict[str, object] = {}
    later = (runs.get("model_versions") or {}).get(controller)
    if isinstance(later, Mapping):
        recorded_files.update({str(v): p for v, p in later.items()})
    first = (runs.get("models") or {}).get(controller)
    recorded_files.setdefault(FIRST_VERSION, first)
    out: dict[str, VersionModel] = {}
    for version in versions:
        recorded = recorded_files.get(version)
        path = _recorded_path(folder, recorded)
        if (
            path is None
            and list(versions) == [FIRST_VERSION]
            and runs.get("mode") == "distributed"
            and (folder / _LAUNCH_MODEL).is_file()
        ):
            path = folder / _LAUNCH_MODEL
        out[version] = _load_version(version, recorded, path)
    return out


def _wide(rows: pd.DataFrame, value: pd.Series, ids: Sequence[str], where: str) -> pd.DataFrame:
    """``value`` of ``rows`` as a (seed, k) × id table, columns in the order ``ids``."""
    frame = rows[["seed", "k", "id"]].assign(value=value.to_numpy(dtype=float))
    if frame.duplicated(["seed", "k", "id"]).any():
        raise ConfigError(f"{where}: the time series has a (seed, k, id) row twice")
    wide = frame.set_index(["seed", "k", "id"])["value"].unstack("id")
    missing = [i for i in ids if i not in wide.columns]
    if missing:
        raise ConfigError(f"{where}: the time series has no rows of {missing}")
    return wide.reindex(columns=list(ids))


def _dense(wide: pd.DataFrame, seed: int, ks: np.ndarray) -> np.ndarray:
    """Seed ``seed``'s rows of ``wide`` at steps ``ks`` (NaN where a step is missing)."""
    return wide.loc[seed].reindex(ks).to_numpy(dtype=float)


def _rollout(model: DynamicsModel, x0: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """F applied ``len(inputs)`` times from ``x0`` (%, (n,)) on ``inputs`` (veh/h, (N, m));
    NaN if any value is not finite."""
    x = np.asarray(x0, dtype=float)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(inputs))):
        return np.full(x.shape, np.nan)
    for u in inputs:
        x = np.asarray(model.predict(x, u), dtype=float)
    return x


def _model_order(
    vm: VersionModel,
    x: np.ndarray,
    station_ids: list[str],
    inputs: Mapping[str, pd.DataFrame],
    meter_ids: list[str],
    seed: int,
    ks: np.ndarray,
    where: str,
) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """One seed's occupancies x (%, (T, n)) and the model's inputs u (veh/h, (T, m)) in the
    order of ``vm``'s stations and meters, and where each model station is in ``station_ids``."""
    assert vm.model is not None
    model_stations, model_meters = list(vm.model.station_ids), list(vm.model.meter_ids)
    missing = [s for s in model_stations if s not in station_ids]
    missing += [m for m in model_meters if m not in meter_ids]
    if missing:
        raise ConfigError(
            f"{where}: model file {vm.path!r} (version {vm.version}) names {missing}, which the "
            f"time series does not hold"
        )
    order = [station_ids.index(s) for s in model_stations]
    return x[:, order], _dense(inputs[vm.input_kind][model_meters], seed, ks), order


def closed_loop_predictions(
    ts: pd.DataFrame,
    controller: str,
    models: Mapping[str, VersionModel],
    horizon: int,
) -> pd.DataFrame:
    """Every prediction of ``controller``'s analysis-window occupancies (see the module
    docstring for the definitions).

    Parameters
    ----------
    ts : DataFrame
        A results folder's time series (:func:`rampnet.results.frames.timeseries_frame`).
    controller : str
        An MPC controller of it.
    models : mapping of str to VersionModel
        The model of each version the controller's rows record (:func:`version_models`); a
        version missing here is judged on the plan's predictions.
    horizon : int
        N of the N-step predictions (>= 1).

    Returns
    -------
    DataFrame
        :data:`PREDICTION_COLUMNS`: one row per (seed, k >= 0, station) whose step has a model
        version; occupancies and predictions in %, NaN where a prediction's inputs are not
        recorded (the first steps, a gap).

    Raises
    ------
    ConfigError
        If ``horizon`` < 1, or the time series lacks a model's station or meter or holds a row
        twice.
    """
    if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
        raise ConfigError(f"horizon must be an integer >= 1, got {horizon!r}")
    where = f"controller {controller!r}"
    rows = ts[ts["controller"] == controller]
    stations = rows[rows["element"] == "station"]
    meters = rows[rows["element"] == "meter"]
    station_ids = list(dict.fromkeys(stations["id"]))
    if not station_ids:
        return pd.DataFrame(columns=PREDICTION_COLUMNS)
    occupancy = _wide(stations, stations["occupancy_pct"], station_ids, where)
    nan = pd.Series(np.nan, index=stations.index)
    plan1 = _wide(stations, stations.get("mpc_pred1_pct", nan), station_ids, where)
    plan_n = _wide(stations, stations.get("mpc_predN_pct", nan), station_ids, where)
    meter_ids = list(dict.fromkeys(meters["id"]))
    inputs: dict[str, pd.DataFrame] = {}
    if meter_ids:
        inputs["rate"] = _wide(meters, meters["rate_veh_h"], meter_ids, where)
        interval_s = (meters["t_end_s"] - meters["t_start_s"]).to_numpy(dtype=float)
        discharged = meters.get("discharged_veh", pd.Series(np.nan, index=meters.index))
        served = discharged.to_numpy(dtype=float) * 3600.0 / interval_s
        inputs["served"] = _wide(meters, pd.Series(served, index=meters.index), meter_ids, where)
    versions = _versions(rows)
    out: list[dict[str, Any]] = []
    for seed in sorted(set(stations["seed"])):
        recorded = occupancy.loc[seed].index.to_numpy(dtype=int)
        ks = np.arange(recorded.min(), recorded.max() + 1)
        x = _dense(occupancy, seed, ks)
        p1, pn = _dense(plan1, seed, ks), _dense(plan_n, seed, ks)
        in_model_order: dict[str, tuple[np.ndarray, np.ndarray, list[int]]] = {}
        for i in np.flatnonzero(ks >= 0):
            version = versions.get((seed, int(ks[i])))
            if version is None:
                continue
            vm = models.get(version) or VersionModel(version, None)
            one = np.full(len(station_ids), np.nan)
            far = np.full(len(station_ids), np.nan)
            if vm.model is not None:
                if version not in in_model_order:
                    in_model_order[version] = _model_order(
                        vm, x, station_ids, inputs, meter_ids, seed, ks, where
                    )
                x_m, u_m, order = in_model_order[version]
                if i >= 1:
                    one[order] = _rollout(vm.model, x_m[i - 1], u_m[i : i + 1])
                if i >= horizon:
                    far[order] = _rollout(vm.model, x_m[i - horizon], u_m[i - horizon + 1 : i + 1])
            else:
                one, far = p1[i], pn[i]
            for j, sid in enumerate(station_ids):
                out.append(
                    {
                        "controller": controller,
                        "seed": int(seed),
                        "k": int(ks[i]),
                        "station": sid,
                        "model_version": version,
                        "predicted_by": vm.predicted_by,
                        "actual_pct": x[i, j],
                        "model_1step_pct": one[j],
                        "model_Nstep_pct": far[j],
                        "persistence_1step_pct": x[i - 1, j] if i >= 1 else np.nan,
                        "persistence_Nstep_pct": x[i - horizon, j] if i >= horizon else np.nan,
                        "plan_1step_pct": p1[i, j],
                        "plan_Nstep_pct": pn[i, j],
                    }
                )
    return pd.DataFrame(out, columns=PREDICTION_COLUMNS)


def _rmse(errors: np.ndarray) -> float:
    return float(np.sqrt(np.mean(errors**2))) if errors.size else float("nan")


def _better(model: float, persistence: float) -> str:
    if not (np.isfinite(model) and np.isfinite(persistence)):
        return "–"
    if model == persistence:
        return "equal"
    return "model" if model < persistence else "persistence"


def _group_errors(group: pd.DataFrame) -> dict[str, Any]:
    """The error figures of one group of prediction rows (the same rows for model and
    persistence: those where both and the measurement are finite)."""
    actual = group["actual_pct"].to_numpy(dtype=float)
    figures: dict[str, Any] = {}
    for steps in ("1step", "Nstep"):
        model = group[f"model_{steps}_pct"].to_numpy(dtype=float)
        persistence = group[f"persistence_{steps}_pct"].to_numpy(dtype=float)
        rows = np.isfinite(actual) & np.isfinite(persistence) & ~np.isnan(model)
        plan = group[f"plan_{steps}_pct"].to_numpy(dtype=float)
        planned = np.isfinite(actual) & np.isfinite(plan)
        m = _rmse(model[rows] - actual[rows])
        p = _rmse(persistence[rows] - actual[rows])
        figures |= {
            f"n_{steps}": int(rows.sum()),
            f"rmse_model_{steps}_pct": m,
            f"rmse_persistence_{steps}_pct": p,
            f"better_{steps}": _better(m, p),
            f"rmse_plan_{steps}_pct": _rmse(plan[planned] - actual[planned]),
        }
        if steps == "1step":
            figures["bias_model_1step_pct"] = (
                float(np.mean(model[rows] - actual[rows])) if rows.any() else float("nan")
            )
    return figures


def prediction_errors(predictions: pd.DataFrame, horizons: Mapping[str, int]) -> pd.DataFrame:
    """RMSE of the model's and of persistence's predictions, per controller, model version and
    station, and over every station (:data:`ALL_STATIONS`).

    Parameters
    ----------
    predictions : DataFrame
        :func:`closed_loop_predictions` (several controllers concatenated, any seeds).
    horizons : mapping of str to int
        N of each controller.

    Returns
    -------
    DataFrame
        :data:`ERROR_COLUMNS`. RMSE and bias in % (pooled over seeds and steps; NaN over no
        rows), ``n_1step`` / ``n_Nstep`` the predictions each is over, ``better_*`` ``"model"``,
        ``"persistence"``, ``"equal"`` or ``"–"``; ``rmse_plan_*`` of the MPC's own recorded
        predictions (``mpc_pred1_pct`` / ``mpc_predN_pct``, the plan's horizon) where recorded.
    """
    rows: list[dict[str, Any]] = []
    keys = ["controller", "model_version"]
    for (controller, version), group in predictions.groupby(keys, sort=False):
        base = {
            "controller": controller,
            "model_version": version,
            "predicted_by": group["predicted_by"].iloc[0],
            "horizon": int(horizons[str(controller)]),
        }
        for station, rows_of in group.groupby("station", sort=False):
            rows.append({**base, "station": station, **_group_errors(rows_of)})
        if group["station"].nunique() > 1:
            rows.append({**base, "station": ALL_STATIONS, **_group_errors(group)})
    return pd.DataFrame(rows, columns=ERROR_COLUMNS)


def diagnose(
    ts: pd.DataFrame,
    models: Mapping[str, Mapping[str, VersionModel]],
    horizons: Mapping[str, int],
) -> Diagnosis:
    """The diagnosis of the MPC controllers ``models`` names, from a time series and their models.

    Parameters
    ----------
    ts : DataFrame
        The time series.
    models : mapping of str to mapping of str to VersionModel
        Per controller, the model of each version (:func:`version_models`).
    horizons : mapping of str to int
        N of each controller (:func:`mpc_horizon`).

    Returns
    -------
    Diagnosis
    """
    frames = [
        closed_loop_predictions(ts, controller, versions, horizons[controller])
        for controller, versions in models.items()
    ]
    frames = [f for f in frames if not f.empty]
    predictions = (
        pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=PREDICTION_COLUMNS)
    )
    return Diagnosis(
        errors=prediction_errors(predictions, horizons),
        predictions=predictions,
        horizons=dict(horizons),
        models={c: dict(v) for c, v in models.items()},
    )


def diagnose_folder(
    folder: Path,
    *,
    controllers: Sequence[str] | None = None,
    horizon: int | None = None,
    ts: pd.DataFrame | None = None,
    runs: Mapping[str, Any] | None = None,
) -> Diagnosis:
    """The closed-loop prediction diagnosis of a results folder's MPC runs.

    Parameters
    ----------
    folder : Path
        A ``rampnet compare`` or ``rampnet launch`` results folder.
    controllers : sequence of str, optional
        The MPC controllers to diagnose (default: every one, :func:`mpc_controllers`).
    horizon : int, optional
        N of the N-step errors (default: each MPC's horizon, :func:`mpc_horizon`).
    ts : DataFrame, optional
        Its ``timeseries.parquet`` already read (else read here).
    runs : mapping, optional
        Its ``runs.json`` already read (else read here).

    Returns
    -------
    Diagnosis
        Empty frames when the folder has no MPC controller.

    Raises
    ------
    ConfigError
        If ``timeseries.parquet`` or ``runs.json`` is missing or unreadable, a controller asked
        for is no MPC of the folder, or the time series does not fit a model file.
    """
    folder = Path(folder)
    if ts is None:
        path = folder / "timeseries.parquet"
        try:
            ts = pd.read_parquet(path)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{path}: not a readable time series ({exc})") from None
    if runs is None:
        path = folder / "runs.json"
        try:
            runs = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ConfigError(f"{path}: not a readable JSON file ({exc})") from None
        if not isinstance(runs, dict):
            raise ConfigError(f"{path}: expected a JSON object")
    found = mpc_controllers(runs, ts)
    if controllers is None:
        controllers = found
    unknown = [c for c in controllers if c not in found]
    if unknown:
        raise ConfigError(f"{folder}: {unknown} are not among its MPC controllers {found}")
    models: dict[str, dict[str, VersionModel]] = {}
    horizons: dict[str, int] = {}
    for controller in controllers:
        rows = ts[ts["controller"] == controller]
        versions = sorted(set(_versions(rows)), key=lambda v: (len(v), v))
        models[controller] = version_models(folder, runs, controller, versions)
        horizons[controller] = (
            horizon if horizon is not None else mpc_horizon(ts, controller, folder, runs)
        )
    return diagnose(ts, models, horizons)
