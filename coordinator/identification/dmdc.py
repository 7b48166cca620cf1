"""DMDc: a linear model x(k+1) = A x(k) + B u(k) + c by least squares, for the DMD-MPC baseline.

The snapshot pairs (x[k], u[k]) -> x[k+1] of every trajectory are stacked column-wise (pairs
within a trajectory only, never across two runs) into Omega = [X; s U; 1] and X', and
G = [A, B_s, c] = X' Omega^+, with the pseudo-inverse optionally truncated to the leading
``rank`` singular values (Proctor et al., 2016). Rates are scaled by s = ``u_scale`` for
conditioning; the stored and returned B is in % per veh/h.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from rampnet.common.checks import config_integer, config_positive
from rampnet.common.errors import ConfigError, ModelError
from rampnet.coordinator.identification._threads import blas_limit
from rampnet.coordinator.identification.dataset import Dataset, check_sample_weight

__all__ = ["DMDcConfig", "DMDcModel"]


@dataclass(frozen=True)
class DMDcConfig:
    """Settings of a DMDc fit.

    Attributes
    ----------
    rank : int or None
        Truncation rank of the SVD of Omega (None: full least squares).
    affine : bool
        Fit a constant term c (% per step).
    u_scale : float
        Rates enter the regression as ``u * u_scale``, > 0.
    """

    rank: int | None = None
    affine: bool = True
    u_scale: float = 0.1

    def __post_init__(self) -> None:
        if self.rank is not None:
            object.__setattr__(self, "rank", config_integer("DMDcConfig", "rank", self.rank, low=1))
        if not isinstance(self.affine, bool):
            raise ConfigError(f"DMDcConfig.affine must be true or false, got {self.affine!r}")
        object.__setattr__(self, "u_scale", config_positive("DMDcConfig", "u_scale", self.u_scale))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DMDcConfig:
        """Inverse of :meth:`to_dict` (unknown keys rejected)."""
        unknown = set(data) - set(cls.__dataclass_fields__)
        if unknown:
            raise ConfigError(f"DMDcConfig: unknown key(s) {sorted(unknown)}")
        return cls(**dict(data))


@dataclass(frozen=True, eq=False)
class DMDcModel:
    """Linear model x(k+1) = A x + B u + c; a :class:`~rampnet.coordinator.model.DynamicsModel`.

    Parameters
    ----------
    station_ids : tuple of str, shape (n,)
    meter_ids : tuple of str, shape (m,)
    a : ndarray, shape (n, n)
        State matrix (dimensionless).
    b : ndarray, shape (n, m)
        Input matrix (% per veh/h).
    c : ndarray, shape (n,)
        Constant term (%); zeros when not affine.
    config, interval_s, scenario, fit_info
        As for :class:`rampnet.coordinator.identification.sindyc.SINDYcModel`.

    Raises
    ------
    ModelError
        On inconsistent shapes or non-finite entries.
    """

    station_ids: tuple[str, ...]
    meter_ids: tuple[str, ...]
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    config: DMDcConfig = field(default_factory=DMDcConfig)
    interval_s: float | None = None
    scenario: str | None = None
    fit_info: Mapping[str, Any] = field(default_factory=dict)

    kind = "dmdc"

    def __post_init__(self) -> None:
        stations, meters = tuple(self.station_ids), tuple(self.meter_ids)
        object.__setattr__(self, "station_ids", stations)
        object.__setattr__(self, "meter_ids", meters)
        n, m = len(stations), len(meters)
        if n == 0 or m == 0:
            raise ModelError("a model needs at least one station and one meter")
        for name, shape in (("a", (n, n)), ("b", (n, m)), ("c", (n,))):
            arr = np.array(getattr(self, name), dtype=np.float64, order="C")
            if arr.shape != shape:
                raise ModelError(f"DMDc {name} has shape {arr.shape}, expected {shape}")
            if not np.all(np.isfinite(arr)):
                raise ModelError(f"DMDc {name} contains non-finite values")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if self.interval_s is not None:
            object.__setattr__(self, "interval_s", float(self.interval_s))
        object.__setattr__(self, "fit_info", dict(self.fit_info))

    @classmethod
    def fit(
        cls,
        dataset: Dataset,
        config: DMDcConfig | None = None,
        *,
        blas_threads: int | None = 1,
        sample_weight: np.ndarray | Sequence[float] | None = None,
    ) -> DMDcModel:
        """Least-squares fit on the snapshot pairs of every trajectory.

        Parameters
        ----------
        dataset : Dataset
        config : DMDcConfig, optional
        blas_threads : int or None
            BLAS threads during the SVD (see :meth:`SINDYcModel.fit`).
        sample_weight : array_like of shape (dataset.n_pairs,), optional
            A weight w (dimensionless, >= 0) per snapshot pair, in the order the pairs are
            stacked (trajectory by trajectory; :meth:`Dataset.sample_weights`): weighted least
            squares, min sum_k w_k |x_k+1 - G omega_k|^2, by scaling row k of Omega and X' by
            sqrt(w_k) before the (truncated) SVD. None (default): unweighted, the fit as before
            the option existed (all weights 1 give the same coefficients bit for bit).

        Returns
        -------
        DMDcModel
            With ``fit_info["sample_weight"]`` (min, max, mean of the weights) when weighted.

        Raises
        ------
        DatasetError
            If ``sample_weight`` has another shape, a negative or non-finite entry, or is all
            zero.
        ModelError
            If the (weighted) snapshot matrix is zero.
        """
        config = config or DMDcConfig()
        if not isinstance(dataset, Dataset):
            dataset = Dataset(tuple(dataset))
        weights = (
            None
            if sample_weight is None
            else check_sample_weight("DMDcModel.fit", sample_weight, dataset.n_pairs)
        )
        started = time.perf_counter()
        n, m = len(dataset.station_ids), len(dataset.meter_ids)
        blocks, targets = [], []
        for traj in dataset:
            rows = [traj.x[:-1], traj.u * config.u_scale]
            if config.affine:
                rows.append(np.ones((traj.n_pairs, 1)))
            blocks.append(np.hstack(rows))
            targets.append(traj.x[1:])
        omega = np.vstack(blocks)  # (K, p): samples in rows
        target = np.vstack(targets)  # (K, n)
        if weights is not None:
            root = np.sqrt(weights)[:, None]
            omega, target = omega * root, target * root
        with blas_limit(blas_threads):
            u_mat, sing, vt = np.linalg.svd(omega, full_matrices=False)
        tol = sing.max() * max(omega.shape) * np.finfo(float).eps if sing.size else 0.0
        keep = int(np.sum(sing > tol))
        if config.rank is not None:
            keep = min(keep, config.rank)
        if keep == 0:
            raise ModelError("DMDc: the snapshot matrix is zero")
        # G^T = V_r S_r^-1 U_r^T X'
        g_t = vt[:keep].T @ ((u_mat[:, :keep].T @ target) / sing[:keep, None])
        g = g_t.T
        a = g[:, :n]
        b = g[:, n : n + m] * config.u_scale
        c = g[:, n + m] if config.affine else np.zeros(n)
        info = {
            "n_trajectories": len(dataset),
            "n_samples": dataset.n_pairs,
            "input_kind": dataset.input_kind,
            "rank": keep,
            "singular_values": [float(s) for s in sing],
            "fit_time_s": time.perf_counter() - started,
        }
        if weights is not None:
            info["sample_weight"] = {"min": float(weights.min()), "max": float(weights.max()),
                                     "mean": float(weights.mean())}  # fmt: skip
        return cls(
            station_ids=dataset.station_ids,
            meter_ids=dataset.meter_ids,
            a=a,
            b=b,
            c=c,
            config=config,
            interval_s=dataset.interval_s,
            scenario=dataset.scenarios[0] if len(dataset.scenarios) == 1 else None,
            fit_info=info,
        )

    @property
    def n_stations(self) -> int:
        return len(self.station_ids)

    @property
    def n_meters(self) -> int:
        return len(self.meter_ids)

    #: What :meth:`parameter_counts` counts, for messages.
    parameter_name = "free parameters"

    def parameter_counts(self) -> np.ndarray:
        """Free parameters of each station's row of [A, B, c], shape (n,).

        A rank-r fit puts every row in the span of r right singular vectors, so a row has at
        most r free parameters (``fit_info["rank"]``), and never more than its nonzero entries.
        """
        entries = np.count_nonzero(np.hstack([self.a, self.b, self.c[:, None]]), axis=1)
        rank = self.fit_info.get("rank")
        if isinstance(rank, int) and not isinstance(rank, bool):
            return np.minimum(entries, rank)
        return entries

    def _check(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        n, m = len(self.station_ids), len(self.meter_ids)
        if x.shape[-1:] != (n,) or u.shape[-1:] != (m,) or x.shape[:-1] != u.shape[:-1]:
            raise ModelError(
                f"expected x of shape (..., {n}) and u of shape (..., {m}) with the "
                f"same leading shape, got {x.shape} and {u.shape}"
            )
        return x, u

    def jacobian_sparsity(self) -> tuple[np.ndarray, np.ndarray]:
        """Nonzeros of A (n, n) and B (n, m)."""
        return self.a != 0, self.b != 0

    def casadi_step(self, x: Any, u: Any) -> Any:
        """x(k+1) as a CasADi expression of column symbols x (n, 1) % and u (m, 1) veh/h."""
        import casadi as ca

        return ca.mtimes(ca.DM(self.a), x) + ca.mtimes(ca.DM(self.b), u) + ca.DM(self.c)

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x(k+1) = A x + B u + c: x (n,) %, u (m,) veh/h -> (n,) %."""
        x, u = self._check(x, u)
        return self.a @ x + self.b @ u + self.c

    def predict_many(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Batched :meth:`predict`: x (K, n) %, u (K, m) veh/h -> (K, n) %."""
        x, u = self._check(x, u)
        return x @ self.a.T + u @ self.b.T + self.c

    def derivative(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x(k+1) - x(k) (% per control step)."""
        x, _ = self._check(x, u)
        return self.predict_many(x, u) - x

    def jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(A (n, n), B (n, m) % per veh/h), copies; the same at every point."""
        self._check(x, u)
        return self.a.copy(), self.b.copy()
