"""Per-station target occupancy: the critical occupancy of a fitted fundamental diagram.

Each station's (occupancy, flow) samples are fitted with a triangular fundamental diagram through
the origin,

    q(o) = v o                       for o <= o_c,
    q(o) = v o_c - w (o - o_c)       for o >  o_c,

by least squares over a grid of break points o_c (for each candidate, v and w are linear least
squares). The target is the occupancy of maximum flow, o_c, with a bootstrap confidence interval
(resampling the samples). The configured fallback ô is used instead, with the reason, when

* there are too few samples;
* the data do not reach congestion: fewer than ``min_congested`` samples lie more than
  ``congested_margin_pct`` past the fitted o_c;
* the flow does not fall past the peak: the fitted drop from the peak to the highest observed
  occupancy is less than ``min_drop_pct`` of the capacity;
* the confidence interval is wider than ``max_ci_width_pct``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from rampnet.common.checks import config_integer, config_nonnegative, config_positive
from rampnet.common.errors import ConfigError, ModelError
from rampnet.coordinator.identification.dataset import Dataset

__all__ = [
    "FDFit",
    "StationTarget",
    "TargetConfig",
    "estimate_targets",
    "fit_triangular_fd",
    "target_vector",
    "targets_from_dicts",
]


def _at_most(name: str, value: float, high: float) -> None:
    if value > high:
        raise ConfigError(f"TargetConfig.{name} must be <= {high:g}, got {value!r}")


@dataclass(frozen=True)
class TargetConfig:
    """Settings of the critical-occupancy estimate.

    Attributes
    ----------
    fallback_pct : float
        ô used when the data do not support an estimate (%), in (0, 100).
    n_bootstrap : int
        Bootstrap resamples for the confidence interval (>= 10).
    ci_level : float
        Confidence level of the interval, in (0, 1).
    max_ci_width_pct : float
        Widest acceptable interval (% points).
    min_samples : int
        Fewest (occupancy, flow) samples per station.
    min_congested : int
        Fewest samples clearly past the peak (see ``congested_margin_pct``).
    congested_margin_pct : float
        A sample is past the peak when its occupancy exceeds o_c by more than this (%).
    min_drop_pct : float
        Smallest fitted flow drop past the peak, w (o_max - o_c), as % of the capacity.
    grid_step_pct : float
        Spacing of the candidate break points (%).
    seed : int
        Seed of the bootstrap.
    """

    fallback_pct: float = 15.0
    n_bootstrap: int = 200
    ci_level: float = 0.95
    max_ci_width_pct: float = 6.0
    min_samples: int = 20
    min_congested: int = 5
    congested_margin_pct: float = 2.0
    min_drop_pct: float = 5.0
    grid_step_pct: float = 0.1
    seed: int = 0

    def __post_init__(self) -> None:
        owner = "TargetConfig"
        _at_most("fallback_pct", config_positive(owner, "fallback_pct", self.fallback_pct), 100.0)
        config_integer(owner, "n_bootstrap", self.n_bootstrap, low=10)
        _at_most("ci_level", config_positive(owner, "ci_level", self.ci_level), 0.999)
        config_positive(owner, "max_ci_width_pct", self.max_ci_width_pct)
        config_integer(owner, "min_samples", self.min_samples, low=3)
        config_integer(owner, "min_congested", self.min_congested, low=1)
        config_nonnegative(owner, "congested_margin_pct", self.congested_margin_pct)
        config_nonnegative(owner, "min_drop_pct", self.min_drop_pct)
        config_positive(owner, "grid_step_pct", self.grid_step_pct)
        config_integer(owner, "seed", self.seed, low=0)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class FDFit:
    """A triangular fundamental diagram fitted to one station.

    Attributes
    ----------
    critical_pct : float
        Break point o_c (%): occupancy of maximum flow.
    free_slope : float
        v (veh/h per %).
    congested_slope : float
        w (veh/h per %); > 0 when the flow falls past the peak.
    capacity_veh_h : float
        v o_c (veh/h).
    rmse_veh_h : float
        Root-mean-square residual (veh/h).
    """

    critical_pct: float
    free_slope: float
    congested_slope: float
    capacity_veh_h: float
    rmse_veh_h: float


@dataclass(frozen=True)
class StationTarget:
    """Target occupancy of one station.

    Attributes
    ----------
    station_id : str
    target_pct : float
        The occupancy to regulate to (%).
    ci_low_pct, ci_high_pct : float or None
        Bootstrap interval of the estimated critical occupancy (%), when computed.
    source : {"fd", "fallback"}
    reason : str
        Why this source (e.g. "data do not reach congestion: ...").
    n_samples : int
    fd : FDFit or None
        The full-sample fit, when there was one.
    """

    station_id: str
    target_pct: float
    ci_low_pct: float | None
    ci_high_pct: float | None
    source: str
    reason: str
    n_samples: int
    fd: FDFit | None = None

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["fd"] = asdict(self.fd) if self.fd is not None else None
        return data


def targets_from_dicts(items: Iterable[Mapping[str, Any]]) -> tuple[StationTarget, ...]:
    """Inverse of :meth:`StationTarget.to_dict` over a list (ModelError naming a bad field)."""
    out = []
    for i, item in enumerate(items):
        try:
            fd = item.get("fd")
            out.append(
                StationTarget(
                    station_id=str(item["station_id"]),
                    target_pct=float(item["target_pct"]),
                    ci_low_pct=None if item["ci_low_pct"] is None else float(item["ci_low_pct"]),
                    ci_high_pct=None if item["ci_high_pct"] is None else float(item["ci_high_pct"]),
                    source=str(item["source"]),
                    reason=str(item["reason"]),
                    n_samples=int(item["n_samples"]),
                    fd=FDFit(**fd) if fd is not None else None,
                )
            )
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ModelError(f"targets[{i}] is malformed: {exc!r}") from None
        if out[-1].source not in ("fd", "fallback"):
            raise ModelError(
                f"targets[{i}].source must be 'fd' or 'fallback', got {out[-1].source!r}"
            )
    return tuple(out)


def target_vector(targets: Sequence[StationTarget], station_ids: Sequence[str]) -> np.ndarray:
    """Targets in ``station_ids`` order, shape (n,) %; ModelError if a station is missing."""
    by_id = {t.station_id: t.target_pct for t in targets}
    missing = [s for s in station_ids if s not in by_id]
    if missing:
        raise ModelError(f"no target for station(s) {missing}")
    return np.array([by_id[s] for s in station_ids], dtype=float)


def _grid(occ: np.ndarray, step: float) -> np.ndarray:
    low = max(float(np.quantile(occ, 0.05)), step)
    high = float(occ.max())
    if high <= low:
        return np.array([high])
    return np.arange(low, high + step / 2, step)


def _solve(weights: np.ndarray, occ: np.ndarray, flow: np.ndarray, grid: np.ndarray):
    """Best break point for each weight row: returns (o_c, v, w, sse), each shape (B,)."""
    f1 = np.minimum(occ[None, :], grid[:, None])  # (G, N)
    f2 = -np.maximum(occ[None, :] - grid[:, None], 0.0)
    s11 = weights @ (f1 * f1).T  # (B, G)
    s22 = weights @ (f2 * f2).T
    s12 = weights @ (f1 * f2).T
    r1 = weights @ (f1 * flow).T
    r2 = weights @ (f2 * flow).T
    qq = weights @ (flow * flow)  # (B,)
    det = s11 * s22 - s12 * s12
    singular = det <= 1e-12 * np.maximum(s11 * s22, 1e-300)
    safe = np.where(singular, 1.0, det)
    v = np.where(singular, r1 / np.maximum(s11, 1e-300), (s22 * r1 - s12 * r2) / safe)
    w = np.where(singular, 0.0, (s11 * r2 - s12 * r1) / safe)
    sse = qq[:, None] - v * r1 - w * r2
    sse = np.where(v > 0, sse, np.inf)
    best = np.argmin(sse, axis=1)
    rows = np.arange(weights.shape[0])
    return grid[best], v[rows, best], w[rows, best], sse[rows, best]


def fit_triangular_fd(
    occupancy: np.ndarray, flow: np.ndarray, grid_step_pct: float = 0.25
) -> FDFit:
    """Least-squares triangular fundamental diagram through the origin.

    Parameters
    ----------
    occupancy : ndarray, shape (N,)
        Occupancy samples (%).
    flow : ndarray, shape (N,)
        Flow samples (veh/h).
    grid_step_pct : float
        Spacing of the candidate break points (%).

    Returns
    -------
    FDFit
    """
    occ = np.asarray(occupancy, dtype=float).ravel()
    q = np.asarray(flow, dtype=float).ravel()
    if occ.shape != q.shape or occ.size < 3:
        raise ModelError(
            f"need matching occupancy and flow samples (>= 3), got {occ.shape} and {q.shape}"
        )
    oc, v, w, sse = _solve(np.ones((1, occ.size)), occ, q, _grid(occ, grid_step_pct))
    return FDFit(
        critical_pct=float(oc[0]),
        free_slope=float(v[0]),
        congested_slope=float(w[0]),
        capacity_veh_h=float(v[0] * oc[0]),
        rmse_veh_h=float(math.sqrt(max(sse[0], 0.0) / occ.size)),
    )


def _bootstrap_ci(
    occ: np.ndarray, flow: np.ndarray, config: TargetConfig, rng: np.random.Generator
) -> tuple[float, float]:
    """Percentile bootstrap interval of the fitted critical occupancy (%), by scipy.

    The resampled (occupancy, flow) pairs enter the fit as weights (how often each sample was
    drawn), so every resample's fit runs in one vectorised solve.
    """
    from scipy.stats import bootstrap

    grid = _grid(occ, config.grid_step_pct)

    def critical(index: np.ndarray, axis: int = -1) -> np.ndarray:
        # index: (..., n) sample indices along the last axis (scipy's ``axis``), one row a draw
        draws = np.atleast_2d(index).reshape(-1, occ.size)
        counts = np.zeros(draws.shape)
        np.add.at(counts, (np.arange(draws.shape[0])[:, None], draws), 1.0)
        return _solve(counts, occ, flow, grid)[0].reshape(np.shape(index)[:-1])

    result = bootstrap(
        (np.arange(occ.size),),
        critical,
        n_resamples=config.n_bootstrap,
        confidence_level=config.ci_level,
        method="percentile",
        vectorized=True,
        rng=rng,
    )
    return float(result.confidence_interval.low), float(result.confidence_interval.high)


def _station_target(
    sid: str, occ: np.ndarray, flow: np.ndarray, config: TargetConfig, rng: np.random.Generator
) -> StationTarget:
    n = occ.size

    def fallback(
        reason: str, fd: FDFit | None = None, ci: tuple[float, float] | None = None
    ) -> StationTarget:
        low, high = ci if ci is not None else (None, None)
        return StationTarget(sid, config.fallback_pct, low, high, "fallback", reason, n, fd)

    if n < config.min_samples:
        return fallback(f"only {n} samples (need {config.min_samples})")
    if float(occ.max() - occ.min()) <= config.grid_step_pct:
        return fallback("occupancy does not vary in the data")
    fd = fit_triangular_fd(occ, flow, config.grid_step_pct)
    past = int(np.sum(occ > fd.critical_pct + config.congested_margin_pct))
    if past < config.min_congested:
        return fallback(
            f"data do not reach congestion: {past} samples above "
            f"{fd.critical_pct + config.congested_margin_pct:.1f} % (fitted peak "
            f"{fd.critical_pct:.1f} % + {config.congested_margin_pct:g}), need "
            f"{config.min_congested}",
            fd,
        )
    drop = fd.congested_slope * (float(occ.max()) - fd.critical_pct)
    if fd.congested_slope <= 0 or drop < config.min_drop_pct / 100.0 * fd.capacity_veh_h:
        return fallback(
            f"flow does not fall past the fitted peak at "
            f"{fd.critical_pct:.1f} % (fitted drop {drop:.0f} veh/h, need "
            f"{config.min_drop_pct:g} % of {fd.capacity_veh_h:.0f} veh/h)",
            fd,
        )
    low, high = _bootstrap_ci(occ, flow, config, rng)
    if high - low > config.max_ci_width_pct:
        return fallback(
            f"{100 * config.ci_level:g} % interval [{low:.1f}, {high:.1f}] % is wider than "
            f"{config.max_ci_width_pct:g} %",
            fd,
            (low, high),
        )
    return StationTarget(
        sid,
        fd.critical_pct,
        low,
        high,
        "fd",
        f"triangular FD: peak {fd.capacity_veh_h:.0f} veh/h at {fd.critical_pct:.2f} %, "
        f"{past} samples past it",
        n,
        fd,
    )


def estimate_targets(
    dataset: Dataset, config: TargetConfig | None = None
) -> tuple[StationTarget, ...]:
    """Target occupancy of every station from all of a dataset's (occupancy, flow) samples.

    Parameters
    ----------
    dataset : Dataset
        Its ``x`` (%) and ``flow`` (veh/h), pooled over trajectories.
    config : TargetConfig, optional

    Returns
    -------
    tuple of StationTarget, shape (n,)
        In ``dataset.station_ids`` order.
    """
    config = config or TargetConfig()
    occ = np.vstack([t.x for t in dataset])
    flow = np.vstack([t.flow for t in dataset])
    rng = np.random.default_rng(config.seed)
    return tuple(
        _station_target(sid, occ[:, i], flow[:, i], config, rng)
        for i, sid in enumerate(dataset.station_ids)
    )
