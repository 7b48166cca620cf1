"""SINDYc: a sparse polynomial model of the stations' occupancy dynamics, fitted with pysindy.

Model (the study's Methodology section)::

    dx/dt = f(x, u) = Xi theta(x, s u),   x(k+1) = x(k) + h f(x(k), u(k)),   h = 1 control step

with theta the polynomial library of the given degree over [x, s u] (constant, linear, quadratic
and mixed terms), s = ``u_scale`` (the study scaled rates by 1/10), and Xi found by STLSQ.
Time is measured in control steps, so f is in % per control step.

Pairing of x and u for pysindy. A trajectory has T states and T-1 rates, u[k] applied between
x[k] and x[k+1]. The derivative is computed by the configured pysindy differentiation method on
the full state sequence x[0..T-1] of each trajectory separately, then the T-1 samples
(x[k], u[k]) -> x_dot[k], k = 0..T-2, of every trajectory are stacked as rows of one regression;
x[T-1] only enters through the differences. Nothing is padded and no difference straddles two
trajectories.

* ``differentiation="forward"`` (default): pysindy ``FiniteDifference(order=1)``, i.e.
  x_dot[k] = x[k+1] - x[k]. Then the regression is exactly the one-step-ahead fit of the discrete
  model the MPC uses: x(k+1) - x(k) = f(x(k), u(k)).
* ``differentiation="centered"``: pysindy's default ``FiniteDifference()`` (second-order,
  centred: (x[k+1] - x[k-1]) / 2), the study's choice. It smooths noise but mixes the responses
  to u[k-1] and u[k], which biases the discrete step x(k+1) = x(k) + f.
* ``differentiation="smoothed"``: pysindy's ``SmoothedFiniteDifference(order=1)`` (Savitzky-Golay
  window ``smoothing_window``, order 2, then forward differences); the library then sees the
  smoothed states too, as in pysindy's SINDy. The model still predicts raw occupancy.

Regression. Each regression is pysindy's ``PolynomialLibrary(degree)`` over its variables
(optionally without the u u monomials, ``input_products=False``), evaluated on the variables
optionally centred and scaled (``center``, ``x_scale``), then pysindy's ``STLSQ`` (or bagged
STLSQs in an ``EnsembleOptimizer``, ``ensemble``). A fit on centred or scaled variables is
expanded back into monomials of (x, s u), so every model has the same stored form.

Libraries:

* ``"full"``: one multi-output STLSQ regression on the library over all n + m variables (with the
  study's settings, coefficient for coefficient what ``SINDy(PolynomialLibrary(degree), STLSQ)``
  gives); C(n+m+degree, degree) terms per station (120 for the study's 8 stations and 6 meters).
* ``"local"``: station i's derivative may only use the stations and meters within
  ``neighbourhood`` hops of it (:mod:`rampnet.coordinator.identification.topology`). Each station is
  one small STLSQ regression on the pysindy ``PolynomialLibrary`` of its own variables, so the terms
  grow linearly with the network. The result is one coefficient matrix over the union of all
  stations' monomials, zero outside each station's neighbourhood.

After fitting, prediction and Jacobians are plain numpy on the stored coefficients and exponents
(:class:`rampnet.coordinator.identification.library.PolynomialTerms`); pysindy is not called at
prediction time.
"""

from __future__ import annotations

import itertools
import math
import time
import warnings
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from rampnet.common.checks import config_integer, config_nonnegative, config_positive
from rampnet.common.errors import ConfigError, ModelError
from rampnet.coordinator.identification._threads import blas_limit
from rampnet.coordinator.identification.dataset import Dataset, Trajectory, check_sample_weight
from rampnet.coordinator.identification.library import PolynomialTerms, feature_name, sort_powers
from rampnet.coordinator.identification.topology import Topology

__all__ = [
    "DIFFERENTIATION_METHODS",
    "LIBRARY_KINDS",
    "SINDYcConfig",
    "SINDYcModel",
    "differentiate",
    "variable_names",
]

#: Accepted values of :attr:`SINDYcConfig.differentiation`.
DIFFERENTIATION_METHODS = ("forward", "centered", "smoothed")
#: Accepted values of :attr:`SINDYcConfig.library`.
LIBRARY_KINDS = ("full", "local")


@dataclass(frozen=True)
class SINDYcConfig:
    """Settings of a SINDYc fit.

    Defaults: tuned on glendale (leave-one-seed-out over five ALINEA + dither runs; BENCHMARKS.md,
    issue 4). The study's settings are :meth:`study` (the defaults before tuning). With them, 60
    samples and 120 terms per station, nearly every term survives the 2e-4 threshold and the
    unregularised refit (``unbias``) interpolates the data: the model was rejected and its
    rollouts ran off to 1e67 %. The tuned settings differ in four ways:

    * ``normalize_columns=True``: STLSQ thresholds and shrinks the coefficients of unit-norm
      library columns, so the ridge acts on x, u, x x and x u terms alike;
    * ``unbias=False``: the ridge (``alpha=0.1``) is kept, it is what makes the rollouts stable;
    * ``threshold=0.1``, on those normalised coefficients, prunes the weakest terms. On
      glendale anything from 0.05 to 2 fits equally well, and the local library hardly depends
      on it. The full library does: the ridge spreads the fit thinly over its thousands of
      correlated columns. With 60 samples, 2 zeroed every coefficient on synthetic 25- and
      50-station corridors, and on the recorded 100-station corridor 0.5 left 21 (a persistence
      model, rejected) where 0.1 gave an accepted one (at 50 stations 4-step RMSE 1.79 % with
      0.5, 1.33 % with 0.1). Normalised coefficients grow like sqrt(samples);
    * ``input_products=False`` (no u u terms) and ``neighbourhood=2`` for the local library.

    The target stays the forward difference x(k+1) - x(k): this *is* the discrete-map fit (what
    pysindy's ``DiscreteSINDy`` does, but with x(k+1) - x(k) as the target the ridge pulls
    towards persistence, x(k+1) = x(k), instead of towards x(k+1) = 0, which was worse). Also
    tried on glendale: centred columns (worse, unstable unless alpha >= 3), ``"centered"`` and
    ``"smoothed"`` derivatives (worse), degree 1 (worse), rescaling x and u (no effect with
    normalised columns), bagging with 20 models (within 0.04 % of the single fit at 4 steps,
    for 5-10 times the fit time).

    Attributes
    ----------
    degree : int
        Polynomial degree of the library (>= 1).
    threshold : float
        STLSQ threshold on coefficients (>= 0): in model units (% per step per feature unit),
        or, with ``normalize_columns``, on the coefficients of the unit-norm library columns.
    alpha : float
        STLSQ ridge weight (>= 0); pysindy's default 0.05 (the study's "lambda = 0.05").
    u_scale : float
        Rates enter the library as ``u * u_scale`` (veh/h -> model units), > 0.
    differentiation : {"forward", "centered", "smoothed"}
        Numerical derivative over control steps, see the module docstring.
    library : {"full", "local"}
        Full polynomial library, or the topology-restricted one.
    neighbourhood : int
        Station hops for ``library="local"`` (>= 0).
    max_iter : int
        STLSQ iterations.
    normalize_columns : bool
        STLSQ's column normalisation before thresholding.
    unbias : bool
        STLSQ's unregularised refit on the selected terms. With fewer samples than selected
        terms this refit is an interpolation that undoes the ridge.
    input_products : bool
        Keep the monomials of degree >= 2 in the rates (u_j u_l, u_j^2); False keeps x, u, x x
        and x u terms only.
    center : bool
        Fit on variables centred at the fitting data's mean (x - x̄, s u - s ū); the result is
        expanded back to monomials of (x, s u), so the stored model is the same kind.
    x_scale : float
        Occupancy enters the regression as ``x * x_scale`` (e.g. 0.01 for a fraction), > 0;
        expanded back like ``center``. Only matters without ``normalize_columns``.
    ensemble : int
        0 or 1: one STLSQ fit. >= 2: pysindy's ``EnsembleOptimizer`` with bagging, that many
        bootstrap fits, median coefficients.
    ensemble_seed : int
        Seed of the bootstrap draws (numpy's global generator, restored afterwards).
    smoothing_window : int
        Savitzky-Golay window (odd, >= 3, polynomial order 2) of ``differentiation="smoothed"``.
    """

    degree: int = 2
    threshold: float = 0.1
    alpha: float = 0.1
    u_scale: float = 0.1
    differentiation: str = "forward"
    library: str = "full"
    neighbourhood: int = 2
    max_iter: int = 20
    normalize_columns: bool = True
    unbias: bool = False
    input_products: bool = False
    center: bool = False
    x_scale: float = 1.0
    ensemble: int = 0
    ensemble_seed: int = 0
    smoothing_window: int = 5

    def __post_init__(self) -> None:
        owner = "SINDYcConfig"
        numbers: dict[str, float] = {
            "threshold": config_nonnegative(owner, "threshold", self.threshold),
            "alpha": config_nonnegative(owner, "alpha", self.alpha),
            "u_scale": config_positive(owner, "u_scale", self.u_scale),
            "x_scale": config_positive(owner, "x_scale", self.x_scale),
        }
        lows = {"degree": 1, "neighbourhood": 0, "max_iter": 1, "ensemble": 0,
                "ensemble_seed": 0, "smoothing_window": 3}  # fmt: skip
        integers = {name: config_integer(owner, name, getattr(self, name), low=low)
                    for name, low in lows.items()}  # fmt: skip
        for name, value in {**numbers, **integers}.items():
            object.__setattr__(self, name, value)
        if self.smoothing_window % 2 == 0:
            raise ConfigError(
                f"SINDYcConfig.smoothing_window must be odd, got {self.smoothing_window!r}"
            )
        if self.differentiation not in DIFFERENTIATION_METHODS:
            raise ConfigError(
                f"SINDYcConfig.differentiation must be one of "
                f"{DIFFERENTIATION_METHODS}, got {self.differentiation!r}"
            )
        if self.library not in LIBRARY_KINDS:
            raise ConfigError(
                f"SINDYcConfig.library must be one of {LIBRARY_KINDS}, got {self.library!r}"
            )
        for name in ("normalize_columns", "unbias", "input_products", "center"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(
                    f"SINDYcConfig.{name} must be true or false, got {getattr(self, name)!r}"
                )

    @classmethod
    def study(cls, **changes: Any) -> SINDYcConfig:
        """The study's settings (and this module's defaults before tuning): degree-2 library
        over [x, u/10] with every u u term, STLSQ threshold 2e-4 and ridge 0.05 followed by the
        unregularised refit, raw (uncentred, unnormalised) columns, no ensemble, 1-hop local
        library, forward differences (the study's code took pysindy's centred default:
        ``study(differentiation="centered")``). ``changes`` override any of them."""
        base = {
            "degree": 2, "threshold": 2e-4, "alpha": 0.05, "u_scale": 0.1,
            "differentiation": "forward", "max_iter": 20, "normalize_columns": False,
            "unbias": True, "input_products": True, "center": False, "x_scale": 1.0,
            "ensemble": 0, "neighbourhood": 1,
        }  # fmt: skip
        return cls(**{**base, **changes})

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SINDYcConfig:
        """Inverse of :meth:`to_dict` (unknown keys rejected).

        Missing keys take the study's values (:meth:`study`): model files written before an
        option existed were fitted the study's way.
        """
        known = set(cls.__dataclass_fields__)
        unknown = set(data) - known
        if unknown:
            raise ConfigError(f"SINDYcConfig: unknown key(s) {sorted(unknown)}")
        return cls.study(**dict(data))


def variable_names(station_ids: Sequence[str], meter_ids: Sequence[str]) -> tuple[str, ...]:
    """Library variable names: ``x[<station>]`` then ``u[<meter>]`` (u scaled by ``u_scale``).

    Brackets keep names readable when ids contain spaces (``x[CA-134E #1] u[CA-2S OR #1]``).
    """
    return tuple(f"x[{s}]" for s in station_ids) + tuple(f"u[{m}]" for m in meter_ids)


def _differentiation(method: str, window: int = 5) -> Any:
    import pysindy as ps

    if method == "forward":
        return ps.FiniteDifference(order=1)
    if method == "smoothed":
        return ps.SmoothedFiniteDifference(
            order=1, smoother_kws={"window_length": window, "polyorder": 2}, save_smooth=True
        )
    return ps.FiniteDifference()


def differentiate(x: np.ndarray, method: str = "forward", *, window: int = 5) -> np.ndarray:
    """Numerical time derivative of one trajectory's states over control steps (h = 1).

    Parameters
    ----------
    x : ndarray, shape (T, n)
        Occupancy (%).
    method : {"forward", "centered", "smoothed"}
    window : int
        Savitzky-Golay window (odd, >= 3) of ``"smoothed"``; shorter trajectories are not
        smoothed.

    Returns
    -------
    ndarray, shape (T, n)
        dx/dt (% per control step); row k pairs with (x[k], u[k]) for k < T-1.
    """
    return _derivative_and_states(np.asarray(x, dtype=np.float64), method, window)[0]


def _derivative_and_states(
    x: np.ndarray, method: str, window: int
) -> tuple[np.ndarray, np.ndarray]:
    """(dx/dt, the states the library sees): the smoothed states for ``"smoothed"``."""
    if method not in DIFFERENTIATION_METHODS:
        raise ConfigError(
            f"differentiation must be one of {DIFFERENTIATION_METHODS}, got {method!r}"
        )
    if x.shape[0] < 2:
        raise ModelError("need at least 2 states to differentiate")
    if x.shape[0] == 2 or method == "forward" or (method == "smoothed" and x.shape[0] < window):
        # FiniteDifference(order=1) is the forward difference; with 2 points the centred
        # stencil does not fit, and the forward difference is the only one.
        return np.asarray(_differentiation("forward")(x, 1.0)), x
    diff = _differentiation(method, window)
    x_dot = np.asarray(diff(x, 1.0))
    if method == "smoothed":
        return x_dot, np.asarray(diff.smoothed_x_)
    return x_dot, x


def _samples(traj: Trajectory, config: SINDYcConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x[:T-1], u * u_scale, x_dot[:T-1]) of one trajectory."""
    x_dot, x = _derivative_and_states(traj.x, config.differentiation, config.smoothing_window)
    return x[:-1], traj.u * config.u_scale, x_dot[:-1]


def _optimizer(config: SINDYcConfig) -> Any:
    import pysindy as ps

    stlsq = ps.STLSQ(
        threshold=config.threshold,
        alpha=config.alpha,
        max_iter=config.max_iter,
        normalize_columns=config.normalize_columns,
        unbias=config.unbias,
    )
    if config.ensemble <= 1:
        return stlsq
    # Bagging: n_models STLSQ fits on bootstrap resamples of the rows, median coefficients.
    return ps.EnsembleOptimizer(stlsq, bagging=True, n_models=config.ensemble)


@contextmanager
def _seeded(seed: int) -> Iterator[None]:
    """pysindy's EnsembleOptimizer draws from numpy's global generator: seed it, then restore."""
    state = np.random.get_state()  # noqa: NPY002
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def _library(
    z: np.ndarray, config: SINDYcConfig, is_input: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(theta (K, F), powers (F, d)): pysindy's PolynomialLibrary over z, minus u u terms.

    With ``config.input_products`` False, monomials of total degree >= 2 in the inputs (u_j u_l,
    u_j^2) are dropped; the set stays closed under lowering exponents, so a model fitted on
    centred variables is still a polynomial over this set (:func:`_to_raw`).
    """
    import pysindy as ps

    library = ps.PolynomialLibrary(degree=config.degree)
    theta = np.asarray(library.fit_transform(z))
    powers = np.asarray(library.powers_, dtype=np.int64)
    if not config.input_products:
        keep = powers[:, is_input].sum(axis=1) <= 1
        theta, powers = theta[:, keep], powers[keep]
    return theta, powers


def _to_raw(
    coefficients: np.ndarray, powers: np.ndarray, mean: np.ndarray, weight: np.ndarray
) -> np.ndarray:
    """Coefficients over monomials of w (z - mean) -> over monomials of z, same powers set.

    prod_k (w_k (z_k - mean_k))^p_k = sum over q <= p of
    prod_k w_k^p_k C(p_k, q_k) (-mean_k)^(p_k - q_k) z^q; every such z^q must be in ``powers``.
    """
    index = {row.tobytes(): j for j, row in enumerate(powers)}
    rows, cols, vals = [], [], []
    used = np.flatnonzero(np.any(coefficients != 0.0, axis=0))
    for j in used:
        p = powers[j]
        variables = np.flatnonzero(p)
        scale = float(np.prod(weight[variables] ** p[variables]))
        for lowered in itertools.product(*(range(p[k] + 1) for k in variables)):
            q = p.copy()
            factor = scale
            for k, qk in zip(variables, lowered, strict=True):
                q[k] = qk
                factor *= math.comb(int(p[k]), qk) * (-mean[k]) ** (int(p[k]) - qk)
            target = index.get(q.tobytes())
            if target is None:  # pragma: no cover - the libraries here are closed
                raise ModelError("library is not closed under lowering exponents")
            rows.append(j)
            cols.append(target)
            vals.append(factor)
    f = powers.shape[0]
    change = sp.csr_matrix((vals, (rows, cols)), shape=(f, f))
    return np.asarray((change.T @ coefficients.T).T)


def _regress(
    z: np.ndarray,
    y: np.ndarray,
    config: SINDYcConfig,
    is_input: np.ndarray,
    sample_weight: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One STLSQ regression of y (K, r) on the library over z (K, d): (coef (r, F), powers).

    ``sample_weight`` (K,) goes to STLSQ's ``fit`` (rows scaled by its square root); None fits
    unweighted, exactly as before the option existed.
    """
    mean = z.mean(axis=0) if config.center else np.zeros(z.shape[1])
    weight = np.where(is_input, 1.0, config.x_scale)
    transformed = config.center or config.x_scale != 1.0
    theta, powers = _library((z - mean) * weight, config, is_input)
    optimizer = _optimizer(config)
    with _seeded(config.ensemble_seed):
        if sample_weight is None:
            optimizer.fit(theta, y)
        else:
            optimizer.fit(theta, y, sample_weight=sample_weight)
    coefficients = np.asarray(optimizer.coef_, dtype=np.float64).reshape(y.shape[1], -1)
    if transformed:
        coefficients = _to_raw(coefficients, powers, mean, weight)
    return coefficients, powers


def _fit_full(
    samples: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    config: SINDYcConfig,
    sample_weight: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, int]:
    z = np.concatenate([np.hstack([s[0], s[1]]) for s in samples])  # rows already paired
    y = np.concatenate([s[2] for s in samples])
    n = y.shape[1]
    is_input = np.arange(z.shape[1]) >= n
    coefficients, powers = _regress(z, y, config, is_input, sample_weight)
    return coefficients, powers, powers.shape[0] * coefficients.shape[0]


def _fit_local(
    samples: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    config: SINDYcConfig,
    neighbourhood: Any,
    sample_weight: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, int]:
    z = np.concatenate([np.hstack([s[0], s[1]]) for s in samples])  # rows already paired
    y = np.concatenate([s[2] for s in samples])
    n = y.shape[1]
    d = z.shape[1]
    rows: list[tuple[np.ndarray, np.ndarray]] = []  # per station: (global powers, coef)
    candidates = 0
    for i in range(n):
        variables = neighbourhood.variables(i)
        coef, local = _regress(
            z[:, variables], y[:, i : i + 1], config, variables >= n, sample_weight
        )
        full = np.zeros((local.shape[0], d), dtype=np.int64)
        full[:, variables] = local
        rows.append((full, coef.ravel()))
        candidates += local.shape[0]
    union: dict[bytes, int] = {}
    stacked: list[np.ndarray] = []
    for full, _ in rows:
        for row in full:
            key = row.tobytes()
            if key not in union:
                union[key] = len(stacked)
                stacked.append(row)
    powers = np.array(stacked, dtype=np.int64).reshape(-1, d)
    order = sort_powers(powers)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    coefficients = np.zeros((n, powers.shape[0]))
    for i, (full, coef) in enumerate(rows):
        cols = rank[[union[row.tobytes()] for row in full]]
        coefficients[i, cols] = coef
    return coefficients, powers[order], candidates


def _weight_summary(weights: np.ndarray) -> dict[str, float]:
    """JSON-ready min, max and mean of per-sample weights (for ``fit_info``)."""
    return {
        "min": float(weights.min()),
        "max": float(weights.max()),
        "mean": float(weights.mean()),
    }


@dataclass(frozen=True, eq=False)
class SINDYcModel:
    """A fitted (or loaded) SINDYc model, a :class:`~rampnet.coordinator.model.DynamicsModel`.

    Parameters
    ----------
    station_ids : tuple of str, shape (n,)
    meter_ids : tuple of str, shape (m,)
    coefficients : ndarray, shape (n, F)
        Xi: % per control step per unit of each feature.
    powers : ndarray of int, shape (F, n + m)
        Exponents of each feature over [x (%), u * u_scale].
    u_scale : float
        Scaling of the rates inside the library.
    config : SINDYcConfig
        The settings it was fitted with.
    interval_s : float or None
        Control interval of the data (s): the model is valid for this step only.
    scenario : str or None
        Scenario name of the data.
    fit_info : mapping
        JSON-ready: ``n_trajectories``, ``n_samples`` (transitions), ``input_kind`` (what u
        was in the data: ``"rate"``, the commanded rates, or ``"served"``, the served flows;
        :mod:`rampnet.coordinator.identification.dataset`), ``n_candidate_terms`` (coefficients the
        regression could use, summed over stations), ``n_features`` (columns of
        ``coefficients``), ``n_nonzero``, ``fit_time_s``, ``warnings`` (pysindy's).

    Raises
    ------
    ModelError
        On inconsistent shapes or non-finite coefficients.
    """

    station_ids: tuple[str, ...]
    meter_ids: tuple[str, ...]
    coefficients: np.ndarray
    powers: np.ndarray
    u_scale: float
    config: SINDYcConfig = field(default_factory=SINDYcConfig)
    interval_s: float | None = None
    scenario: str | None = None
    fit_info: Mapping[str, Any] = field(default_factory=dict)
    _terms: PolynomialTerms = field(init=False, repr=False)
    _active: np.ndarray = field(init=False, repr=False)
    _scale: np.ndarray = field(init=False, repr=False)
    _hessian: Any = field(init=False, repr=False)

    kind = "sindyc"

    def __post_init__(self) -> None:
        stations, meters = tuple(self.station_ids), tuple(self.meter_ids)
        object.__setattr__(self, "station_ids", stations)
        object.__setattr__(self, "meter_ids", meters)
        n, m = len(stations), len(meters)
        if n == 0 or m == 0:
            raise ModelError("a model needs at least one station and one meter")
        coefficients = np.array(self.coefficients, dtype=np.float64, order="C")
        terms = PolynomialTerms(self.powers)
        if terms.n_variables != n + m:
            raise ModelError(
                f"powers has {terms.n_variables} variables, expected n + m = "
                f"{n + m} ({n} stations, {m} meters)"
            )
        if coefficients.shape != (n, terms.n_features):
            raise ModelError(
                f"coefficients has shape {coefficients.shape}, expected "
                f"({n}, {terms.n_features}) (stations, features)"
            )
        if not np.all(np.isfinite(coefficients)):
            raise ModelError("coefficients contain non-finite values")
        u_scale = config_positive("SINDYcModel", "u_scale", self.u_scale, error=ModelError)
        object.__setattr__(self, "u_scale", u_scale)
        coefficients.setflags(write=False)
        object.__setattr__(self, "coefficients", coefficients)
        object.__setattr__(self, "powers", terms.powers)
        object.__setattr__(self, "u_scale", float(self.u_scale))
        if self.interval_s is not None:
            object.__setattr__(self, "interval_s", float(self.interval_s))
        active = np.flatnonzero(np.any(coefficients != 0.0, axis=0))
        object.__setattr__(self, "_terms", terms.subset(active))
        active_coef = np.ascontiguousarray(coefficients[:, active])
        active_coef.setflags(write=False)
        object.__setattr__(self, "_active", active_coef)
        scale = np.concatenate([np.ones(n), np.full(m, float(self.u_scale))])
        object.__setattr__(self, "_scale", scale)
        terms_active = self._terms
        hessian = terms_active.linear_jacobian(active_coef) if terms_active.degree <= 2 else None
        object.__setattr__(self, "_hessian", hessian)
        object.__setattr__(self, "fit_info", dict(self.fit_info))

    # ------------------------------------------------------------------ fitting
    @classmethod
    def fit(
        cls,
        dataset: Dataset,
        config: SINDYcConfig | None = None,
        topology: Topology | None = None,
        *,
        blas_threads: int | None = 1,
        sample_weight: np.ndarray | Sequence[float] | None = None,
    ) -> SINDYcModel:
        """Fit on every trajectory of ``dataset`` (each one kept separate).

        Parameters
        ----------
        dataset : Dataset
        config : SINDYcConfig, optional
        topology : Topology, optional
            Required for ``config.library == "local"``; must know every station and meter.
        blas_threads : int or None
            BLAS threads during the fit (threadpoolctl); None leaves the library default. The
            regressions are small, and multi-threaded OpenBLAS on a busy machine can be
            hundreds of times slower than one thread.
        sample_weight : array_like of shape (dataset.n_pairs,), optional
            A weight (dimensionless, >= 0) per transition, in the order the fit stacks them
            (trajectory by trajectory; :meth:`Dataset.sample_weights` spreads per-trajectory
            weights): passed to STLSQ's ``fit`` (every regression, the local library's
            included), which scales each row of the library and the target by the weight's
            square root, i.e. weighted least squares inside every STLSQ iteration. The ridge and
            the threshold are not rescaled: weights of mean 1 keep them acting as on an
            unweighted fit. None (default): unweighted, the fit as before the option existed.

        Returns
        -------
        SINDYcModel
            With ``fit_info["sample_weight"]`` (min, max, mean of the weights) when weighted.

        Raises
        ------
        ConfigError
            If the local library is asked for without a topology.
        DatasetError
            If ``sample_weight`` has another shape, a negative or non-finite entry, or is all
            zero.
        """
        config = config or SINDYcConfig()
        if not isinstance(dataset, Dataset):
            dataset = Dataset(tuple(dataset))
        weights = (
            None
            if sample_weight is None
            else check_sample_weight("SINDYcModel.fit", sample_weight, dataset.n_pairs)
        )
        started = time.perf_counter()
        samples = [_samples(t, config) for t in dataset]
        with warnings.catch_warnings(record=True) as caught, blas_limit(blas_threads):
            warnings.simplefilter("always")
            if config.library == "full":
                coefficients, powers, candidates = _fit_full(samples, config, weights)
            else:
                if topology is None:
                    raise ConfigError("library='local' needs a Topology (the network graph)")
                hood = topology.neighbourhood(
                    config.neighbourhood, dataset.station_ids, dataset.meter_ids
                )
                coefficients, powers, candidates = _fit_local(samples, config, hood, weights)
        elapsed = time.perf_counter() - started
        messages = sorted({str(w.message) for w in caught})
        info = {
            "n_trajectories": len(dataset),
            "n_samples": dataset.n_pairs,
            "input_kind": dataset.input_kind,
            "n_candidate_terms": int(candidates),
            "n_features": int(powers.shape[0]),
            "n_nonzero": int(np.count_nonzero(coefficients)),
            "fit_time_s": elapsed,
            "warnings": messages,
        }
        if weights is not None:
            info["sample_weight"] = _weight_summary(weights)
        return cls(
            station_ids=dataset.station_ids,
            meter_ids=dataset.meter_ids,
            coefficients=coefficients,
            powers=powers,
            u_scale=config.u_scale,
            config=config,
            interval_s=dataset.interval_s,
            scenario=dataset.scenarios[0] if len(dataset.scenarios) == 1 else None,
            fit_info=info,
        )

    # --------------------------------------------------------------- properties
    @property
    def n_stations(self) -> int:
        return len(self.station_ids)

    @property
    def n_meters(self) -> int:
        return len(self.meter_ids)

    @property
    def variable_names(self) -> tuple[str, ...]:
        """Library variables: ``x[<station>]`` (%), then ``u[<meter>]`` (rate times ``u_scale``)."""
        return variable_names(self.station_ids, self.meter_ids)

    @property
    def feature_names(self) -> tuple[str, ...]:
        """Name of each library feature (column of :attr:`coefficients`), pysindy style."""
        return PolynomialTerms(self.powers).names(self.variable_names)

    @property
    def n_nonzero(self) -> int:
        """Number of non-zero coefficients."""
        return int(np.count_nonzero(self.coefficients))

    #: What :meth:`parameter_counts` counts, for messages.
    parameter_name = "nonzero coefficients"

    def parameter_counts(self) -> np.ndarray:
        """Free parameters of each station's equation: its nonzero coefficients, shape (n,)."""
        return np.count_nonzero(self.coefficients, axis=1)

    def equations(self, precision: int = 4) -> list[str]:
        """Human-readable right-hand sides, one per station: ``x[S1]' = +0.1 1 ...``."""
        names = self.variable_names
        out = []
        for i, sid in enumerate(self.station_ids):
            terms = [
                f"{c:+.{precision}g} {feature_name(p, names)}"
                for c, p in zip(self.coefficients[i], self.powers, strict=True)
                if c != 0.0
            ]
            out.append(f"x[{sid}]' = " + (" ".join(terms) if terms else "0"))
        return out

    # --------------------------------------------------------------- evaluation
    def _z(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        n, m = len(self.station_ids), len(self.meter_ids)
        if x.shape[-1:] != (n,) or u.shape[-1:] != (m,) or x.shape[:-1] != u.shape[:-1]:
            raise ModelError(
                f"expected x of shape (..., {n}) and u of shape (..., {m}) with the "
                f"same leading shape, got {x.shape} and {u.shape}"
            )
        return np.concatenate([x, u * self.u_scale], axis=-1)

    def jacobian_sparsity(self) -> tuple[np.ndarray, np.ndarray]:
        """Structural nonzeros of A (n, n) and B (n, m): the variables each equation uses."""
        n = len(self.station_ids)
        uses = (self.coefficients != 0).astype(float) @ (self.powers > 0).astype(float) > 0
        return uses[:, :n] | np.eye(n, dtype=bool), uses[:, n:].copy()

    def casadi_step(self, x: Any, u: Any) -> Any:
        """x(k+1) as a CasADi expression of column symbols x (n, 1) % and u (m, 1) veh/h."""
        import casadi as ca

        n, m = len(self.station_ids), len(self.meter_ids)
        z = [x[i] for i in range(n)] + [u[j] * self.u_scale for j in range(m)]
        features = []
        for row in self.powers:
            term: Any = 1.0
            for j in np.flatnonzero(row):
                term = term * z[j] ** int(row[j])
            features.append(term)
        rows = []
        for i in range(n):
            expr: Any = x[i]
            for f in np.flatnonzero(self.coefficients[i]):
                expr = expr + float(self.coefficients[i, f]) * features[f]
            rows.append(expr)
        return ca.vertcat(*rows)

    def derivative(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """f(x, u) (% per control step), shape (n,) or (K, n) for batched (K, n), (K, m)."""
        theta = self._terms.evaluate(self._z(x, u))
        return theta @ self._active.T

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x(k+1) = x + f(x, u).

        Parameters
        ----------
        x : ndarray, shape (n,)
            Occupancy (%).
        u : ndarray, shape (m,)
            Rates (veh/h).

        Returns
        -------
        ndarray, shape (n,)
            Next occupancy (%).
        """
        return np.asarray(x, dtype=np.float64) + self.derivative(x, u)

    def predict_many(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Batched :meth:`predict`: x (K, n) %, u (K, m) veh/h -> (K, n) %."""
        return np.asarray(x, dtype=np.float64) + self.derivative(x, u)

    def jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Analytic Jacobians of :meth:`predict` at (x, u).

        Returns
        -------
        A : ndarray, shape (n, n)
            d x(k+1) / d x (dimensionless) = I + d f / d x.
        B : ndarray, shape (n, m)
            d x(k+1) / d u (% per veh/h) = (d f / d (s u)) s.
        """
        z = self._z(x, u)
        if z.ndim != 1:
            raise ModelError("jacobians takes one point: x of shape (n,), u of shape (m,)")
        n = len(self.station_ids)
        if self._hessian is not None:
            jac = (self._hessian @ np.append(z, 1.0)).reshape(n, -1) * self._scale
        else:
            jac = self._terms.jacobian(self._active, z) * self._scale
        a = jac[:, :n]
        a[np.diag_indices(n)] += 1.0
        return a, np.ascontiguousarray(jac[:, n:])
