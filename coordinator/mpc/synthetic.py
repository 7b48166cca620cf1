"""Synthetic dynamics models for developing, testing and benchmarking the MPC without SUMO.

``QuadraticModel`` has the SINDYc form x(k+1) = x + f(x, u/10) with f a degree-2 polynomial,
stored sparsely; ``AffineModel`` is x(k+1) = A x + B u + c (the DMDc form). Both implement
:class:`rampnet.coordinator.model.DynamicsModel`, plus the two optional methods the MPC uses:

``jacobian_sparsity()``
    boolean masks (n, n), (n, m) of the Jacobians' structural nonzeros;
``casadi_step(x, u)``
    the next state as a CasADi expression, for :mod:`rampnet.coordinator.mpc.reference`.

The generators build traffic-flavoured random models: each station's occupancy relaxes, is fed
by its upstream neighbour, backs up from its downstream neighbour and rises with its own meter's
rate (and weakly the upstream meter's), with mild quadratic terms; ``dense=True`` adds small
terms in every library monomial, like an under-determined SINDYc fit.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from rampnet.common.errors import ConfigError

#: Models with n · (n + m)² at most this use a dense coefficient tensor.
_DENSE_LIMIT = 200_000

__all__ = ["AffineModel", "QuadraticModel", "corridor_model", "glendale_like_model",
           "local_model"]  # fmt: skip


class QuadraticModel:
    """x(k+1) = x + c + L z + Σ_t k_t z_{a_t} z_{b_t} e_{i_t}, with z = [x, u / u_scale].

    Parameters
    ----------
    c : array_like, shape (n,)
        Constant term (%).
    lin : array_like, shape (n, n + m)
        Linear coefficients over z.
    quad : tuple of arrays (i, a, b, k), each shape (T,)
        Quadratic terms: output index i, factor indices a, b into z, coefficient k.
    u_scale : float
        Rate scaling inside the polynomial (veh/h per unit; the study used 10).
    station_ids, meter_ids : sequence of str, optional
        Ids; default ``s0..``, ``r0..``.
    """

    def __init__(
        self,
        c: np.ndarray,
        lin: np.ndarray,
        quad: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
        *,
        u_scale: float = 10.0,
        station_ids: Sequence[str] | None = None,
        meter_ids: Sequence[str] | None = None,
    ) -> None:
        self.c = np.asarray(c, dtype=float)
        self.lin = np.asarray(lin, dtype=float)
        n = self.c.shape[0]
        if self.lin.ndim != 2 or self.lin.shape[0] != n or self.lin.shape[1] <= n:
            raise ConfigError(f"lin must have shape ({n}, {n} + m), got {self.lin.shape}")
        m = self.lin.shape[1] - n
        qi, qa, qb, qk = (np.asarray(a) for a in quad)
        self.qi, self.qa, self.qb = (a.astype(np.int64) for a in (qi, qa, qb))
        self.qk = qk.astype(float)
        nz = n + m
        if not (self.qi.shape == self.qa.shape == self.qb.shape == self.qk.shape):
            raise ConfigError("quad arrays must have equal shapes")
        if self.qi.size and (self.qi.max() >= n or max(self.qa.max(), self.qb.max()) >= nz):
            raise ConfigError("quad indices out of range")
        self.u_scale = float(u_scale)
        self.n, self.m, self._nz = n, m, nz
        self.station_ids = tuple(station_ids) if station_ids else tuple(f"s{i}" for i in range(n))
        self.meter_ids = tuple(meter_ids) if meter_ids else tuple(f"r{j}" for j in range(m))
        if len(self.station_ids) != n or len(self.meter_ids) != m:
            raise ConfigError("station_ids / meter_ids do not match the coefficient shapes")
        self._idx = np.concatenate([self.qi * nz + self.qa, self.qi * nz + self.qb])
        # small models: a dense coefficient tensor H[i, a, b] is faster than scattered terms
        self._dense = n * nz * nz <= _DENSE_LIMIT
        if self._dense:
            h = np.zeros((n, nz, nz))
            np.add.at(h, (self.qi, self.qa, self.qb), self.qk)
            self._h = h
            self._hs = h + h.transpose(0, 2, 1)
        self._eye = np.eye(n)

    def _z(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.concatenate((x, np.asarray(u, dtype=float) * (1.0 / self.u_scale)))

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x(k+1) (%), shape (n,), from x (n,) % and u (m,) veh/h."""
        z = self._z(x, u)
        if self._dense:
            quad = (self._h @ z) @ z
        else:
            quad = np.bincount(self.qi, weights=self.qk * z[self.qa] * z[self.qb], minlength=self.n)
        return z[: self.n] + self.c + self.lin @ z + quad

    def jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A (n, n) and B (n, m, % per veh/h) at (x, u)."""
        z = self._z(x, u)
        if self._dense:
            jz = self.lin + self._hs @ z
        else:
            w = np.concatenate([self.qk * z[self.qb], self.qk * z[self.qa]])
            jz = self.lin + np.bincount(self._idx, weights=w, minlength=self.n * self._nz).reshape(
                self.n, self._nz
            )
        a = jz[:, : self.n] + self._eye
        b = jz[:, self.n :] / self.u_scale
        return a, b

    def jacobian_sparsity(self) -> tuple[np.ndarray, np.ndarray]:
        """Structural nonzeros of A (n, n) and B (n, m)."""
        mask = self.lin != 0
        mask[self.qi, self.qa] = True
        mask[self.qi, self.qb] = True
        return mask[:, : self.n] | np.eye(self.n, dtype=bool), mask[:, self.n :].copy()

    def casadi_step(self, x: Any, u: Any) -> Any:
        """x(k+1) as a CasADi expression of x (n, 1) % and u (m, 1) veh/h."""
        import casadi as ca

        z = [x[i] for i in range(self.n)] + [u[j] / self.u_scale for j in range(self.m)]
        terms: list[list[Any]] = [[x[i], float(self.c[i])] for i in range(self.n)]
        rows, cols = np.nonzero(self.lin)
        for i, j in zip(rows, cols, strict=True):
            terms[i].append(float(self.lin[i, j]) * z[j])
        for i, a, b, k in zip(self.qi, self.qa, self.qb, self.qk, strict=True):
            terms[i].append(float(k) * z[a] * z[b])
        return ca.vertcat(*[sum(t[1:], t[0]) for t in terms])


class AffineModel:
    """x(k+1) = A x + B u + c.

    Parameters
    ----------
    a : array_like, shape (n, n)
    b : array_like, shape (n, m)
        % per veh/h.
    c : array_like, shape (n,), optional
        Offset (%), default 0.
    station_ids, meter_ids : sequence of str, optional
    """

    def __init__(
        self,
        a: np.ndarray,
        b: np.ndarray,
        c: np.ndarray | None = None,
        *,
        station_ids: Sequence[str] | None = None,
        meter_ids: Sequence[str] | None = None,
    ) -> None:
        self.a = np.asarray(a, dtype=float)
        self.b = np.asarray(b, dtype=float)
        n, m = self.b.shape
        if self.a.shape != (n, n):
            raise ConfigError(f"a must have shape ({n}, {n}), got {self.a.shape}")
        self.c = np.zeros(n) if c is None else np.asarray(c, dtype=float)
        if self.c.shape != (n,):
            raise ConfigError(f"c must have shape ({n},), got {self.c.shape}")
        self.station_ids = tuple(station_ids) if station_ids else tuple(f"s{i}" for i in range(n))
        self.meter_ids = tuple(meter_ids) if meter_ids else tuple(f"r{j}" for j in range(m))

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x(k+1) (%), shape (n,)."""
        return self.a @ np.asarray(x, dtype=float) + self.b @ np.asarray(u, dtype=float) + self.c

    def jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A (n, n), B (n, m)."""
        return self.a.copy(), self.b.copy()

    def jacobian_sparsity(self) -> tuple[np.ndarray, np.ndarray]:
        """Nonzeros of A and B."""
        return self.a != 0, self.b != 0

    def casadi_step(self, x: Any, u: Any) -> Any:
        """x(k+1) as a CasADi expression."""
        import casadi as ca

        return ca.mtimes(ca.DM(self.a), x) + ca.mtimes(ca.DM(self.b), u) + ca.DM(self.c)


def local_model(
    upstream: Sequence[int],
    meter_station: Sequence[int],
    *,
    seed: int = 0,
    dense: bool = False,
    station_ids: Sequence[str] | None = None,
    meter_ids: Sequence[str] | None = None,
) -> QuadraticModel:
    """A random traffic-flavoured quadratic model with local structure.

    Parameters
    ----------
    upstream : sequence of int, shape (n,)
        Index of each station's upstream station (-1: none).
    meter_station : sequence of int, shape (m,)
        Station fed by each meter.
    seed : int
        Random seed of the coefficients (each nominal value times U(0.7, 1.3)).
    dense : bool
        Add small terms in every monomial of the degree-2 library over [x, u/10].
    station_ids, meter_ids : sequence of str, optional

    Returns
    -------
    QuadraticModel
        With u_scale = 10. Nominal per station i (w = u/10 of its meter): f_i = 2 − 0.5 x_i
        + 0.2 x_up + 0.05 x_down + 0.05 w − 0.002 x_i² + 1e-4 x_i w + 0.01 w_up-meter;
        unmetered stations get +5 % constant inflow instead. Equilibria ~12 % at r_min and
        ~38 % at r_max, so the 15 % target is reachable.
    """
    up = np.asarray(upstream, dtype=int)
    ms = np.asarray(meter_station, dtype=int)
    n, m = up.size, ms.size
    if np.any(up >= n) or np.any(ms < 0) or np.any(ms >= n):
        raise ConfigError("upstream / meter_station indices out of range")
    rng = np.random.default_rng(seed)

    def jit(value: float) -> float:
        return value * float(rng.uniform(0.7, 1.3))

    nz = n + m
    c = np.zeros(n)
    lin = np.zeros((n, nz))
    qi: list[int] = []
    qa: list[int] = []
    qb: list[int] = []
    qk: list[float] = []

    def term(i: int, a: int, b: int, k: float) -> None:
        """Add the quadratic term k z_a z_b to output i."""
        qi.append(i)
        qa.append(a)
        qb.append(b)
        qk.append(k)

    down = {int(u): i for i, u in enumerate(up) if u >= 0}
    meter_of = {int(s): j for j, s in enumerate(ms)}
    for i in range(n):
        c[i] = jit(2.0)
        lin[i, i] = -jit(0.5)
        term(i, i, i, -jit(0.002))
        if up[i] >= 0:
            lin[i, up[i]] += jit(0.2)
        if i in down:
            lin[i, down[i]] += jit(0.05)
        if i in meter_of:
            j = n + meter_of[i]
            lin[i, j] += jit(0.05)
            term(i, i, j, jit(1e-4))
        else:
            c[i] += jit(5.0)
        if up[i] >= 0 and int(up[i]) in meter_of:
            lin[i, n + meter_of[int(up[i])]] += jit(0.01)
    if dense:
        typical = np.concatenate([np.full(n, 20.0), np.full(m, 100.0)])
        scale = 0.02
        c += rng.normal(0.0, scale, n)
        lin += rng.normal(0.0, 1.0, (n, nz)) * (scale / typical)[None, :]
        for a in range(nz):
            for b in range(a, nz):
                for i in range(n):
                    term(i, a, b, float(rng.normal(0.0, scale / (typical[a] * typical[b]))))
    return QuadraticModel(
        c,
        lin,
        (np.array(qi), np.array(qa), np.array(qb), np.array(qk)),
        u_scale=10.0,
        station_ids=station_ids,
        meter_ids=meter_ids,
    )


def corridor_model(n: int, m: int | None = None, *, seed: int = 0) -> QuadraticModel:
    """A single corridor of ``n`` stations in a line, ``m`` (default n) meters spread along it.

    Parameters
    ----------
    n : int
        Stations.
    m : int, optional
        Meters (<= n), meter j feeding station ``floor(j n / m)``.
    seed : int
        Coefficient seed.
    """
    m = n if m is None else m
    if not 1 <= m <= n:
        raise ConfigError(f"need 1 <= m <= n, got n={n}, m={m}")
    upstream = [-1] + list(range(n - 1))
    meter_station = [(j * n) // m for j in range(m)]
    return local_model(upstream, meter_station, seed=seed)


def glendale_like_model(*, seed: int = 0, dense: bool = True) -> QuadraticModel:
    """Glendale-sized model: 8 stations on a ring of three freeways, 6 metered.

    Stations CA-134 E #1..3, CA-2 S #1..3, I-5 N #1..2 in that order, each fed by the previous
    one and the first by the last (the connectors close the ring); CA-2 S #3 and I-5 N #1 are
    unmetered.
    ``dense`` (default) adds terms in all 120 library monomials, like the study's SINDYc fit.
    """
    ids = ("134E-1", "134E-2", "134E-3", "2S-1", "2S-2", "2S-3", "5N-1", "5N-2")
    metered = (0, 1, 2, 3, 4, 7)
    upstream = [7, 0, 1, 2, 3, 4, 5, 6]
    return local_model(
        upstream,
        metered,
        seed=seed,
        dense=dense,
        station_ids=ids,
        meter_ids=tuple(f"{ids[s]}-meter" for s in metered),
    )
