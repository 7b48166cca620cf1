"""The MPC's QPs through qpsolvers' ``Problem`` API, for cross-checks (``MPCConfig.qp_solver``).

The direct OSQP path (:mod:`rampnet.coordinator.mpc.qp`) sets OSQP up once and then only updates
values and warm starts; that is what makes the SQP fast. For a cross-check the same QPs can be
handed to another solver (an interior-point one such as Clarabel or PIQP, or ProxQP) through
qpsolvers. :class:`QpsolversQP` stands in for the ``osqp.OSQP`` object: it takes the same ``setup``,
``update``, ``warm_start`` and ``solve`` calls, keeps the problem data, and on ``solve`` converts
the OSQP form ``l <= A z <= u`` into qpsolvers' ``A_eq z = b`` (rows with ``l = u``) and ``G z <=
h`` (each finite side of the other rows), solves a :class:`qpsolvers.Problem` from scratch, and
returns the solution with OSQP's status values and OSQP's dual convention (one multiplier per row, P
z + q + A'y = 0). It is slower than the direct path (a new solve, no factorisation kept) and meant
for checks, not for control.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp

from rampnet.common.errors import ConfigError

__all__ = ["QpsolversQP", "check_backend"]

#: Settings that make each backend solve to about OSQP's tightest use here (1e-9).
_ACCURATE: dict[str, dict[str, float]] = {
    "clarabel": {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9},
    "piqp": {"eps_abs": 1e-9, "eps_rel": 1e-9},
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0},
}


def check_backend(name: object) -> str:
    """Return ``name`` if qpsolvers has it installed (other than OSQP, the direct path).

    Raises
    ------
    ConfigError
        ``name`` is not a string, or qpsolvers has no such backend installed.
    """
    import qpsolvers

    backends = sorted(set(qpsolvers.available_solvers) - {"osqp"})
    if not isinstance(name, str) or name not in backends:
        raise ConfigError(
            f"qp_solver must be 'osqp' (the direct path) or an installed qpsolvers backend "
            f"{backends}, got {name!r}"
        )
    return name


@dataclass
class _Info:
    status_val: osqp.SolverStatus
    status: str
    iter: int


@dataclass
class _Result:
    x: np.ndarray
    y: np.ndarray
    info: _Info


class QpsolversQP:
    """An ``osqp.OSQP`` stand-in that solves each QP with a qpsolvers backend.

    Parameters
    ----------
    backend : str
        An installed qpsolvers backend other than OSQP (see :func:`check_backend`).
    """

    def __init__(self, backend: str) -> None:
        self.backend = check_backend(backend)
        # backend-specific solver settings, passed through to qpsolvers as keyword arguments
        self._options: Mapping[str, Any] = _ACCURATE.get(backend, {})
        self._x0: np.ndarray | None = None

    def setup(self, P: sp.csc_matrix, q: np.ndarray, A: sp.csc_matrix, l: np.ndarray,  # noqa: N803, E741
              u: np.ndarray, **_settings: Any) -> None:  # fmt: skip
        """Keep the problem: P upper triangular (CSC, as OSQP takes it), l <= A z <= u.

        OSQP's own settings are ignored; the backend runs at the tolerances of ``_ACCURATE``.
        """
        self._p = sp.csc_matrix(P, copy=True)
        self._a = sp.csc_matrix(A, copy=True)
        self._q, self._l, self._u = (np.array(v, dtype=float) for v in (q, l, u))

    def update(self, *, q: np.ndarray | None = None, l: np.ndarray | None = None,  # noqa: E741
               u: np.ndarray | None = None, Px: np.ndarray | None = None,  # noqa: N803
               Ax: np.ndarray | None = None) -> None:  # noqa: N803  # fmt: skip
        """New vectors, and new values of P's and A's nonzeros in their CSC order."""
        if q is not None:
            self._q = np.array(q, dtype=float)
        if l is not None:
            self._l = np.array(l, dtype=float)
        if u is not None:
            self._u = np.array(u, dtype=float)
        if Px is not None:
            self._p.data = np.array(Px, dtype=float)
        if Ax is not None:
            self._a.data = np.array(Ax, dtype=float)

    def warm_start(self, *, x: np.ndarray | None = None, y: np.ndarray | None = None) -> None:
        """A primal start for backends that use one (interior-point ones do not)."""
        if x is not None:
            self._x0 = np.array(x, dtype=float)

    def solve(self, raise_error: bool = False) -> _Result:
        """Solve the kept QP; OSQP's status values, one dual per row of A (OSQP's sign)."""
        import qpsolvers

        n_rows, n = self._a.shape
        lo, hi = self._l, self._u
        eq = np.flatnonzero(lo == hi)
        up = np.flatnonzero((lo != hi) & np.isfinite(hi))
        down = np.flatnonzero((lo != hi) & np.isfinite(lo))
        a = self._a.tocsr()
        full_p = (self._p + sp.triu(self._p, k=1).T).tocsc()
        ineq = up.size + down.size > 0
        problem = qpsolvers.Problem(
            full_p, self._q,
            sp.vstack([a[up], -a[down]]).tocsc() if ineq else None,
            np.concatenate([hi[up], -lo[down]]) if ineq else None,
            a[eq].tocsc() if eq.size else None, lo[eq] if eq.size else None,
        )  # fmt: skip
        failed = _Result(np.full(n, np.nan), np.full(n_rows, np.nan),
                         _Info(osqp.SolverStatus.OSQP_UNSOLVED, "", 0))  # fmt: skip
        try:
            sol = qpsolvers.solve_problem(problem, self.backend, initvals=self._x0,
                                          **self._options)  # fmt: skip
        except (ValueError, ArithmeticError) as exc:  # e.g. a backend refusing the problem
            if raise_error:
                raise
            failed.info.status = f"{self.backend} failed: {exc}"
            return failed
        if not sol.found or sol.x is None:
            failed.info.status = f"{self.backend}: no solution found"
            return failed
        y = np.zeros(n_rows)
        if eq.size:
            y[eq] = sol.y
        if ineq:
            z = np.asarray(sol.z, dtype=float)
            np.add.at(y, up, z[: up.size])
            np.subtract.at(y, down, z[up.size :])
        self._x0 = np.asarray(sol.x, dtype=float)
        info = _Info(osqp.SolverStatus.OSQP_SOLVED, f"solved ({self.backend})", 0)
        return _Result(self._x0.copy(), y, info)
