"""QP solutions that check themselves, in the manner of qpsolvers' ``Solution``.

A :class:`QPSolution` is one solve of the MPC's QP (:mod:`rampnet.coordinator.mpc.qp`) in OSQP's
form

    min  ½ z'Pz + q'z   s.t.  l <= A z <= u,

with the solver's primal z and dual y (OSQP's sign: Pz + q + A'y = 0, y < 0 at an active lower
bound, y > 0 at an active upper one) and a snapshot of the data it solved (:class:`QPData`). From
them it computes OSQP's optimality measures:

primal residual
    ‖Az − Π_[l,u](Az)‖_∞, how far Az is from the bounds;
dual residual
    ‖Pz + q + A'y‖_∞, the Lagrangian's gradient;
duality gap
    |z'Pz + q'z + σ(y)|, σ(y) = u'y⁺ + l'y⁻ the bounds' support function;

and, as OSQP's termination test, their tolerances ``eps_abs + eps_rel · scale`` with the scales
max(‖Az‖, ‖Π(Az)‖), max(‖Pz‖, ‖A'y‖, ‖q‖) and max(|z'Pz|, |q'z|, |σ(y)|). The residuals are in
the QP's internal units (rows of % and of scaled rates v = u / ``rate_scale``, ramp queues in
units of ``queue_scale`` veh, see :class:`~rampnet.coordinator.mpc.config.MPCConfig`).

:class:`SolverError` is what :meth:`QPSolution.check` (and
:meth:`~rampnet.coordinator.mpc.config.MPCResult.check`) raise for a solve that is not optimal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from rampnet.common.errors import SolverError

__all__ = ["QPData", "QPSolution", "SolverError"]


def _inf_norm(a: np.ndarray) -> float:
    """‖a‖_∞ (0 for an empty array)."""
    return float(np.max(np.abs(a))) if a.size else 0.0


@dataclass(frozen=True, eq=False)
class QPData:
    """One QP in OSQP's form, min ½ z'Pz + q'z s.t. l <= A z <= u (what a solve was given).

    The matrices are kept as their CSC arrays (built into ``scipy.sparse`` matrices only when a
    residual is asked for, so taking the snapshot costs a few array copies per solve). The index
    arrays may be shared with the QP that built them: never change them in place.

    Attributes
    ----------
    p_data, p_indices, p_indptr : ndarray
        P's upper triangle in CSC form (as OSQP takes it), shape (n_z, n_z).
    a_data, a_indices, a_indptr : ndarray
        A in CSC form, shape (n_c, n_z).
    shape : (int, int)
        (n_c, n_z): constraint rows and variables.
    q : ndarray, shape (n_z,)
        Linear cost.
    lo, hi : ndarray, shape (n_c,)
        Row bounds l, u (±inf where a side is open).
    """

    p_data: np.ndarray
    p_indices: np.ndarray
    p_indptr: np.ndarray
    a_data: np.ndarray
    a_indices: np.ndarray
    a_indptr: np.ndarray
    shape: tuple[int, int]
    q: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def from_matrices(
        cls,
        p: sp.spmatrix | sp.sparray | np.ndarray,
        q: np.ndarray,
        a: sp.spmatrix | sp.sparray | np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
    ) -> QPData:
        """The data of a QP given as matrices (P symmetric or upper triangular: its upper
        triangle is kept), copied.

        Parameters
        ----------
        p : sparse matrix or ndarray, shape (n_z, n_z)
        q : ndarray, shape (n_z,)
        a : sparse matrix or ndarray, shape (n_c, n_z)
        lo, hi : ndarray, shape (n_c,)
        """
        p_up = sp.csc_matrix(sp.triu(sp.csc_matrix(p, dtype=float)))
        a_csc = sp.csc_matrix(a, dtype=float, copy=True)
        p_up.sort_indices()
        a_csc.sort_indices()
        n_c, n_z = a_csc.shape
        return cls(
            p_data=p_up.data.copy(),
            p_indices=p_up.indices.copy(),
            p_indptr=p_up.indptr.copy(),
            a_data=a_csc.data,
            a_indices=a_csc.indices,
            a_indptr=a_csc.indptr,
            shape=(int(n_c), int(n_z)),
            q=np.array(q, dtype=float),
            lo=np.array(lo, dtype=float),
            hi=np.array(hi, dtype=float),
        )

    @cached_property
    def p_full(self) -> sp.csc_matrix:
        """P itself (symmetric), shape (n_z, n_z)."""
        n_z = self.shape[1]
        upper = sp.csc_matrix((self.p_data, self.p_indices, self.p_indptr), (n_z, n_z))
        return sp.csc_matrix(upper + sp.triu(upper, k=1).T)

    @cached_property
    def a_matrix(self) -> sp.csc_matrix:
        """A, shape (n_c, n_z)."""
        return sp.csc_matrix((self.a_data, self.a_indices, self.a_indptr), self.shape)


@dataclass(frozen=True, eq=False)
class QPSolution:
    """One QP solve, with the data it solved and the residuals of its answer.

    Attributes
    ----------
    v : ndarray, shape (N, m)
        Scaled rates of the solution (NaN when unusable).
    x : ndarray, shape (N, n)
        States x_1..x_N (%) of the solution under the QP's linear dynamics (NaN when unusable).
    usable : bool
        The solution is finite and OSQP ended solved / inaccurate / at its iteration cap.
    solved : bool
        OSQP ended with status "solved" (to its tolerances).
    infeasible : bool
        OSQP certified primal infeasibility.
    status : str
        OSQP's status text.
    iterations : int
        ADMM iterations.
    z : ndarray, shape (n_z,), or None
        The primal vector as the solver returned it (None when the solve did not run).
    y : ndarray, shape (n_c,), or None
        The dual vector, OSQP's sign convention (None when the solve did not run).
    data : QPData or None
        The QP that was solved (None when setting it up failed).
    eps_abs, eps_rel : float
        The solver's absolute and relative tolerances: the defaults of :meth:`is_optimal`.
    """

    v: np.ndarray
    x: np.ndarray
    usable: bool
    solved: bool
    infeasible: bool
    status: str
    iterations: int
    z: np.ndarray | None = field(repr=False)
    y: np.ndarray | None = field(repr=False)
    data: QPData | None = field(repr=False)
    eps_abs: float
    eps_rel: float

    def _primal_parts(self) -> tuple[float, float]:
        """(primal residual, its scale max(‖Az‖, ‖Π(Az)‖)); inf when it cannot be computed."""
        if self.data is None or self.z is None or not np.all(np.isfinite(self.z)):
            return math.inf, math.inf
        az = self.data.a_matrix @ self.z
        proj = np.clip(az, self.data.lo, self.data.hi)
        return _inf_norm(az - proj), max(_inf_norm(az), _inf_norm(proj))

    def _dual_parts(self) -> tuple[float, float]:
        """(dual residual, its scale max(‖Pz‖, ‖A'y‖, ‖q‖)); inf when it cannot be computed."""
        if (
            self.data is None
            or self.z is None
            or self.y is None
            or not (np.all(np.isfinite(self.z)) and np.all(np.isfinite(self.y)))
        ):
            return math.inf, math.inf
        pz = self.data.p_full @ self.z
        aty = self.data.a_matrix.T @ self.y
        q = self.data.q
        return _inf_norm(pz + q + aty), max(_inf_norm(pz), _inf_norm(aty), _inf_norm(q))

    def _gap_parts(self) -> tuple[float, float]:
        """(duality gap, its scale max(|z'Pz|, |q'z|, |σ(y)|)); inf when it cannot be computed.

        As OSQP does, σ(y) takes y projected onto the bounds' polar recession cone: a multiplier
        pushing against an open side (y > 0 where u = +inf, y < 0 where l = −inf) counts as 0.
        """
        if (
            self.data is None
            or self.z is None
            or self.y is None
            or not (np.all(np.isfinite(self.z)) and np.all(np.isfinite(self.y)))
        ):
            return math.inf, math.inf
        d = self.data
        zpz = float(self.z @ (d.p_full @ self.z))
        qz = float(d.q @ self.z)
        up = (self.y > 0) & np.isfinite(d.hi)
        down = (self.y < 0) & np.isfinite(d.lo)
        support = float(d.hi[up] @ self.y[up] + d.lo[down] @ self.y[down])
        return abs(zpz + qz + support), max(abs(zpz), abs(qz), abs(support))

    def primal_residual(self) -> float:
        """‖Az − Π_[l,u](Az)‖_∞ (QP units); inf without a finite primal vector or data."""
        return self._primal_parts()[0]

    def dual_residual(self) -> float:
        """‖Pz + q + A'y‖_∞ (QP units); inf without finite primal and dual vectors or data."""
        return self._dual_parts()[0]

    def duality_gap(self) -> float:
        """|z'Pz + q'z + u'y⁺ + l'y⁻| (QP cost units); inf when it cannot be computed."""
        return self._gap_parts()[0]

    def _failure(self, eps_abs: float | None, eps_rel: float | None) -> str | None:
        """What keeps the solve from being optimal (None when nothing does)."""
        ea = self.eps_abs if eps_abs is None else float(eps_abs)
        er = self.eps_rel if eps_rel is None else float(eps_rel)
        if not self.solved:
            return f"QP not solved: status {self.status!r} after {self.iterations} iterations"
        for name, (value, scale) in (
            ("primal residual", self._primal_parts()),
            ("dual residual", self._dual_parts()),
            ("duality gap", self._gap_parts()),
        ):
            tol = ea + er * scale
            if not value <= tol:
                return f"QP {name} {value:.6g} exceeds its tolerance {tol:.6g}"
        return None

    def is_optimal(self, eps_abs: float | None = None, eps_rel: float | None = None) -> bool:
        """Whether the solver reported "solved" and the primal residual, dual residual and
        duality gap are each within ``eps_abs + eps_rel · scale`` (OSQP's test).

        Parameters
        ----------
        eps_abs, eps_rel : float, optional
            Tolerances; default: the solve's own (:attr:`eps_abs`, :attr:`eps_rel`).
        """
        return self._failure(eps_abs, eps_rel) is None

    def check(self, eps_abs: float | None = None, eps_rel: float | None = None) -> None:
        """Raise :class:`SolverError` naming what is not optimal (see :meth:`is_optimal`).

        Raises
        ------
        SolverError
            The solver did not report "solved" (the message gives its status), or a residual
            exceeds its tolerance (the message gives both values).
        """
        failure = self._failure(eps_abs, eps_rel)
        if failure is not None:
            raise SolverError(failure)
