"""Sparsity chosen from the data: cross-validated STLSQ threshold (SINDYc) or rank (DMDc).

Leave-one-seed-out over the *fitting* seeds only (the held-out seeds of the final validation never
enter): for every candidate value and every fold, the model is fitted on the other seeds and
validated on the fold's seeds (:func:`rampnet.coordinator.identification.validation.validate`). A
fold's score is the mean over the validation horizons (default 1, 4 and 7 steps; or
``score_horizons``) of the mean-over-stations rollout RMSE (%); a candidate's score is the mean over
folds (infinite if a fold's rollouts were not finite). With more fitting seeds than ``max_folds``,
the sorted seeds are cut into ``max_folds`` contiguous groups and one group is left out at a time.

Every candidate is also fitted on all fitting seeds. That fit gives the table's parameter
count, AIC and BIC (from the one-step residuals on the fitting data, per station
N ln(RSS/N) + 2k and N ln(RSS/N) + k ln N, summed over stations; reported, not used) and the
capacity verdict (:func:`rampnet.coordinator.identification.validation.capacity_reason`). The chosen
value has the lowest score among the candidates that pass the capacity rule and that the
validation accepted in the most folds (ties go to fewer parameters; if no candidate passes the
capacity rule, among all with a score): a value whose rollouts leave the physical range in some
folds is not chosen for a slightly lower mean error. Its all-seeds fit is the model.

Cost: (folds + 1) fits per candidate. With fewer than two fitting seeds there is nothing to
leave out: the configured value is used, and the selection says so.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from tabulate import tabulate

from rampnet.common.errors import ConfigError
from rampnet.coordinator.identification.dataset import Dataset
from rampnet.coordinator.identification.dmdc import DMDcConfig, DMDcModel
from rampnet.coordinator.identification.sindyc import SINDYcConfig, SINDYcModel
from rampnet.coordinator.identification.topology import Topology
from rampnet.coordinator.identification.validation import (
    ValidationConfig,
    capacity_reason,
    predict_batch,
    validate,
)

__all__ = [
    "DEFAULT_THRESHOLDS",
    "CVRow",
    "Selection",
    "SelectionConfig",
    "select_rank",
    "select_threshold",
]

#: STLSQ thresholds tried on normalised library columns (SINDYc's default normalisation).
DEFAULT_THRESHOLDS = (0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0)

Model = SINDYcModel | DMDcModel


@dataclass(frozen=True)
class SelectionConfig:
    """Candidates and folds of the cross-validation.

    Attributes
    ----------
    thresholds : tuple of float
        STLSQ thresholds tried (>= 0, in the units of :attr:`SINDYcConfig.threshold`).
    ranks : tuple of int or None
        DMDc ranks tried (>= 1); None: every rank from 1 to n + m (+ 1 when affine).
    max_folds : int
        At most this many folds (>= 2); more fitting seeds are grouped.
    score_horizons : tuple of int or None
        Horizons averaged into the score, each one of the validation's (None: all of them).
    """

    thresholds: tuple[float, ...] = DEFAULT_THRESHOLDS
    ranks: tuple[int, ...] | None = None
    max_folds: int = 10
    score_horizons: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        thresholds = tuple(self.thresholds)
        if not thresholds or any(
            isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t) or t < 0
            for t in thresholds
        ):
            raise ConfigError(
                f"SelectionConfig.thresholds must be finite numbers >= 0, got {self.thresholds!r}"
            )
        object.__setattr__(self, "thresholds", tuple(sorted({float(t) for t in thresholds})))
        if self.ranks is not None:
            ranks = tuple(self.ranks)
            if not ranks or any(
                isinstance(r, bool) or not isinstance(r, (int, np.integer)) or r < 1 for r in ranks
            ):
                raise ConfigError(
                    f"SelectionConfig.ranks must be None or integers >= 1, got {self.ranks!r}"
                )
            object.__setattr__(self, "ranks", tuple(sorted({int(r) for r in ranks})))
        if (
            isinstance(self.max_folds, bool)
            or not isinstance(self.max_folds, (int, np.integer))
            or self.max_folds < 2
        ):
            raise ConfigError(
                f"SelectionConfig.max_folds must be an integer >= 2, got {self.max_folds!r}"
            )
        if self.score_horizons is not None:
            horizons = tuple(self.score_horizons)
            if not horizons or any(
                isinstance(h, bool) or not isinstance(h, (int, np.integer)) or h < 1
                for h in horizons
            ):
                raise ConfigError(
                    f"SelectionConfig.score_horizons must be None or integers >= 1, got "
                    f"{self.score_horizons!r}"
                )
            object.__setattr__(self, "score_horizons", tuple(sorted({int(h) for h in horizons})))


@dataclass(frozen=True)
class CVRow:
    """One candidate of the cross-validation.

    Attributes
    ----------
    value : float or int
        The threshold or rank.
    score_pct : float
        Mean over folds of the mean over horizons of the mean-over-stations RMSE (%).
    rmse_pct : dict of int to float
        Per validation horizon, mean over folds of the mean-over-stations RMSE (%).
    folds_accepted : int
        Folds whose model the validation accepted.
    n_parameters : int
        Free parameters of the fit on all fitting seeds (SINDYc: nonzero coefficients).
    max_station_parameters : int
        The most any one station has in that fit.
    fits_data : bool
        That fit passes the capacity rule.
    aic, bic : float
        Information criteria of that fit (NaN if its one-step predictions are not finite).
    """

    value: float | int
    score_pct: float
    rmse_pct: dict[int, float]
    folds_accepted: int
    n_parameters: int
    max_station_parameters: int
    fits_data: bool
    aic: float
    bic: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "value": self.value,
            "score_pct": _finite(self.score_pct),
            "rmse_pct": {str(h): _finite(v) for h, v in self.rmse_pct.items()},
            "folds_accepted": self.folds_accepted,
            "n_parameters": self.n_parameters,
            "max_station_parameters": self.max_station_parameters,
            "fits_data": self.fits_data,
            "aic": _finite(self.aic),
            "bic": _finite(self.bic),
        }


@dataclass(frozen=True)
class Selection:
    """How a threshold or rank was chosen.

    Attributes
    ----------
    parameter : {"threshold", "rank"}
    method : {"cv", "config"}
        Cross-validated, or the configured value (too few fitting seeds to cross-validate).
    chosen : float or int or None
        The value the model was fitted with (rank None: full least squares).
    rows : tuple of CVRow
        The whole table, in candidate order (empty for ``method="config"``).
    folds : tuple of tuple of int
        The seeds left out in each fold.
    horizons : tuple of int
        Horizons averaged into the score.
    persistence_score_pct : float or None
        Persistence's score over the same folds (%), for scale.
    note : str
        How the value was chosen, in a sentence.
    wall_s : float
        Wall time of the whole selection, final fit included (s).
    """

    parameter: str
    method: str
    chosen: float | int | None
    rows: tuple[CVRow, ...]
    folds: tuple[tuple[int, ...], ...]
    horizons: tuple[int, ...]
    persistence_score_pct: float | None
    note: str
    wall_s: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "parameter": self.parameter,
            "method": self.method,
            "chosen": self.chosen,
            "folds": [list(f) for f in self.folds],
            "horizons": list(self.horizons),
            "persistence_score_pct": _finite(self.persistence_score_pct),
            "note": self.note,
            "wall_s": self.wall_s,
            "table": [r.to_dict() for r in self.rows],
        }

    def table(self) -> str:
        """The CV table as Markdown (one row per candidate, the chosen one marked)."""
        if not self.rows:
            return self.note
        shown = tuple(self.rows[0].rmse_pct)
        h = "/".join(str(v) for v in shown)
        scored = "/".join(str(v) for v in self.horizons)
        headers = [self.parameter, f"score {scored} (%)", f"RMSE {h} (%)", "folds accepted",
                   "parameters (max per station)", "fits data", "AIC", "BIC"]  # fmt: skip
        rows = [
            [
                f"{r.value:g}{' **chosen**' if r.value == self.chosen else ''}",
                f"{r.score_pct:.3f}",
                " / ".join(f"{r.rmse_pct[k]:.3f}" for k in shown),
                f"{r.folds_accepted}/{len(self.folds)}",
                f"{r.n_parameters} ({r.max_station_parameters})",
                "yes" if r.fits_data else "no",
                f"{r.aic:.1f}",
                f"{r.bic:.1f}",
            ]
            for r in self.rows
        ]
        # The cells are formatted above; tabulate must not parse them back into numbers.
        return tabulate(rows, headers, tablefmt="github", disable_numparse=True)


def _finite(value: float | None) -> float | None:
    return float(value) if value is not None and math.isfinite(value) else None


def _folds(seeds: Sequence[int], max_folds: int) -> tuple[tuple[int, ...], ...]:
    ordered = sorted(seeds)
    if len(ordered) <= max_folds:
        return tuple((s,) for s in ordered)
    return tuple(tuple(int(s) for s in g) for g in np.array_split(ordered, max_folds))


def _score(
    report: Any, horizons: Sequence[int], persistence: bool = False
) -> tuple[float, dict[int, float]]:
    """(score over ``horizons``, mean RMSE at every validation horizon) of one fold (%)."""
    per_h = {}
    for h in report.horizons:
        value = report.mean_persistence(h) if persistence else report.mean_rmse(h)
        per_h[h] = value if report.n_windows[h] else math.nan
    used = [per_h[h] for h in horizons if report.n_windows[h]]
    if not used:
        return math.nan, per_h
    score = float(np.mean(used))
    return (score if math.isfinite(score) else math.inf), per_h


def _criteria(model: Model, data: Dataset) -> tuple[float, float]:
    """(AIC, BIC) from the one-step residuals on ``data``, summed over stations."""
    with np.errstate(all="ignore"):
        residuals = np.vstack([predict_batch(model, t.x[:-1], t.u) - t.x[1:] for t in data])
    if not np.all(np.isfinite(residuals)):
        return math.nan, math.nan
    n_obs = residuals.shape[0]
    rss = np.maximum(np.sum(residuals**2, axis=0), np.finfo(float).tiny)
    k = model.parameter_counts()
    fit = n_obs * np.log(rss / n_obs)
    return float(np.sum(fit + 2 * k)), float(np.sum(fit + k * math.log(n_obs)))


def _cross_validate(
    data: Dataset,
    parameter: str,
    candidates: Sequence[Any],
    fit: Callable[[Dataset, Any], Model],
    config: SelectionConfig,
    validation: ValidationConfig,
) -> tuple[Model, Selection]:
    started = time.perf_counter()
    horizons = config.score_horizons or validation.horizons
    if not set(horizons) <= set(validation.horizons):
        raise ConfigError(
            f"SelectionConfig.score_horizons {horizons} must be among the validation's "
            f"horizons {validation.horizons}"
        )
    folds = _folds(data.seeds, config.max_folds)
    splits = [data.split_by_seed(fold) for fold in folds]
    rows, models = [], []
    persistence: list[float] = []
    for value in candidates:
        scores: list[float] = []
        per_h: dict[int, list[float]] = {h: [] for h in validation.horizons}
        accepted = 0
        for train, test in splits:
            report = validate(fit(train, value), test, validation)
            score, by_h = _score(report, horizons)
            scores.append(score)
            for h in validation.horizons:
                per_h[h].append(by_h[h])
            accepted += report.accepted
            if len(persistence) < len(splits):
                persistence.append(_score(report, horizons, persistence=True)[0])
        model = fit(data, value)
        counts = model.parameter_counts()
        aic, bic = _criteria(model, data)
        rows.append(
            CVRow(
                value=value,
                score_pct=float(np.mean(scores)),
                rmse_pct={h: float(np.mean(v)) for h, v in per_h.items()},
                folds_accepted=int(accepted),
                n_parameters=int(counts.sum()),
                max_station_parameters=int(counts.max()),
                fits_data=capacity_reason(model, validation) is None,
                aic=aic,
                bic=bic,
            )
        )
        models.append(model)
    admissible = [i for i, r in enumerate(rows) if r.fits_data and math.isfinite(r.score_pct)]
    pool = admissible or [i for i, r in enumerate(rows) if not math.isnan(r.score_pct)]
    pool = pool or list(range(len(rows)))
    most = max(rows[i].folds_accepted for i in pool)
    pool = [i for i in pool if rows[i].folds_accepted == most]
    best = min(pool, key=lambda i: (rows[i].score_pct, rows[i].n_parameters))
    chosen = rows[best].value
    left_out = "seed" if len(folds) == len(data.seeds) else "group"
    note = (
        f"{parameter} {chosen:g} chosen by leave-one-{left_out}-out cross-validation over "
        f"{len(folds)} folds of the fitting seeds {list(data.seeds)}: lowest mean "
        f"{'/'.join(map(str, horizons))}-step RMSE ({rows[best].score_pct:.3f} %) of the "
        f"candidates accepted in {most}/{len(folds)} folds"
        + ("" if admissible else "; no candidate passes the capacity rule")
    )
    selection = Selection(
        parameter=parameter,
        method="cv",
        chosen=chosen,
        rows=tuple(rows),
        folds=folds,
        horizons=horizons,
        persistence_score_pct=float(np.mean(persistence)) if persistence else None,
        note=note,
        wall_s=time.perf_counter() - started,
    )
    return models[best], selection


def _configured(
    data: Dataset, parameter: str, value: Any, fit: Callable[[Dataset, Any], Model]
) -> tuple[Model, Selection]:
    started = time.perf_counter()
    model = fit(data, value)
    shown = "full" if value is None else f"{value:g}"
    note = (
        f"cross-validation needs at least 2 fitting seeds, got {list(data.seeds)}: "
        f"{parameter} {shown} from the configuration"
    )
    selection = Selection(
        parameter, "config", value, (), (), (), None, note, time.perf_counter() - started
    )
    return model, selection


def select_threshold(
    data: Dataset,
    config: SINDYcConfig | None = None,
    topology: Topology | None = None,
    *,
    selection: SelectionConfig | None = None,
    validation: ValidationConfig | None = None,
) -> tuple[SINDYcModel, Selection]:
    """SINDYc with the STLSQ threshold chosen by cross-validation over ``data``'s seeds.

    Parameters
    ----------
    data : Dataset
        The fitting data only (never the held-out seeds).
    config : SINDYcConfig, optional
        Every other setting; its ``threshold`` is used when ``data`` has a single seed.
    topology : Topology, optional
        For the local library.
    selection, validation : optional
        Candidates and folds; horizons of the score and the capacity rule.

    Returns
    -------
    (SINDYcModel, Selection)
        The fit on all of ``data`` with the chosen threshold, and how it was chosen.
    """
    config = config or SINDYcConfig()
    selection = selection or SelectionConfig()

    def fit(d: Dataset, threshold: float) -> SINDYcModel:
        return SINDYcModel.fit(d, dataclasses.replace(config, threshold=threshold), topology)

    if len(data.seeds) < 2:
        return _configured(data, "threshold", config.threshold, fit)  # type: ignore[return-value]
    return _cross_validate(  # type: ignore[return-value]
        data, "threshold", selection.thresholds, fit, selection, validation or ValidationConfig()
    )


def select_rank(
    data: Dataset,
    config: DMDcConfig | None = None,
    *,
    selection: SelectionConfig | None = None,
    validation: ValidationConfig | None = None,
) -> tuple[DMDcModel, Selection]:
    """DMDc with the truncation rank chosen by cross-validation over ``data``'s seeds.

    Parameters
    ----------
    data : Dataset
        The fitting data only.
    config : DMDcConfig, optional
        Every other setting; its ``rank`` is used when ``data`` has a single seed.
    selection, validation : optional
        As for :func:`select_threshold`; ranks default to 1 .. n + m (+ 1 when affine).

    Returns
    -------
    (DMDcModel, Selection)
    """
    config = config or DMDcConfig()
    selection = selection or SelectionConfig()

    def fit(d: Dataset, rank: int | None) -> DMDcModel:
        return DMDcModel.fit(d, dataclasses.replace(config, rank=rank))

    if len(data.seeds) < 2:
        return _configured(data, "rank", config.rank, fit)  # type: ignore[return-value]
    full = len(data.station_ids) + len(data.meter_ids) + int(config.affine)
    ranks = selection.ranks or tuple(range(1, full + 1))
    return _cross_validate(  # type: ignore[return-value]
        data, "rank", ranks, fit, selection, validation or ValidationConfig()
    )
