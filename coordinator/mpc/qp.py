"""The QP of the MPC with linear(ised) dynamics, on OSQP: set up once, then update and warm start.

The dynamics enter as x_{l+1} = A_l x_l + B_l v_l + c_l for l = 0..N-1, where v = u / s_u are the
scaled rates, x_0 is folded into c_0 (so A_0 is not used) and A_l, B_l share fixed sparsity masks.
Two layouts of the same QP:

``SparseQP``
    variables z = [x_1..x_N, v_0..v_{N-1}, s_1..s_N]; rows: dynamics (equalities), lower and upper
    soft state bounds, rate bounds, s >= 0. Without curvature terms the Hessian is constant (Q, P,
    the rate-change band and the slack weight) and each iteration updates only the dynamics values
    in A and the bounds.
``CondensedQP``
    variables z = [v_0..v_{N-1}, s_1..s_N]; the states are eliminated, x = G v + d, so the Hessian
    G'QG + D'WD is dense in the rates and changes with every linearisation.

Curvature terms (an SQP's second-order model of the dynamics): with a ``curvature_mask`` the QP
objective gets ½ Σ_l (w_l − w̄_l)' K_l (w_l − w̄_l) over each stage's w_l = (x_l, v_l) around a
reference point w̄ (``set_curvature``); the caller keeps the total Hessian positive semidefinite.
Stage 0 uses only K_0's rate block (x_0 is fixed). In the sparse layout this adds the stages'
(x_l, v_l) blocks (restricted to the mask) to P, whose values then change with every update;
the condensed layout can instead project its rate Hessian onto the semidefinite cone
(``CondensedQP.convexify``). ``set_rate_box`` narrows the rate bounds (a trust region), which
changes only bounds (no refactorisation).

Move blocking (``MPCConfig.move_blocks``) adds rows v_l − v_{l−1} = 0 for the stages whose rates
are tied to the previous stage's (after every other row). Every state has its own soft bounds,
penalties and linear cost (:class:`~rampnet.coordinator.mpc.problem.Problem`).

State units: inside the QP the states are x̃ = x / ``state_scale`` (``Problem.state_scale``: 1 for
occupancies, ``MPCConfig.queue_scale`` veh for ramp queues), the weights, bounds and penalties
rescaled with them (``Problem.scaled``), the dynamics Ã = D⁻¹AD, B̃ = D⁻¹B, c̃ = D⁻¹c. Every call
takes and returns states in their own units (%, veh) and multipliers per unit of them; ``z``, ``y``
and the :class:`QPData` snapshot are in the internal ones.

Wait rows (sparse layout, ``MPCConfig.wait_limits_s``): after the blocking rows, per stage and
meter x̃_{l+1,q} − (W s_u / 3600 σ) v_l − t̃_l <= 0 and 0 <= t̃_l, t = σ t̃ the excess in veh priced
at ``wait_penalty`` (+ 1e-3 per veh²) and appended to the variables. At every solve each row is
hard (slack fixed at 0, the row held with a margin of 100 x OSQP's tolerance) where the linear
dynamics meet it with every rate at the top of its box, soft elsewhere, open at a meter whose
rows are off (``Problem.wait_on``); only soft slacks are priced.

The sparsity structure (and the OSQP setup, i.e. the symbolic factorisation) is built once per
mask pair; ``set_masks`` rebuilds it when a Jacobian grows a new nonzero.

``MPCConfig.qp_solver`` other than ``"osqp"`` puts a qpsolvers backend in OSQP's place for
cross-checks (:class:`rampnet.coordinator.mpc.qp_cross.QpsolversQP`, same calls, a fresh solve each
time).
"""

from __future__ import annotations

import abc

import numpy as np
import osqp
import scipy.sparse as sp

from rampnet.common.errors import ConfigError
from rampnet.coordinator.mpc.config import MPCStatus
from rampnet.coordinator.mpc.problem import Problem
from rampnet.coordinator.mpc.qp_cross import QpsolversQP
from rampnet.coordinator.mpc.solution import QPData, QPSolution

__all__ = ["CondensedQP", "LinearisedQP", "QPData", "QPSolution", "SparseQP", "make_qp",
           "qp_status"]  # fmt: skip

_INF = np.inf
#: A hard wait row holds with a margin of this many times OSQP's tolerance (internal queue
#: units; 100 x 1e-6 x 50 veh = 0.005 veh in the rampnet preset), so that the solution's primal
#: residual does not leave it violated (and priced at ``wait_penalty`` in the merit).
_WAIT_MARGIN = 100.0
_OK_STATUSES = frozenset(
    {
        osqp.SolverStatus.OSQP_SOLVED,
        osqp.SolverStatus.OSQP_SOLVED_INACCURATE,
        osqp.SolverStatus.OSQP_MAX_ITER_REACHED,
        osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED,
    }
)
_INFEASIBLE_STATUSES = frozenset(
    {
        osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
        osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE,
    }
)


def qp_status(solution: QPSolution) -> MPCStatus:
    """The MPC status a QP solve amounts to on its own.

    ``OPTIMAL`` when OSQP reported "solved", ``MAX_ITER`` for a usable answer short of its
    tolerances (inaccurate, iteration or time cap), ``INFEASIBLE`` for certified primal
    infeasibility and ``SOLVER_ERROR`` otherwise.
    """
    if solution.usable:
        return MPCStatus.OPTIMAL if solution.solved else MPCStatus.MAX_ITER
    return MPCStatus.INFEASIBLE if solution.infeasible else MPCStatus.SOLVER_ERROR


def _structure(
    rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int], *, allow_duplicates: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CSC indices and indptr, and each entry's position in the CSC data array.

    With ``allow_duplicates`` repeated (row, col) pairs share one position (their values are
    to be summed); otherwise a repeat is an internal error.
    """
    n_rows, n_cols = shape
    keys = np.asarray(cols, dtype=np.int64) * n_rows + np.asarray(rows, dtype=np.int64)
    uniq, pos = np.unique(keys, return_inverse=True)
    if uniq.size != keys.size and not allow_duplicates:
        raise ConfigError("internal: duplicate entries in a QP sparsity structure")
    indices = (uniq % n_rows).astype(np.int32)
    counts = np.bincount(uniq // n_rows, minlength=n_cols)
    indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
    return indices, indptr, pos.astype(np.int64).ravel()


def _shift_index(segments: list[tuple[int, int]]) -> np.ndarray:
    """Gather index shifting stage-major segments by one stage (the last stage repeated)."""
    parts = []
    off = 0
    for n_stage, width in segments:
        stages = np.minimum(np.arange(1, n_stage + 1), n_stage - 1)
        parts.append(off + (stages[:, None] * width + np.arange(width)[None, :]).ravel())
        off += n_stage * width
    return np.concatenate(parts)


def _diff_band(n_h: int, m: int, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Upper triangle of 2 D'WD over v_0..v_{N-1} (rows, cols, values), v_{-1} fixed."""
    rows, cols, vals = [], [], []
    for stage in range(n_h):
        base = stage * m
        diag = 2.0 * w * (2.0 if stage < n_h - 1 else 1.0)
        rows.append(base + np.arange(m))
        cols.append(base + np.arange(m))
        vals.append(diag)
        if stage > 0:
            rows.append(base - m + np.arange(m))
            cols.append(base + np.arange(m))
            vals.append(-2.0 * w)
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)


def _blocking_rows(
    problem: Problem, row0: int, col0: int
) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], int]:
    """Rows tying each blocked stage's scaled rates to the previous stage's.

    Returns rows, columns and values of the entries (v_l − v_{l−1}, one row per meter and
    stage l = 1..N-1 whose block continues), and the number of rows.
    """
    if not problem.blocked:
        return [], [], [], 0
    m = problem.m
    tied = np.flatnonzero(problem.blocks[1:] == problem.blocks[:-1]) + 1
    rows, cols, vals = [], [], []
    for j, stage in enumerate(tied):
        r = row0 + j * m + np.arange(m)
        rows += [r, r]
        cols += [col0 + stage * m + np.arange(m), col0 + (stage - 1) * m + np.arange(m)]
        vals += [np.ones(m), -np.ones(m)]
    return rows, cols, vals, tied.size * m


class LinearisedQP(abc.ABC):
    """Common machinery: pending data, OSQP setup/update, warm starts, linear propagation.

    Parameters
    ----------
    problem : Problem
        The resolved MPC problem.
    mask_a : ndarray of bool, shape (n, n)
        Where A_l may be nonzero.
    mask_b : ndarray of bool, shape (n, m)
        Where B_l may be nonzero.
    curvature_mask : ndarray of bool, shape (n + m, n + m), optional
        Where the stage curvature blocks K_l (over (x_l, v_l)) may be nonzero; None: no curvature
        terms (the QP's Hessian is the objective's own).
    """

    #: Stage-major segments of the primal / dual vectors (stages, width), for shifting.
    _var_segments: list[tuple[int, int]]
    _con_segments: list[tuple[int, int]]

    def __init__(
        self,
        problem: Problem,
        mask_a: np.ndarray,
        mask_b: np.ndarray,
        *,
        curvature_mask: np.ndarray | None = None,
    ) -> None:
        self.problem = problem
        #: each state's unit inside the QP (``Problem.state_scale``); the calls take and return
        #: states in their own units (%, veh), the QP solves x̃ = x / scale
        self.state_scale = problem.state_scale
        self._unit = bool(np.all(self.state_scale == 1.0))
        self._pr = problem.scaled(self.state_scale)
        self.setups = 0
        self._settings = problem.config.osqp_settings()
        n, m, n_h = problem.n, problem.m, problem.horizon
        self._As = np.zeros((n_h, n, n))
        self._Bs = np.zeros((n_h, n, m))
        self._c = np.zeros((n_h, n))
        self._v_prev = np.full(m, problem.v_lo)
        self._solver: osqp.OSQP | QpsolversQP | None = None
        self._mat_dirty = True
        self._last: tuple[np.ndarray, np.ndarray] | None = None
        d = n + m
        if curvature_mask is not None:
            curvature_mask = np.asarray(curvature_mask, dtype=bool)
            if curvature_mask.shape != (d, d):
                raise ConfigError(f"curvature_mask must have shape ({d}, {d}), got "
                                  f"{curvature_mask.shape}")  # fmt: skip
            curvature_mask = curvature_mask | curvature_mask.T | np.eye(d, dtype=bool)
        self.curvature_mask = curvature_mask
        self._K = np.zeros((n_h, d, d)) if curvature_mask is not None else None
        self._w_ref = np.zeros((n_h, d))
        self._n_wait = 0
        self._wait_row = 0
        #: per stage and meter, whether the last solve's wait row was soft (None: no wait rows)
        self.wait_soft: np.ndarray | None = None
        self.set_masks(mask_a, mask_b)

    # -- data -------------------------------------------------------------------------------
    def set_masks(self, mask_a: np.ndarray, mask_b: np.ndarray) -> None:
        """(Re)build the sparsity structure; the next solve sets OSQP up again."""
        n, m = self.problem.n, self.problem.m
        mask_a = np.asarray(mask_a, dtype=bool)
        mask_b = np.asarray(mask_b, dtype=bool)
        if mask_a.shape != (n, n) or mask_b.shape != (n, m):
            raise ConfigError(
                f"Jacobian masks must have shapes ({n}, {n}) and ({n}, {m}), "
                f"got {mask_a.shape} and {mask_b.shape}"
            )
        self.mask_a = mask_a.copy()
        self.mask_b = mask_b.copy()
        self._pr = self.problem.scaled(self.state_scale)  # the current soft bounds
        self._build()
        self._var_shift = _shift_index(self._var_segments)
        self._con_shift = _shift_index(self._con_segments)
        self._mat_dirty = True
        self._curv_dirty = True
        self._solver = None
        self._last = None

    def set_dynamics(
        self,
        As: np.ndarray,  # noqa: N803
        Bs: np.ndarray,  # noqa: N803
        c: np.ndarray,
        *,
        matrices_changed: bool = True,
    ) -> None:
        """Set x_{l+1} = A_l x_l + B_l v_l + c_l.

        Parameters
        ----------
        As : ndarray, shape (N, n, n)
            State Jacobians (As[0] unused: x_0 is fixed).
        Bs : ndarray, shape (N, n, m)
            Input Jacobians in % per scaled rate unit.
        c : ndarray, shape (N, n)
            Offsets (%), with A_0 x_0 folded into c[0].
        matrices_changed : bool
            False when As and Bs are the ones of the previous call (a linear model): the matrix
            values are then not sent to OSQP again, so it keeps its factorisation.
        """
        if not self._unit:  # x̃ = x / d: Ã = D⁻¹ A D, B̃ = D⁻¹ B, c̃ = D⁻¹ c
            d = self.state_scale
            As = As * (d[None, None, :] / d[None, :, None])
            Bs = Bs / d[None, :, None]
            c = c / d
        self._As = As
        self._Bs = Bs
        self._c = c
        self._mat_dirty = self._mat_dirty or matrices_changed

    def set_curvature(self, K: np.ndarray | None, w_ref: np.ndarray | None = None) -> None:  # noqa: N803
        """Set the curvature terms ½ Σ_l (w_l − w̄_l)' K_l (w_l − w̄_l) (see the module docstring).

        Parameters
        ----------
        K : ndarray, shape (N, n + m, n + m), or None
            Symmetric stage blocks over (x_l (%), v_l (scaled rates)); entries outside
            ``curvature_mask`` and K_0's state rows and columns are ignored. None: no curvature.
        w_ref : ndarray, shape (N, n + m)
            The reference point (x_l, v_l) per stage (x_0's entries unused).

        Raises
        ------
        ConfigError
            If the QP was built without a curvature mask and ``K`` is not None, or ``K`` is
            given without ``w_ref``.
        """
        if self._K is None:
            if K is not None:
                raise ConfigError("this QP was built without curvature terms")
            return
        if K is None:
            self._K = np.zeros_like(self._K)
        else:
            if w_ref is None:
                raise ConfigError("set_curvature needs the reference point w_ref with K")
            if not self._unit:  # over (x̃, v): D_w K D_w around D_w⁻¹ w̄
                dw = np.concatenate([self.state_scale, np.ones(self.problem.m)])
                K = K * dw[None, :, None] * dw[None, None, :]  # noqa: N806
                w_ref = w_ref / dw
            self._K = K
            self._w_ref = w_ref
        self._curv_dirty = True

    def bound_duals(self, y: np.ndarray | None = None) -> np.ndarray | None:
        """Multipliers of the soft state bounds, lower + upper row, shape (N, n), per unit of
        each state (% or veh); with wait rows, each queue's also has its wait row's.

        In OSQP's convention (Lagrangian f + y'Az): negative where a lower bound is active,
        positive at an upper one. ``y`` defaults to the last usable solution's duals (None if
        there is none).
        """
        if y is None:
            if self._last is None:
                return None
            y = self._last[1]
        pr = self.problem
        lo, hi, nx = self._lo_row, self._hi_row, pr.horizon * pr.n
        duals = (y[lo : lo + nx] + y[hi : hi + nx]).reshape(pr.horizon, pr.n)
        if self._n_wait:  # a wait row's multiplier acts on its queue w_{l+1} alike
            r_w = self._wait_row
            duals[:, pr.n_occ :] += y[r_w : r_w + self._n_wait].reshape(pr.horizon, pr.m)
        return duals if self._unit else duals / self.state_scale

    def curvature_value(self, x_states: np.ndarray, v: np.ndarray) -> float:
        """½ Σ_l Δw_l' K_l Δw_l of states x_1..x_N (N, n) and scaled rates v (N, m)."""
        if self._K is None:
            return 0.0
        n = self.problem.n
        x_states = x_states / self.state_scale
        dw = np.empty_like(self._w_ref)
        dw[0, :n] = 0.0
        dw[1:, :n] = x_states[:-1] - self._w_ref[1:, :n]
        dw[:, n:] = v - self._w_ref[:, n:]
        return 0.5 * float(np.einsum("la,lab,lb->", dw, self._K, dw))

    def set_rate_box(self, lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> None:
        """Bounds of the scaled rates (N, m) for the next solves, inside [v_lo, v_hi] (a trust
        region); None restores the rate bounds themselves."""
        pr = self.problem
        nv = pr.horizon * pr.m
        rows = slice(self._rate_row, self._rate_row + nv)
        self._lo[rows] = pr.v_lo if lo is None else np.maximum(np.ravel(lo), pr.v_lo)
        self._hi[rows] = pr.v_hi if hi is None else np.minimum(np.ravel(hi), pr.v_hi)

    def update_state_bounds(self) -> None:
        """Take the problem's soft state bounds (``x_lo``, ``x_hi``, changed in place) into the
        next solves; only bounds change (no refactorisation)."""
        pr, d = self.problem, self.state_scale
        lo, hi = pr.x_lo / d, pr.x_hi / d
        if self._pr is not pr:
            self._pr.x_lo[:] = lo
            self._pr.x_hi[:] = hi
        self._set_state_bounds(np.tile(lo, pr.horizon), np.tile(hi, pr.horizon))

    @abc.abstractmethod
    def _set_state_bounds(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """Write stacked soft state bounds (N n,) into the layout's bound buffers."""

    def set_u_prev(self, v_prev: np.ndarray) -> None:
        """Set the last applied rates (scaled units), shape (m,)."""
        self._v_prev = v_prev

    def propagate(self, v: np.ndarray) -> np.ndarray:
        """States x_1..x_N (%, veh) of the linear dynamics under scaled rates ``v`` (N, m)."""
        x = self._propagate_internal(v)
        return x if self._unit else x * self.state_scale

    def _propagate_internal(self, v: np.ndarray) -> np.ndarray:
        """:meth:`propagate` in the QP's state units (x / ``state_scale``)."""
        n_h = self.problem.horizon
        x = np.empty((n_h, self.problem.n))
        x[0] = self._Bs[0] @ v[0] + self._c[0]
        for stage in range(1, n_h):
            x[stage] = self._As[stage] @ x[stage - 1] + self._Bs[stage] @ v[stage] + self._c[stage]
        return x

    # -- OSQP -------------------------------------------------------------------------------
    @property
    def needs_setup(self) -> bool:
        """True when the next solve sets OSQP up (first solve, or after new masks)."""
        return self._solver is None

    def solve(self, *, warm: tuple[np.ndarray, np.ndarray | None] | None = None) -> QPSolution:
        """Push the pending data to OSQP (setting it up if needed) and solve.

        Parameters
        ----------
        warm : (x, y) or None
            Primal (and optionally dual) start; None keeps OSQP's own last iterate.

        Returns
        -------
        QPSolution
        """
        self._fill()
        cfg = self.problem.config
        try:
            solver = self._push(warm)
        except (osqp.OSQPException, ValueError) as exc:  # bad data: report, set up afresh next time
            self._solver = None
            n_h, m, n = self.problem.horizon, self.problem.m, self.problem.n
            return QPSolution(
                v=np.full((n_h, m), np.nan),
                x=np.full((n_h, n), np.nan),
                usable=False,
                solved=False,
                infeasible=False,
                status=f"OSQP setup/update failed: {exc}",
                iterations=0,
                z=None,
                y=None,
                data=None,
                eps_abs=cfg.osqp_eps_abs,
                eps_rel=cfg.osqp_eps_rel,
            )
        res = solver.solve(raise_error=False)
        status = res.info.status_val
        n_h, m = self.problem.horizon, self.problem.m
        x = np.asarray(res.x, dtype=float)
        y = np.asarray(res.y, dtype=float)
        usable = status in _OK_STATUSES and x.shape == (self._p_shape[0],)
        usable = usable and bool(np.isfinite(x).all())
        if usable:  # res.x, res.y are fresh arrays (OSQP copies its solution out)
            self._last = (x, y)
            v = x[self._v_slice].reshape(n_h, m)
            states = self._states(x, v)
        else:
            v = np.full((n_h, m), np.nan)
            states = np.full((n_h, self.problem.n), np.nan)
        return QPSolution(
            v=v,
            x=states,
            usable=usable,
            solved=usable and status == osqp.SolverStatus.OSQP_SOLVED,
            infeasible=status in _INFEASIBLE_STATUSES,
            status=str(res.info.status),
            iterations=int(res.info.iter),
            z=x,
            y=y,
            data=self._snapshot(),
            eps_abs=cfg.osqp_eps_abs,
            eps_rel=cfg.osqp_eps_rel,
        )

    def _snapshot(self) -> QPData:
        """The QP as last sent to the solver (its value buffers copied: they change in place)."""
        return QPData(
            p_data=self._p_data.copy(),
            p_indices=self._p_ind,
            p_indptr=self._p_ptr,
            a_data=self._a_data.copy(),
            a_indices=self._a_ind,
            a_indptr=self._a_ptr,
            shape=self._a_shape,
            q=self._q.copy(),
            lo=self._lo.copy(),
            hi=self._hi.copy(),
        )

    def _push(self, warm: tuple[np.ndarray, np.ndarray | None] | None) -> osqp.OSQP | QpsolversQP:
        """Set OSQP up (first time / new masks) or update its values; apply the warm start.

        Returns the solver (an ``osqp.OSQP``, or its qpsolvers stand-in) ready to solve.
        """
        solver = self._solver
        if solver is None:
            backend = self.problem.config.qp_solver
            solver = osqp.OSQP() if backend == "osqp" else QpsolversQP(backend)
            p_mat = sp.csc_matrix((self._p_data, self._p_ind, self._p_ptr), self._p_shape)
            a_mat = sp.csc_matrix((self._a_data, self._a_ind, self._a_ptr), self._a_shape)
            solver.setup(p_mat, self._q, a_mat, self._lo, self._hi, **self._settings)
            self._solver = solver
            self.setups += 1
        else:
            p_changed = self._p_changed()
            if self._mat_dirty and p_changed:
                solver.update(q=self._q, l=self._lo, u=self._hi, Px=self._p_data,
                              Ax=self._a_data)  # fmt: skip
            elif self._mat_dirty:
                solver.update(q=self._q, l=self._lo, u=self._hi, Ax=self._a_data)
            elif p_changed:
                solver.update(q=self._q, l=self._lo, u=self._hi, Px=self._p_data)
            else:
                solver.update(q=self._q, l=self._lo, u=self._hi)
        self._mat_dirty = False
        self._curv_dirty = False
        if warm is not None:
            x0, y0 = warm
            if y0 is None:
                solver.warm_start(x=x0)
            else:
                solver.warm_start(x=x0, y=y0)
        return solver

    @property
    def last(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The last usable primal-dual solution (what :meth:`shifted_start` shifts)."""
        return self._last

    @last.setter
    def last(self, value: tuple[np.ndarray, np.ndarray] | None) -> None:
        self._last = value

    @property
    def last_rates(self) -> np.ndarray | None:
        """Scaled rates (N, m) of :attr:`last` as OSQP returned them, not clipped into the
        rate box (None before a usable solution)."""
        if self._last is None:
            return None
        n_h, m = self.problem.horizon, self.problem.m
        return self._last[0][self._v_slice].reshape(n_h, m).copy()

    def shifted_start(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The last usable primal-dual solution shifted by one stage (for the next control step)."""
        if self._last is None:
            return None
        x, y = self._last
        return x[self._var_shift], y[self._con_shift]

    def _p_changed(self) -> bool:
        """True when the pending update changes P's values."""
        return (self._mat_dirty and self._p_varies) or (self._curv_dirty and self._K is not None)

    def _stage_gather(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Curvature entries kept per stage: (stage, a, b) into K (upper triangle of the mask;
        stage 0: the rate block only) and each entry's global (row, col) in (x_1.., v_0..)."""
        pr = self.problem
        n, n_h = pr.n, pr.horizon
        assert self.curvature_mask is not None  # called only when building curvature terms
        ka, kb = np.nonzero(np.triu(self.curvature_mask))
        st, aa, bb = [], [], []
        for stage in range(n_h):
            keep = (ka >= n) if stage == 0 else np.ones(ka.size, dtype=bool)
            st.append(np.full(int(keep.sum()), stage))
            aa.append(ka[keep])
            bb.append(kb[keep])
        return np.concatenate(st), np.concatenate(aa), np.concatenate(bb), ka

    def _curvature_q(self, k: np.ndarray) -> np.ndarray:
        """−K_l w̄_l per stage for the stage blocks ``k`` (N, n + m, n + m), shape (N, n + m)
        (stage 0's state part zero)."""
        g = -np.einsum("lab,lb->la", k, self._w_ref)
        g[0, : self.problem.n] = 0.0
        return g

    # -- layout hooks -------------------------------------------------------------------------
    #: q, l and u as sent to OSQP (written in place by ``_fill`` and ``set_rate_box``)
    _q: np.ndarray
    _lo: np.ndarray
    _hi: np.ndarray
    _v_slice: slice
    _lo_row: int
    _hi_row: int
    _rate_row: int
    _p_shape: tuple[int, int]
    _a_shape: tuple[int, int]
    _p_varies: bool

    @abc.abstractmethod
    def _build(self) -> None:
        """Lay out the variables and the constant sparsity pattern (once per model)."""

    @abc.abstractmethod
    def _fill(self) -> None:
        """Write the pending data into the CSC data, q and bound buffers."""

    def _states(self, z: np.ndarray, v: np.ndarray) -> np.ndarray:
        """States x_1..x_N (N, n) of the linear dynamics under the solution's rates ``v``.

        Propagated exactly rather than read from ``z``: the solution's states satisfy the
        dynamics only to OSQP's tolerance, which would blur the SQP's predicted decrease.
        """
        return self.propagate(v)

    @abc.abstractmethod
    def primal(self, x_states: np.ndarray, v: np.ndarray) -> np.ndarray:
        """A primal vector for states x_1..x_N (N, n) and scaled rates v (N, m)."""

    def _set_p_structure(
        self, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray, size: int
    ) -> np.ndarray:
        """Set P's structure and data (entry order); return the entries' CSC positions."""
        self._p_shape = (size, size)
        self._p_ind, self._p_ptr, pos = _structure(rows, cols, self._p_shape,
                                                   allow_duplicates=True)  # fmt: skip
        self._p_data = np.zeros(self._p_ind.size)
        np.add.at(self._p_data, pos, vals)
        return pos

    def _set_a_structure(
        self, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray, shape: tuple[int, int]
    ) -> np.ndarray:
        """Set A's structure and data (entry order, varying entries 0); return CSC positions."""
        self._a_shape = shape
        self._a_ind, self._a_ptr, pos = _structure(rows, cols, shape)
        self._a_data = np.empty(rows.size)
        self._a_data[pos] = vals
        return pos


class SparseQP(LinearisedQP):
    """Stacked states, scaled rates and slacks; banded dynamics rows (see the module docstring)."""

    _p_varies = False

    def _build(self) -> None:
        pr = self._pr
        n, m, n_h = pr.n, pr.m, pr.horizon
        nx, nv = n_h * n, n_h * m
        ox, ov, os_ = 0, nx, nx + nv  # column offsets of x, v, s
        ot = 2 * nx + nv  # column offset of the wait rows' slacks t
        n_w = nv if pr.wait_h is not None else 0
        n_cols = 2 * nx + nv + n_w
        self._v_slice = slice(ov, ov + nv)
        self._var_segments = [(n_h, n), (n_h, m), (n_h, n)]
        self._con_segments = [(n_h, n), (n_h, n), (n_h, n), (n_h, m), (n_h, n)]
        r_dyn, r_lo, r_hi, r_in, r_sb = 0, nx, 2 * nx, 3 * nx, 3 * nx + nv
        self._lo_row, self._hi_row, self._rate_row = r_lo, r_hi, r_in
        ix = np.arange(nx)
        iv = np.arange(nv)
        # constant entries
        rows = [r_dyn + ix, r_lo + ix, r_lo + ix, r_hi + ix, r_hi + ix, r_in + iv, r_sb + ix]
        cols = [ox + ix, ox + ix, os_ + ix, ox + ix, os_ + ix, ov + iv, os_ + ix]
        vals = [np.ones(nx), np.ones(nx), np.ones(nx), np.ones(nx), -np.ones(nx), np.ones(nv),
                np.ones(nx)]  # fmt: skip
        b_rows, b_cols, b_vals, n_blk = _blocking_rows(pr, 4 * nx + nv, ov)
        rows, cols, vals = rows + b_rows, cols + b_cols, vals + b_vals
        n_rows = 4 * nx + nv + n_blk
        if n_blk:
            self._con_segments.append((1, n_blk))
        r_w = n_rows  # wait rows x̃_{l+1,q} − (W su / 3600 σ) v_l − t_l <= 0, then 0 <= t_l
        if n_w:
            assert pr.wait_h is not None
            sigma = self.state_scale[pr.n_occ :]
            self._wait_coef = pr.wait_h * self.problem.config.rate_scale / sigma
            iw = np.arange(n_w)
            w_stage, meter = np.divmod(iw, m)
            rows += [r_w + iw, r_w + iw, r_w + iw, r_w + n_w + iw]
            cols += [ox + w_stage * n + pr.n_occ + meter, ov + iw, ot + iw, ot + iw]
            vals += [np.ones(n_w), -self._wait_coef[meter], -np.ones(n_w), np.ones(n_w)]
            self._var_segments.append((n_h, m))
            self._con_segments += [(n_h, m), (n_h, m)]
            n_rows += 2 * n_w
        self._n_wait, self._wait_row, self._wait_col = n_w, r_w, ot
        n_const = sum(v.size for v in vals)
        # -A_l (l >= 1): row block of x_{l+1}, column block of x_l
        ai, aj = np.nonzero(self.mask_a)
        for stage in range(1, n_h):
            rows.append(r_dyn + stage * n + ai)
            cols.append(ox + (stage - 1) * n + aj)
        bi, bj = np.nonzero(self.mask_b)
        for stage in range(n_h):
            rows.append(r_dyn + stage * n + bi)
            cols.append(ov + stage * m + bj)
        n_a = (n_h - 1) * ai.size
        vals.append(np.zeros(n_a + n_h * bi.size))
        pos = self._set_a_structure(np.concatenate(rows), np.concatenate(cols),
                                    np.concatenate(vals), (n_rows, n_cols))  # fmt: skip
        self._pos_a = pos[n_const : n_const + n_a]
        self._pos_b = pos[n_const + n_a :]
        # the objective's Hessian (upper triangle), plus the curvature blocks' pattern
        pr_rows, pr_cols, pr_vals = _diff_band(n_h, m, pr.w_dv)
        p_rows = [ix, ov + pr_rows, os_ + ix]
        p_cols = [ix, ov + pr_cols, os_ + ix]
        p_vals = [2.0 * pr.stage_q.ravel(), pr_vals, np.tile(2.0 * pr.rho2, n_h)]
        w_sigma = np.tile(self.state_scale[pr.n_occ :], n_h) if n_w else np.zeros(0)
        if n_w:  # the wait slacks' price per vehicle, t = σ t̃
            p_rows.append(ot + np.arange(n_w))
            p_cols.append(ot + np.arange(n_w))
            p_vals.append(2.0 * pr.wait_rho2 * w_sigma**2)
        n_base = sum(v.size for v in p_vals)
        if self.curvature_mask is not None:
            st, ka, kb, _ = self._stage_gather()

            # local index a < n: x_stage (column block stage - 1); a >= n: v_stage
            def glob(stage: np.ndarray, a: np.ndarray) -> np.ndarray:
                return np.where(a < n, ox + (stage - 1) * n + a, ov + stage * m + (a - n))

            p_rows.append(glob(st, ka))
            p_cols.append(glob(st, kb))
            p_vals.append(np.zeros(st.size))
            self._k_gather = (st, ka, kb)
        pos = self._set_p_structure(np.concatenate(p_rows), np.concatenate(p_cols),
                                    np.concatenate(p_vals), n_cols)  # fmt: skip
        self._p_base = self._p_data.copy()
        self._pos_k = pos[n_base:]
        # constant parts of q and the bounds
        self._q_const = np.concatenate([pr.stage_c.ravel(), np.zeros(nv), np.tile(pr.rho1, n_h),
                                        pr.wait_rho1 * w_sigma])  # fmt: skip
        self._q = self._q_const.copy()
        self._lo = np.concatenate(
            [np.zeros(nx), np.tile(pr.x_lo, n_h), np.full(nx, -_INF), np.full(nv, pr.v_lo),
             np.zeros(nx), np.zeros(n_blk), np.full(n_w, -_INF), np.zeros(n_w)]
        )  # fmt: skip
        self._hi = np.concatenate(
            [np.zeros(nx), np.full(nx, _INF), np.tile(pr.x_hi, n_h), np.full(nv, pr.v_hi),
             np.full(nx, _INF), np.zeros(n_blk), np.zeros(n_w), np.full(n_w, _INF)]
        )  # fmt: skip
        self._nx, self._ov, self._m, self._nv = nx, ov, m, nv
        self._q_vprev = -2.0 * pr.w_dv

    def _fill(self) -> None:
        if self._mat_dirty:
            self._a_data[self._pos_a] = self._As[1:][:, self.mask_a].ravel()
            self._a_data[self._pos_a] *= -1.0
            self._a_data[self._pos_b] = self._Bs[:, self.mask_b].ravel()
            self._a_data[self._pos_b] *= -1.0
        q = self._q
        q[:] = self._q_const
        q[self._ov : self._ov + self._m] += self._q_vprev * self._v_prev
        if self._K is not None:
            if self._curv_dirty:
                st, ka, kb = self._k_gather
                self._p_data[:] = self._p_base
                self._p_data[self._pos_k] += self._K[st, ka, kb]
            g = self._curvature_q(self._K)
            n = self.problem.n
            q[: self._nx - n] += g[1:, :n].ravel()
            q[self._ov : self._ov + self._nv] += g[:, n:].ravel()
        c = self._c.ravel()
        self._lo[: self._nx] = c
        self._hi[: self._nx] = c
        if self._n_wait:
            self._set_wait_rows()

    def _set_wait_rows(self) -> None:
        """Each wait row hard (its slack fixed at 0, the row held with a small margin) where the
        linear dynamics meet it with every rate at the top of its box (then that plan satisfies
        all hard rows at once: the QP stays feasible), soft (slack >= 0, priced) elsewhere."""
        pr = self.problem
        cfg = pr.config
        nv = pr.horizon * pr.m
        margin = _WAIT_MARGIN * max(cfg.osqp_eps_abs, cfg.osqp_eps_rel)
        v_top = self._hi[self._rate_row : self._rate_row + nv].reshape(pr.horizon, pr.m)
        with np.errstate(all="ignore"):
            x_top = self._propagate_internal(v_top)
            excess = x_top[:, pr.n_occ :] - self._wait_coef * v_top
        hard = excess <= -2.0 * margin  # NaN: soft
        on = np.ones(pr.m, dtype=bool) if pr.wait_on is None else pr.wait_on
        row_hi = np.where(hard, -margin, 0.0)
        row_hi[:, ~on] = _INF  # a meter without wait rows: the row open, its slack 0
        slack_hi = np.where(hard | ~on, 0.0, _INF)
        self.wait_soft = soft = ~hard & on
        r_w, n_w, ot = self._wait_row, self._n_wait, self._wait_col
        self._hi[r_w : r_w + n_w] = row_hi.ravel()
        self._hi[r_w + n_w : r_w + 2 * n_w] = slack_hi.ravel()
        # only a soft row's slack is priced: a fixed slack's price (wait_penalty · σ per unit,
        # 5e4 by default) would only set OSQP's cost scaling (~6x the ADMM iterations)
        self._q[ot : ot + n_w] *= soft.ravel()

    def _set_state_bounds(self, lo: np.ndarray, hi: np.ndarray) -> None:
        nx = self._nx
        self._lo[nx : 2 * nx] = lo
        self._hi[2 * nx : 3 * nx] = hi

    def primal(self, x_states: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Primal vector [x_1..x_N, v, s(, t)] with slacks at the states' violation (and the
        wait rows' excess), states in their own units."""
        xs = x_states / self.state_scale
        parts = [xs.ravel(), v.ravel(), self._pr.violation(xs).ravel()]
        if self._n_wait:
            pr = self.problem
            excess = pr.wait_excess(x_states, v * pr.config.rate_scale)
            parts.append((np.maximum(0.0, excess) / self.state_scale[pr.n_occ :]).ravel())
        return np.concatenate(parts)


class CondensedQP(LinearisedQP):
    """Scaled rates and slacks only; states eliminated (see the module docstring).

    With curvature terms and ``convexify`` (set by the caller) the rate Hessian, objective plus
    Σ_l J_l' K_l J_l, is projected onto the positive semidefinite cone (negative eigenvalues
    clipped): the reduced Hessian itself is convexified, so the stage blocks K_l may be
    indefinite.
    """

    _p_varies = True
    convexify = False

    def _build(self) -> None:
        pr = self._pr
        if pr.wait_h is not None:
            raise ConfigError("the condensed QP has no wait rows: use formulation = 'sparse'")
        n, m, n_h = pr.n, pr.m, pr.horizon
        nx, nv = n_h * n, n_h * m
        ov, os_ = 0, nv
        self._v_slice = slice(ov, ov + nv)
        self._var_segments = [(n_h, m), (n_h, n)]
        self._con_segments = [(n_h, n), (n_h, n), (n_h, m), (n_h, n)]
        # sparsity of G = dx/dv (block lower triangular)
        ma = self.mask_a.astype(float)
        g_mask = np.zeros((nx, nv), dtype=bool)
        for stage in range(n_h):  # row block of x_{stage+1}
            rs = slice(stage * n, (stage + 1) * n)
            if stage > 0:
                prev = g_mask[(stage - 1) * n : stage * n]
                g_mask[rs] = (ma @ prev.astype(float)) > 0
            g_mask[rs, stage * m : (stage + 1) * m] = self.mask_b
        self._g_mask = g_mask
        gi, gj = np.nonzero(g_mask)
        r_lo, r_hi, r_in, r_sb = 0, nx, 2 * nx, 2 * nx + nv
        self._lo_row, self._hi_row, self._rate_row = r_lo, r_hi, r_in
        ix, iv = np.arange(nx), np.arange(nv)
        rows = [r_lo + gi, r_hi + gi, r_lo + ix, r_hi + ix, r_in + iv, r_sb + ix]
        cols = [ov + gj, ov + gj, os_ + ix, os_ + ix, ov + iv, os_ + ix]
        vals = [np.zeros(2 * gi.size), np.ones(nx), -np.ones(nx), np.ones(nv), np.ones(nx)]
        b_rows, b_cols, b_vals, n_blk = _blocking_rows(pr, 3 * nx + nv, ov)
        if n_blk:
            self._con_segments.append((1, n_blk))
        pos = self._set_a_structure(np.concatenate(rows + b_rows), np.concatenate(cols + b_cols),
                                    np.concatenate(vals + b_vals),
                                    (3 * nx + nv + n_blk, nv + nx))  # fmt: skip
        self._pos_g1, self._pos_g2 = pos[: gi.size], pos[gi.size : 2 * gi.size]
        # Hessian pattern: G'G plus the rate-change band, slack diagonal
        gf = g_mask.astype(float)
        h_mask = (gf.T @ gf) > 0
        if self.curvature_mask is not None:
            h_mask[:] = True  # Σ J_l' K_l J_l: dense in the rates
        br, bc, bv = _diff_band(n_h, m, pr.w_dv)
        h_mask[br, bc] = True
        hr, hc = np.nonzero(np.triu(h_mask))
        self._h_rows, self._h_cols = hr, hc
        band = np.zeros((nv, nv))
        band[br, bc] = bv
        band[bc, br] = bv
        self._band = band
        p_vals = np.concatenate([np.zeros(hr.size), np.tile(2.0 * pr.rho2, n_h)])
        pos = self._set_p_structure(np.concatenate([hr, os_ + ix]), np.concatenate([hc, os_ + ix]),
                                    p_vals, nv + nx)  # fmt: skip
        self._pos_h = pos[: hr.size]
        self._q = np.concatenate([np.zeros(nv), np.tile(pr.rho1, n_h)])
        self._lo = np.concatenate([np.zeros(nx), np.full(nx, -_INF), np.full(nv, pr.v_lo),
                                   np.zeros(nx), np.zeros(n_blk)])  # fmt: skip
        self._hi = np.concatenate([np.full(nx, _INF), np.zeros(nx), np.full(nv, pr.v_hi),
                                   np.full(nx, _INF), np.zeros(n_blk)])  # fmt: skip
        self._qvec = pr.stage_q.ravel()
        self._cvec = pr.stage_c.ravel()
        self._xlo = np.tile(pr.x_lo, n_h)
        self._xhi = np.tile(pr.x_hi, n_h)
        self._q_vprev = -2.0 * pr.w_dv
        self._nx, self._nv = nx, nv
        self._g: np.ndarray | None = None

    def _gain(self) -> np.ndarray:
        """G = dx/dv, shape (N n, N m), block lower triangular."""
        pr = self.problem
        n, m, n_h = pr.n, pr.m, pr.horizon
        g = np.zeros((self._nx, self._nv))
        for stage in range(n_h):
            rs = slice(stage * n, (stage + 1) * n)
            if stage > 0:
                g[rs, : stage * m] = self._As[stage] @ g[(stage - 1) * n : stage * n, : stage * m]
            g[rs, stage * m : (stage + 1) * m] = self._Bs[stage]
        return g

    def _offset(self) -> np.ndarray:
        """d, the states' part independent of v, shape (N n,)."""
        d = np.empty((self.problem.horizon, self.problem.n))
        d[0] = self._c[0]
        for stage in range(1, self.problem.horizon):
            d[stage] = self._As[stage] @ d[stage - 1] + self._c[stage]
        return d.ravel()

    def curvature_value(self, x_states: np.ndarray, v: np.ndarray) -> float:
        """½ Δv' H Δv with H the curvature terms' rate Hessian as sent to OSQP (after the
        projection with ``convexify``); equal to the stage sum without it."""
        if self._K is None:
            return 0.0
        dv = v.ravel() - self._w_ref[:, self.problem.n :].ravel()
        return 0.5 * float(dv @ self._h_add @ dv)

    def _curvature_hessian(self) -> np.ndarray:
        """Σ_l J_l' K_l J_l over the rates, shape (nv, nv)."""
        pr = self.problem
        n, m, n_h = pr.n, pr.m, pr.horizon
        k, gain = self._K, self._g
        assert k is not None and gain is not None  # with curvature terms, after the gain G
        h = np.zeros((self._nv, self._nv))
        for stage in range(n_h):
            vs = slice(stage * m, (stage + 1) * m)
            h[vs, vs] += k[stage, n:, n:]
            if stage == 0:
                continue
            g_l = gain[(stage - 1) * n : stage * n]  # d x_stage / d v
            kxx, kxv = k[stage, :n, :n], k[stage, :n, n:]
            h += g_l.T @ kxx @ g_l
            cross = g_l.T @ kxv  # (nv, m)
            h[:, vs] += cross
            h[vs, :] += cross.T
        return h

    def _fill(self) -> None:
        pr = self.problem
        curv = self._K is not None
        if self._mat_dirty or self._g is None or (curv and self._curv_dirty):
            if self._mat_dirty or self._g is None:
                self._g = self._gain()
                self._gq = self._g.T * self._qvec
                gv = self._g[self._g_mask]
                self._a_data[self._pos_g1] = gv
                self._a_data[self._pos_g2] = gv
            hess = 2.0 * (self._gq @ self._g) + self._band
            if curv:
                h_c = self._curvature_hessian()
                if self.convexify:
                    total = _project_psd(hess + h_c)
                    h_c = total - hess
                    hess = total
                else:
                    hess = hess + h_c
                self._h_add = h_c
                self._q_curv = -(h_c @ self._w_ref[:, self.problem.n :].ravel())
            self._p_data[self._pos_h] = hess[self._h_rows, self._h_cols]
        d = self._offset()
        self._d = d
        nv, nx = self._nv, self._nx
        self._q[:nv] = self._g.T @ (2.0 * self._qvec * d + self._cvec)
        self._q[: pr.m] += self._q_vprev * self._v_prev
        if curv:
            self._q[:nv] += self._q_curv
        self._lo[:nx] = self._xlo - d
        self._hi[nx : 2 * nx] = self._xhi - d

    def _states(self, z: np.ndarray, v: np.ndarray) -> np.ndarray:
        x = (self._g @ v.ravel() + self._d).reshape(self.problem.horizon, self.problem.n)
        return x if self._unit else x * self.state_scale

    def _set_state_bounds(self, lo: np.ndarray, hi: np.ndarray) -> None:
        self._xlo, self._xhi = lo, hi

    def primal(self, x_states: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Primal vector [v, s] with slacks at the states' violation (states in their own
        units)."""
        xs = x_states / self.state_scale
        return np.concatenate([v.ravel(), self._pr.violation(xs).ravel()])


def _project_psd(h: np.ndarray) -> np.ndarray:
    """A symmetric matrix with its negative eigenvalues set to 0."""
    lam, vec = np.linalg.eigh(h)
    if lam[0] >= 0.0:
        return h
    return (vec * np.maximum(lam, 0.0)) @ vec.T


def make_qp(
    problem: Problem,
    mask_a: np.ndarray,
    mask_b: np.ndarray,
    *,
    curvature_mask: np.ndarray | None = None,
) -> LinearisedQP:
    """The QP layout chosen by ``problem.config.formulation``."""
    cls = CondensedQP if problem.config.formulation == "condensed" else SparseQP
    return cls(problem, mask_a, mask_b, curvature_mask=curvature_mask)
