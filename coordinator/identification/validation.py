"""Validation of an identified model on held-out trajectories, before anything uses it.

For every held-out trajectory and every start step k, the model is rolled out open loop with the
recorded rates, x̂(k+l) = F(x̂(k+l-1), u(k+l-1)), and compared with the recorded x(k+l), l = 1..N.
The baseline is persistence, x̂(k+l) = x(k). Errors are RMSE per station (%), pooled over all
windows of all held-out trajectories.

A model is rejected, with the reasons, if it has more terms than its data can carry (see
below), if any rollout value is non-finite, leaves ``bounds_pct`` (by more than
``bound_tolerance_pct``), or if its mean over stations of the ``reject_horizon``-step RMSE does
not beat persistence's (by the fraction ``min_improvement``).

The capacity rule: every station's equation is one regression over the model's N fitting
samples (``fit_info["n_samples"]``, transitions pooled over the fitting trajectories), so no
station may have more than ``max_parameter_share`` · N free parameters (default: half its
fitting samples; SINDYc: its nonzero coefficients, DMDc: the truncation rank, see the models'
``parameter_counts``). A model whose fit_info does not say how many samples it was fitted on
(one built by hand) is not checked.

:func:`closed_loop_error` scores the predictions an MPC made along its own run (the plans'
predicted states against what followed), next to these open-loop rollouts.

:func:`plot_derivative_fit` draws the study's figure: x_dot from the data (numerical
differentiation) against the model's f(x, u), per station.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rampnet.common.checks import config_integer, config_nonnegative, config_real
from rampnet.common.errors import ConfigError, ModelError
from rampnet.coordinator.identification.dataset import Dataset, Trajectory
from rampnet.coordinator.model import DynamicsModel

__all__ = [
    "ClosedLoopError",
    "ValidationConfig",
    "ValidationReport",
    "capacity_reason",
    "closed_loop_error",
    "plot_derivative_fit",
    "predict_batch",
    "validate",
]


@dataclass(frozen=True)
class ValidationConfig:
    """Acceptance rules.

    Attributes
    ----------
    horizons : tuple of int
        Rollout lengths reported (control steps), e.g. (1, 4, 7).
    reject_horizon : int
        Horizon whose mean RMSE must beat persistence; one of ``horizons``.
    bounds_pct : (float, float)
        Physical occupancy range (%).
    bound_tolerance_pct : float
        Allowed excursion outside ``bounds_pct`` (%): a prediction of -0.01 % near an empty
        road is harmless (the MPC bounds x anyway); a rollout that runs away is not.
    min_improvement : float
        Required relative improvement over persistence at ``reject_horizon``, in [0, 1).
    max_parameter_share : float or None
        Capacity rule: at most this share of the fitting samples as free parameters per
        station, in (0, 1] (None: not checked).
    """

    horizons: tuple[int, ...] = (1, 4, 7)
    reject_horizon: int = 4
    bounds_pct: tuple[float, float] = (0.0, 100.0)
    bound_tolerance_pct: float = 0.5
    min_improvement: float = 0.0
    max_parameter_share: float | None = 0.5

    def __post_init__(self) -> None:
        if not self.horizons:
            raise ConfigError("ValidationConfig.horizons must not be empty")
        checked = {config_integer("ValidationConfig", "horizons", h, low=1) for h in self.horizons}
        horizons = tuple(sorted(checked))
        object.__setattr__(self, "horizons", horizons)
        if self.reject_horizon not in horizons:
            raise ConfigError(
                f"ValidationConfig.reject_horizon ({self.reject_horizon!r}) must be "
                f"one of the horizons {horizons}"
            )
        low, high = (config_real("ValidationConfig", "bounds_pct", b) for b in self.bounds_pct)
        if not low < high:
            raise ConfigError(
                f"ValidationConfig.bounds_pct must be (low, high), got {self.bounds_pct!r}"
            )
        object.__setattr__(self, "bounds_pct", (low, high))
        config_nonnegative("ValidationConfig", "bound_tolerance_pct", self.bound_tolerance_pct)
        if not (0.0 <= self.min_improvement < 1.0):
            raise ConfigError(
                f"ValidationConfig.min_improvement must be in [0, 1), got {self.min_improvement!r}"
            )
        share = self.max_parameter_share
        if share is not None and (
            isinstance(share, bool) or not isinstance(share, (int, float)) or not 0.0 < share <= 1.0
        ):
            raise ConfigError(
                f"ValidationConfig.max_parameter_share must be None or in (0, 1], got {share!r}"
            )

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["horizons"] = list(self.horizons)
        data["bounds_pct"] = list(self.bounds_pct)
        return data


def _finite_or_none(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


@dataclass
class ValidationReport:
    """Outcome of :func:`validate`.

    Attributes
    ----------
    accepted : bool
    reasons : list of str
        Why the model was rejected (empty when accepted).
    model_kind : str
    station_ids : tuple of str, shape (n,)
    horizons : tuple of int
    rmse_pct : dict of int to ndarray, shape (n,)
        Model rollout RMSE per station at each horizon (%); NaN where there was no window.
    persistence_rmse_pct : dict of int to ndarray, shape (n,)
        Persistence RMSE per station (%).
    n_windows : dict of int to int
        Rollout windows per horizon (over all held-out trajectories).
    prediction_range_pct : (float, float)
        Smallest and largest finite predicted occupancy over all rollouts (%).
    n_nonfinite : int
        Non-finite predicted values.
    trajectories : list of str
        Labels of the held-out trajectories.
    config : ValidationConfig
    """

    accepted: bool
    reasons: list[str]
    model_kind: str
    station_ids: tuple[str, ...]
    horizons: tuple[int, ...]
    rmse_pct: dict[int, np.ndarray]
    persistence_rmse_pct: dict[int, np.ndarray]
    n_windows: dict[int, int]
    prediction_range_pct: tuple[float, float]
    n_nonfinite: int
    trajectories: list[str] = field(default_factory=list)
    config: ValidationConfig = field(default_factory=ValidationConfig)

    def mean_rmse(self, horizon: int) -> float:
        """Model RMSE at ``horizon``, mean over stations (%)."""
        return float(np.mean(self.rmse_pct[horizon]))

    def mean_persistence(self, horizon: int) -> float:
        """Persistence RMSE at ``horizon``, mean over stations (%)."""
        return float(np.mean(self.persistence_rmse_pct[horizon]))

    def skill(self, horizon: int) -> float:
        """1 - model / persistence mean RMSE at ``horizon`` (> 0: better than persistence)."""
        base = self.mean_persistence(horizon)
        return 1.0 - self.mean_rmse(horizon) / base if base > 0 else float("nan")

    def station_table(self) -> list[dict[str, Any]]:
        """One row per station: ``station``, ``rmse_<h>``, ``persistence_<h>`` for each h (%)."""
        rows = []
        for i, sid in enumerate(self.station_ids):
            row: dict[str, Any] = {"station": sid}
            for h in self.horizons:
                row[f"rmse_{h}"] = _finite_or_none(float(self.rmse_pct[h][i]))
                row[f"persistence_{h}"] = _finite_or_none(float(self.persistence_rmse_pct[h][i]))
            rows.append(row)
        return rows

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: NaN and inf become None."""
        return {
            "accepted": self.accepted,
            "reasons": list(self.reasons),
            "model_kind": self.model_kind,
            "station_ids": list(self.station_ids),
            "horizons": list(self.horizons),
            "mean_rmse_pct": {str(h): _finite_or_none(self.mean_rmse(h)) for h in self.horizons},
            "mean_persistence_rmse_pct": {
                str(h): _finite_or_none(self.mean_persistence(h)) for h in self.horizons
            },
            "skill": {str(h): _finite_or_none(self.skill(h)) for h in self.horizons},
            "n_windows": {str(h): int(v) for h, v in self.n_windows.items()},
            "prediction_range_pct": [_finite_or_none(v) for v in self.prediction_range_pct],
            "n_nonfinite": int(self.n_nonfinite),
            "stations": self.station_table(),
            "trajectories": list(self.trajectories),
            "config": self.config.to_dict(),
        }

    def summary(self) -> str:
        """A few lines for a terminal: verdict, reasons and mean errors per horizon."""
        verdict = "ACCEPTED" if self.accepted else "REJECTED"
        lines = [
            f"{self.model_kind} model {verdict} on {len(self.trajectories)} held-out trajectories"
        ]
        lines += [f"  - {r}" for r in self.reasons]
        for h in self.horizons:
            lines.append(
                f"  {h}-step RMSE {self.mean_rmse(h):.3f} % vs persistence "
                f"{self.mean_persistence(h):.3f} % ({self.n_windows[h]} windows)"
            )
        return "\n".join(lines)


def predict_batch(model: DynamicsModel, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """One step for K points at once: x (K, n) %, u (K, m) veh/h -> (K, n) %.

    Uses the model's ``predict_many`` when it has one, else calls ``predict`` per row.
    """
    many = getattr(model, "predict_many", None)
    if callable(many):
        return np.asarray(many(x, u), dtype=float)
    return np.array([model.predict(xi, ui) for xi, ui in zip(x, u, strict=True)], dtype=float)


def _fitting_samples(model: DynamicsModel) -> int | None:
    samples = dict(getattr(model, "fit_info", None) or {}).get("n_samples")
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        return None
    return int(samples)


def capacity_reason(model: DynamicsModel, config: ValidationConfig | None = None) -> str | None:
    """Why ``model`` has more terms than its fitting data can carry, or None if it has not.

    See the module docstring for the rule. The reason names the model's total free parameters
    and data values (samples × stations), and the stations over the limit.

    Parameters
    ----------
    model : DynamicsModel
        With ``parameter_counts()`` and ``fit_info["n_samples"]``; otherwise not checked.
    config : ValidationConfig, optional

    Returns
    -------
    str or None
    """
    config = config or ValidationConfig()
    counts_of = getattr(model, "parameter_counts", None)
    samples = _fitting_samples(model)
    if config.max_parameter_share is None or samples is None or not callable(counts_of):
        return None
    counts = np.asarray(counts_of(), dtype=int)
    allowed = math.floor(config.max_parameter_share * samples)
    over = np.flatnonzero(counts > allowed)
    if not over.size:
        return None
    n = counts.size
    name = str(getattr(model, "parameter_name", "free parameters"))
    worst = int(over[np.argmax(counts[over])])
    share = config.max_parameter_share
    limit = "half" if share == 0.5 else f"{share:g}"
    return (
        f"more terms than the data can carry: {int(counts.sum())} {name} from "
        f"{samples * n} data values ({samples} fitting samples x {n} stations); "
        f"{over.size} of {n} stations have more than {allowed} ({limit} of their {samples} "
        f"samples), most {model.station_ids[worst]} with {int(counts[worst])}"
    )


def _as_trajectories(data: Dataset | Iterable[Trajectory]) -> list[Trajectory]:
    trajs = list(data)
    if not trajs:
        raise ModelError("validation needs at least one held-out trajectory")
    return trajs


def validate(
    model: DynamicsModel,
    data: Dataset | Sequence[Trajectory],
    config: ValidationConfig | None = None,
) -> ValidationReport:
    """Open-loop rollouts of ``model`` on held-out trajectories against persistence.

    Parameters
    ----------
    model : DynamicsModel
    data : Dataset or sequence of Trajectory
        Held-out trajectories over the model's stations and meters.
    config : ValidationConfig, optional

    Returns
    -------
    ValidationReport

    Raises
    ------
    ModelError
        If the data's stations or meters differ from the model's.
    """
    config = config or ValidationConfig()
    trajs = _as_trajectories(data)
    for t in trajs:
        if t.station_ids != tuple(model.station_ids) or t.meter_ids != tuple(model.meter_ids):
            raise ModelError(
                f"{t.label()}: stations {list(t.station_ids)} / meters {list(t.meter_ids)} do not "
                f"match the model's {list(model.station_ids)} / {list(model.meter_ids)}"
            )
    n = len(model.station_ids)
    max_h = max(config.horizons)
    sq = {h: np.zeros(n) for h in config.horizons}
    sq_p = {h: np.zeros(n) for h in config.horizons}
    count = dict.fromkeys(config.horizons, 0)
    low, high = np.inf, -np.inf
    nonfinite = 0
    with np.errstate(all="ignore"):
        for traj in trajs:
            xs, us = traj.x, traj.u
            t_len = traj.n_steps
            xhat = xs[:-1].copy()
            for step in range(1, min(max_h, t_len - 1) + 1):
                k = t_len - step  # windows starting at 0..k-1 reach step `step`
                xhat = predict_batch(model, xhat[:k], us[step - 1 : step - 1 + k])
                finite = np.isfinite(xhat)
                nonfinite += int(xhat.size - finite.sum())
                if finite.any():
                    low = min(low, float(xhat[finite].min()))
                    high = max(high, float(xhat[finite].max()))
                if step in sq:
                    truth = xs[step : step + k]
                    sq[step] += np.sum((xhat - truth) ** 2, axis=0)
                    sq_p[step] += np.sum((xs[:k] - truth) ** 2, axis=0)
                    count[step] += k
    rmse = {h: np.sqrt(sq[h] / count[h]) if count[h] else np.full(n, np.nan) for h in sq}
    rmse_p = {h: np.sqrt(sq_p[h] / count[h]) if count[h] else np.full(n, np.nan) for h in sq}
    reasons = []
    capacity = capacity_reason(model, config)
    if capacity:
        reasons.append(capacity)
    if nonfinite:
        reasons.append(f"{nonfinite} predicted values are not finite (the rollouts diverge)")
    b_low, b_high = config.bounds_pct
    tol = config.bound_tolerance_pct
    if low < b_low - tol or high > b_high + tol:
        reasons.append(
            f"rollouts leave [{b_low:g}, {b_high:g}] %: predicted occupancy ranges over "
            f"[{low:.3g}, {high:.3g}] % within {max_h} steps"
        )
    h = config.reject_horizon
    if not count[h]:
        reasons.append(f"no held-out window of {h} steps (trajectories too short)")
    else:
        model_err = float(np.mean(rmse[h]))
        base_err = float(np.mean(rmse_p[h]))
        needed = (1.0 - config.min_improvement) * base_err
        if not math.isfinite(model_err) or model_err >= needed:
            extra = f" by {100 * config.min_improvement:g} %" if config.min_improvement else ""
            reasons.append(
                f"does not beat persistence{extra} at {h} steps: mean RMSE {model_err:.3g} % vs "
                f"persistence {base_err:.3g} %"
            )
    return ValidationReport(
        accepted=not reasons,
        reasons=reasons,
        model_kind=str(getattr(model, "kind", type(model).__name__)),
        station_ids=tuple(model.station_ids),
        horizons=config.horizons,
        rmse_pct=rmse,
        persistence_rmse_pct=rmse_p,
        n_windows=count,
        prediction_range_pct=(low, high),
        n_nonfinite=nonfinite,
        trajectories=[t.label() for t in trajs],
        config=config,
    )


@dataclass(frozen=True)
class ClosedLoopError:
    """Prediction error of an MPC along its own run (:func:`closed_loop_error`).

    Attributes
    ----------
    station_ids : tuple of str, shape (n,)
    rmse_pct : ndarray, shape (N, n)
        RMSE per station of the predictions l = 1..N steps ahead (row l-1), pooled over the
        steps whose plan predicted that far inside the recorded run (%); NaN where none did.
    persistence_rmse_pct : ndarray, shape (N, n)
        Persistence, x̂(k+l) = x(k), on the same windows (%).
    n_windows : ndarray of int, shape (N,)
        Predictions scored at each lead.
    """

    station_ids: tuple[str, ...]
    rmse_pct: np.ndarray
    persistence_rmse_pct: np.ndarray
    n_windows: np.ndarray

    @property
    def horizon(self) -> int:
        """N, the longest lead predicted."""
        return int(self.rmse_pct.shape[0])

    @property
    def one_step_pct(self) -> np.ndarray:
        """1-step RMSE per station (%), shape (n,)."""
        return self.rmse_pct[0]

    @property
    def n_step_pct(self) -> np.ndarray:
        """N-step RMSE per station (%), shape (n,)."""
        return self.rmse_pct[-1]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: per lead (``"1"`` .. ``"N"``) the per-station lists; NaN becomes None."""

        def by_lead(values: np.ndarray) -> dict[str, list[float | None]]:
            return {str(i + 1): [_finite_or_none(v) for v in row] for i, row in enumerate(values)}

        return {
            "station_ids": list(self.station_ids),
            "horizon": self.horizon,
            "rmse_pct": by_lead(self.rmse_pct),
            "persistence_rmse_pct": by_lead(self.persistence_rmse_pct),
            "n_windows": {str(i + 1): int(c) for i, c in enumerate(self.n_windows)},
        }


def closed_loop_error(
    x: np.ndarray | Trajectory,
    x_pred: Sequence[np.ndarray | None],
    station_ids: Sequence[str] | None = None,
) -> ClosedLoopError:
    """1- to N-step RMSE of the predictions an MPC made along a recorded closed-loop run.

    Parameters
    ----------
    x : ndarray, shape (T, n), or Trajectory
        The recorded states x(0..T-1) (%).
    x_pred : sequence of ndarray, shape (N_k, n), or None
        ``x_pred[k]``: the states the plan made at step k predicted for k+1..k+N_k (%) (a
        planner's ``x_pred[1:, :n]``), None where no plan was made; at most T entries.
        Predictions past T-1 are not scored.
    station_ids : sequence of str, optional
        Labels (default: the trajectory's, or ``S0..S{n-1}``).

    Returns
    -------
    ClosedLoopError
        N = the longest N_k; ``one_step_pct`` and ``n_step_pct`` per station.

    Raises
    ------
    ModelError
        On a prediction of the wrong shape or with non-finite values, more predictions than
        steps, or no prediction at all.
    """
    if isinstance(x, Trajectory):
        station_ids = x.station_ids if station_ids is None else station_ids
        x = x.x
    states = np.asarray(x, dtype=float)
    if states.ndim != 2 or not np.all(np.isfinite(states)):
        raise ModelError(f"x must be a finite (T, n) array of states, got shape {states.shape}")
    t_len, n = states.shape
    ids = tuple(station_ids) if station_ids is not None else tuple(f"S{i}" for i in range(n))
    if len(ids) != n:
        raise ModelError(f"{len(ids)} station ids for {n} states")
    if len(x_pred) > t_len:
        raise ModelError(f"{len(x_pred)} predictions for a run of {t_len} steps")
    preds: list[tuple[int, np.ndarray]] = []
    for k, pred in enumerate(x_pred):
        if pred is None:
            continue
        arr = np.asarray(pred, dtype=float)
        if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] != n:
            raise ModelError(f"x_pred[{k}] has shape {arr.shape}, expected (N, {n})")
        if not np.all(np.isfinite(arr)):
            raise ModelError(f"x_pred[{k}] contains non-finite values")
        preds.append((k, arr))
    if not preds:
        raise ModelError("no prediction to score (every x_pred entry is None)")
    horizon = max(arr.shape[0] for _, arr in preds)
    sq = np.zeros((horizon, n))
    sq_p = np.zeros((horizon, n))
    count = np.zeros(horizon, dtype=int)
    for k, arr in preds:
        leads = min(arr.shape[0], t_len - 1 - k)
        if leads < 1:
            continue
        truth = states[k + 1 : k + 1 + leads]
        sq[:leads] += (arr[:leads] - truth) ** 2
        sq_p[:leads] += (states[k] - truth) ** 2
        count[:leads] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        rmse = np.sqrt(sq / count[:, None])
        rmse_p = np.sqrt(sq_p / count[:, None])
    return ClosedLoopError(ids, rmse, rmse_p, count)


def plot_derivative_fit(
    model: DynamicsModel,
    trajectory: Trajectory,
    path: str | Path,
    *,
    differentiation: str | None = None,
    max_stations: int = 24,
) -> Path:
    """The study's figure: x_dot from data vs from the model, one panel per station, as PNG.

    Parameters
    ----------
    model : DynamicsModel
    trajectory : Trajectory
        Usually a held-out one.
    path : str or Path
        PNG file to write (parent directories created).
    differentiation : {"forward", "centered", "smoothed"}, optional
        Numerical derivative of the data; default: the model's own (SINDYc) or "forward".
    max_stations : int
        At most this many panels (evenly spread over the stations) for large networks.

    Returns
    -------
    Path
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from rampnet.coordinator.identification.sindyc import differentiate

    method = differentiation or str(
        getattr(getattr(model, "config", None), "differentiation", "forward")
    )
    x, u = trajectory.x, trajectory.u
    data_dot = differentiate(x, method)[:-1]
    with np.errstate(all="ignore"):
        model_dot = predict_batch(model, x[:-1], u) - x[:-1]
    n = x.shape[1]
    shown = np.unique(np.linspace(0, n - 1, min(n, max_stations)).round().astype(int))
    cols = min(4, shown.size)
    rows = math.ceil(shown.size / cols)
    fig = Figure(figsize=(3.2 * cols, 2.2 * rows + 0.6), constrained_layout=True)
    FigureCanvasAgg(fig)
    minutes = np.arange(x.shape[0] - 1) * trajectory.interval_s / 60.0
    for panel, i in enumerate(shown):
        ax = fig.add_subplot(rows, cols, panel + 1)
        ax.plot(minutes, data_dot[:, i], color="0.2", lw=1.2, label=f"data ({method})")
        ax.plot(minutes, model_dot[:, i], color="tab:red", lw=1.0, ls="--", label="model")
        ax.set_title(trajectory.station_ids[i], fontsize=9)
        ax.tick_params(labelsize=7)
        if panel % cols == 0:
            ax.set_ylabel("dx/dt (% / step)", fontsize=8)
        if panel >= shown.size - cols:
            ax.set_xlabel("time (min)", fontsize=8)
        if panel == 0:
            ax.legend(fontsize=7)
    kind = getattr(model, "kind", type(model).__name__)
    fig.suptitle(f"{kind}: derivative fit on {trajectory.label()}", fontsize=10)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path
