"""Nonlinear MPC by sequential quadratic programming over OSQP (``SQPMPC``).

Method:

* Iterate: a rate plan u_0..u_{N-1}, always inside [r_min, r_max], and states x_1..x_N.
  Shooting (``MPCConfig.shooting``): in single shooting the states are the plan's rollout, so
  every iterate is a dynamically consistent plan. An identified model can be unstable: the
  rollout of a poor plan may leave [0, 100] % by many orders of magnitude (the recorded
  glendale SINDYc model reaches 1e20 % within four steps), and the linearisation along it is then
  useless. Multiple shooting starts from the rollout with each state clipped into [0, 100] %,
  lets the states move as variables of the QP and puts the defects x_{l+1} − F(x_l, u_l) into
  the merit with an exact ℓ1 penalty ν (kept above the multipliers and raised so that each QP
  step is a descent direction); it converges once every defect is below ``tol_defect``, and the
  returned plan's states are its rollout. ``"auto"`` (default) takes multiple shooting only for
  a start whose rollout leaves [0, 100] %.
* Each iteration linearises F at the stage points (the model's Jacobians at (x_l, u_l)) and
  solves the QP of the problem with those linear dynamics (:mod:`rampnet.coordinator.mpc.qp`). OSQP
  is set up once per Jacobian sparsity; later QPs update values and warm start from the previous
  QP's primal-dual pair.
* Hessian (``MPCConfig.hessian``): the objective's own (``"gauss_newton"``, default: the cost is
  quadratic, the model's curvature is ignored as in Gauss-Newton / RTI schemes), or
  ``"exact"``: plus the dynamics' curvature weighted by their multipliers,
  Σ_i p_{l+1,i} ∇²F_i(x_l, u_l) per stage (the Lagrangian's Hessian), the multipliers from the
  adjoint recursion p_l = 2Q_l(x_l − ô) + μ_l + A_l' p_{l+1} with μ the soft bounds'
  multipliers of the last QP. OSQP needs a convex QP: each stage block has its negative
  eigenvalues clipped (large blocks: a diagonal shift that keeps their sparsity; the condensed
  layout clips the reduced Hessian itself). Second derivatives come from differencing the
  Jacobians once at construction when they are affine in (x, u) (quadratic models such as
  SINDYc of degree 2; zero for affine ones such as DMDc), else along the iterate every
  iteration. Measured on the recorded glendale SINDYc model and a synthetic SINDYc fit
  (``benchmarks/mpc_vs_ipopt.py``): the exact Hessian is correct (it matches the reduced
  objective's finite-difference Hessian) but does not pay on these strongly nonconvex models:
  with negative curvature clipped the QP steps run to the rate bounds, and the runs reached
  IPOPT's objective on fewer states than Gauss-Newton's in every configuration tried (single and
  multi-start, sparse and condensed, line search and trust region).
* Globalisation (``MPCConfig.globalisation``): a backtracking (Armijo) line search along the QP
  step on the merit φ = J + ε‖Δu/s_u‖² + ρ₁ Σ viol + ρ₂ Σ viol² (+ ν Σ |defects| in multiple
  shooting). This is an exact ℓ1 penalty of the soft state bounds; the QP model's decrease
  φ − m(step) >= 0 is the predicted decrease (it vanishes exactly at a KKT point of the penalty
  problem). With the exact Hessian a failed line search retries with a proximal term μ‖Δv‖²
  (μ raised tenfold per retry). ``"trust_region"``: a box trust region on the rate step instead
  (ratio test, adaptive radius); measured worse on the nonconvex models (its steps stay on the
  box's edge and runs stall), so it is an option only. ``"none"``: full steps.
* Multi-start (``MPCConfig.starts``, ``random_starts``): the primary run starts from the previous
  plan shifted by one step (``warm=True``) or u_prev held. If it has not converged within
  ``starts_after`` iterations, the alternative plans (constant r_min, mid-range and r_max plans,
  and seeded random plans) each run ``screen_iter`` iterations, the ``screen_keep`` best runs
  continue to ``max_iter`` and the lowest merit wins. A problem that converges quickly (a
  well-behaved model, a warm start) pays nothing; on the nonconvex recorded models the local
  optima differ by factors of 2 and more, and IPOPT itself, started elsewhere, lands in other
  ones.
* Stop: predicted decrease below ``tol_decrease · (1 + |φ|)`` or an accepted step whose largest rate
  change is below ``tol_step``, or a full step whose merit the QP model predicted to
  ``tol_model`` (states consistent in multiple shooting) → ``OPTIMAL``; cap ``max_iter`` →
  ``MAX_ITER``; no sufficient decrease → ``STALLED``; a failed QP or a non-finite model value →
  ``SOLVER_ERROR`` / ``INFEASIBLE`` with the last accepted plan (the shifted previous plan or
  u_prev held when no run gave a usable plan).
* Receding horizon: ``solve(..., warm=True)`` starts from the previous plan shifted by one step
  and warm starts OSQP with the previous solution shifted likewise.

Jacobian sparsity: taken from the model's optional ``jacobian_sparsity()`` (returning boolean
masks of shapes (n, n) and (n, m)), or else probed at a few random points of the bounds box; a
Jacobian that later shows a nonzero outside the masks grows them and sets OSQP up again.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from rampnet.common.errors import ConfigError
from rampnet.coordinator.model import DynamicsModel
from rampnet.coordinator.mpc.config import MPCConfig, MPCResult, MPCStatus
from rampnet.coordinator.mpc.problem import Problem, check_u_prev, rollout
from rampnet.coordinator.mpc.qp import CondensedQP, QPSolution, make_qp, qp_status

__all__ = ["SQPMPC", "JACOBIAN_SPARSITY", "Curvature", "model_curvature", "probe_sparsity"]

#: Optional model method: ``jacobian_sparsity() -> (mask_A (n, n) bool, mask_B (n, m) bool)``.
JACOBIAN_SPARSITY = "jacobian_sparsity"

#: Proximal weights of the line-search safeguard (per scaled rate unit squared).
_PROX_START, _PROX_GROWTH, _PROX_TRIES = 1.0, 10.0, 3

#: Trust region: accept a step when actual / predicted decrease >= _TR_ACCEPT; grow the radius
#: after a good (> _TR_GOOD) step at its edge, shrink it after a poor (< _TR_POOR) one, and to
#: _TR_SHRINK times the step after a rejected one.
_TR_ACCEPT, _TR_POOR, _TR_GOOD, _TR_GROW, _TR_SHRINK = 0.1, 0.25, 0.75, 2.0, 0.25


def probe_sparsity(
    model: DynamicsModel, config: MPCConfig, *, points: int = 8, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Union of the Jacobians' nonzeros at random points of the bounds box.

    Parameters
    ----------
    model : DynamicsModel
        The model.
    config : MPCConfig
        Supplies the box of typical states (each state's soft bounds, finite) x [r_min, r_max].
    points : int
        Number of random points (plus the box centre).
    seed : int
        Seed of the points.

    Returns
    -------
    mask_a : ndarray of bool, shape (n, n)
    mask_b : ndarray of bool, shape (n, m)
    """
    n, m = len(model.station_ids), len(model.meter_ids)
    pr = Problem.build(config, n, m)
    rng = np.random.default_rng(seed)
    xs = [0.5 * (pr.probe_lo + pr.probe_hi)]
    us = [np.full(m, 0.5 * (config.r_min + config.r_max))]
    xs += list(rng.uniform(pr.probe_lo, pr.probe_hi, (points, n)))
    us += list(rng.uniform(config.r_min, config.r_max, (points, m)))
    mask_a = np.zeros((n, n), dtype=bool)
    mask_b = np.zeros((n, m), dtype=bool)
    for x, u in zip(xs, us, strict=True):
        a, b = model.jacobians(x, u)
        mask_a |= np.asarray(a) != 0
        mask_b |= np.asarray(b) != 0
    return mask_a, mask_b


@dataclass(frozen=True, eq=False)
class Curvature:
    """Second derivatives of a model's step F in the SQP's variables w = (x (%), v = u / s_u).

    Attributes
    ----------
    kind : {"zero", "constant", "varying"}
        Affine model (no curvature), constant second derivatives (quadratic model), or second
        derivatives that change with the point (differenced every iteration).
    mask : ndarray of bool, shape (d, d), d = n + m
        Where Σ_i p_i ∇²F_i may be nonzero.
    tensor : ndarray or sparse matrix, shape (d * d, n), or None
        For ``"constant"``: column i is ∇²F_i flattened.
    """

    kind: str
    mask: np.ndarray
    tensor: np.ndarray | sp.csr_matrix | None = None


def _jac_w(model: DynamicsModel, w: np.ndarray, n: int, su: float) -> np.ndarray:
    """[A, B s_u] (n, n + m) at w = (x, v)."""
    a, b = model.jacobians(w[:n], w[n:] * su)
    return np.hstack([np.asarray(a, dtype=float), np.asarray(b, dtype=float) * su])


def model_curvature(
    model: DynamicsModel,
    config: MPCConfig,
    masks: tuple[np.ndarray, np.ndarray],
    *,
    seed: int = 0,
) -> Curvature:
    """Find out whether a model's second derivatives are zero, constant or varying.

    The Jacobians are differenced forward at the bounds box's centre along each variable (steps
    of a tenth of the box); the result is accepted as constant when it is symmetric and predicts
    the Jacobian's change to the box's two extreme corners and to four random points of it to
    1e-7 (relative). A model with kinks elsewhere can pass this test: give such a model
    ``hessian="gauss_newton"`` (the default).

    Parameters
    ----------
    model : DynamicsModel
    config : MPCConfig
        Supplies the box and the rate scale.
    masks : (ndarray, ndarray)
        Jacobian sparsity masks (n, n), (n, m): the varying kind's curvature pattern.
    seed : int
        Seed of the check point.

    Returns
    -------
    Curvature
    """
    n, m = len(model.station_ids), len(model.meter_ids)
    d, su = n + m, config.rate_scale
    pr = Problem.build(config, n, m)
    lo = np.concatenate([pr.probe_lo, np.full(m, config.r_min / su)])
    hi = np.concatenate([pr.probe_hi, np.full(m, config.r_max / su)])
    uses = np.hstack([np.asarray(masks[0], bool), np.asarray(masks[1], bool)])
    structural = (uses.T.astype(float) @ uses.astype(float)) > 0
    varying = Curvature("varying", structural | np.eye(d, dtype=bool))
    w1 = 0.5 * (lo + hi)
    checks = [lo, hi, *np.random.default_rng(seed).uniform(lo, hi, (4, d))]
    with np.errstate(all="ignore"):
        j1 = _jac_w(model, w1, n, su)
        js = [_jac_w(model, w, n, su) for w in checks]
        if not (np.isfinite(j1).all() and all(np.isfinite(j).all() for j in js)):
            return varying
        h = 0.1 * (hi - lo)
        t = np.empty((n, d, d))  # t[i, a, b] = d J[i, a] / d w_b
        for b in range(d):
            wb = w1.copy()
            wb[b] += h[b]
            t[:, :, b] = (_jac_w(model, wb, n, su) - j1) / h[b]
    if not np.isfinite(t).all():
        return varying
    scale = max(float(np.abs(j1).max()), *(float(np.abs(j).max()) for j in js), 1e-300)
    err = max(float(np.abs(j - j1 - t @ (w - w1)).max()) for w, j in zip(checks, js, strict=True))
    asym = np.abs(t - t.transpose(0, 2, 1)).max()
    span = float(np.abs(hi - lo).max())
    if err > 1e-7 * scale or asym * span > 1e-7 * scale:
        return varying
    t = 0.5 * (t + t.transpose(0, 2, 1))
    t[np.abs(t) * span <= 1e-13 * scale] = 0.0
    if not t.any():
        return Curvature("zero", np.eye(d, dtype=bool))
    mask = np.any(t != 0, axis=0) | np.eye(d, dtype=bool)
    flat = t.reshape(n, d * d).T
    tensor: np.ndarray | sp.csr_matrix
    if np.count_nonzero(flat) < 0.1 * flat.size and flat.size > 20_000:
        tensor = sp.csr_matrix(flat)
    else:
        tensor = np.ascontiguousarray(flat)
    return Curvature("constant", mask, tensor)


def _convexify_project(w: np.ndarray) -> np.ndarray:
    """Symmetric blocks (k, d, d) with their negative eigenvalues set to 0."""
    lam, vec = np.linalg.eigh(w)
    if lam.min() >= 0.0:
        return w
    lam = np.maximum(lam, 0.0)
    return (vec * lam[:, None, :]) @ vec.transpose(0, 2, 1)


def _convexify_shift(w: np.ndarray) -> np.ndarray:
    """Symmetric blocks (k, d, d) made diagonally dominant by raising their diagonals."""
    diag = np.einsum("kii->ki", w)
    off = np.abs(w).sum(axis=2) - np.abs(diag)
    need = np.maximum(0.0, off - diag)
    if not need.any():
        return w
    out = w.copy()
    idx = np.arange(w.shape[1])
    out[:, idx, idx] += need
    return out


class _Linearisation(NamedTuple):
    """The QP's dynamics x_{l+1} = A_l x_l + B_l v_l + c_l at a run's stage points.

    Attributes
    ----------
    a : ndarray, shape (N, n, n)
        State Jacobians A_l (a[0] unused: x_0 is fixed).
    b : ndarray, shape (N, n, m)
        Input Jacobians in % per scaled rate unit (B_l s_u).
    c : ndarray, shape (N, n)
        Offsets (%), with A_0 x_0 folded into c[0].
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray


class _Trial(NamedTuple):
    """A candidate iterate along the QP step.

    Attributes
    ----------
    x : ndarray, shape (N+1, n)
        States (%), x[0] = x0: the rollout of ``u`` in single shooting, the step's
        interpolation in multiple shooting.
    u : ndarray, shape (N, m)
        Rates (veh/h), inside [r_min, r_max].
    f : ndarray, shape (N, n)
        The model's F(x_l, u_l) along them (x[1:] in single shooting).
    base : float
        Merit of (x, u) without the defect penalty.
    merit : float
        ``base`` plus ν Σ |defects| (equal to ``base`` in single shooting).
    """

    x: np.ndarray
    u: np.ndarray
    f: np.ndarray
    base: float
    merit: float


class _Plan(NamedTuple):
    """What a run offers as the solve's answer: rates ``u`` (N, m, veh/h), their rollout ``x``
    (N+1, n, %) and its merit (inf when not finite)."""

    u: np.ndarray
    x: np.ndarray
    merit: float


@dataclass(frozen=True, eq=False)
class _Step:
    """The QP's step from a run's iterate and what the QP model predicts of it.

    Attributes
    ----------
    v : ndarray, shape (N, m)
        The iterate's scaled rates u / s_u.
    dv : ndarray, shape (N, m)
        The step to the QP's rates (clipped into the rate box), in scaled rates.
    x_qp : ndarray, shape (N, n)
        The QP's linear prediction of the states x_1..x_N under v + dv (%).
    model_merit : float
        The QP model's merit at the full step.
    merit : float
        The iterate's merit (with the defect penalty as raised for this step).
    predicted : float
        Predicted decrease ``merit - model_merit``.
    size : float
        Largest rate change of the full step (veh/h).
    mu : ndarray or None
        The QP's soft-bound multipliers (exact Hessian or multiple shooting only).
    consistent : bool
        The iterate's states are dynamically consistent (single shooting, or every defect
        below ``tol_defect``).
    """

    v: np.ndarray
    dv: np.ndarray
    x_qp: np.ndarray
    model_merit: float
    merit: float
    predicted: float
    size: float
    mu: np.ndarray | None
    consistent: bool


class _Globalised(NamedTuple):
    """The globalisation's answer to a QP step.

    Attributes
    ----------
    trial : _Trial or None
        The point to move to; None when no acceptable point was found.
    alpha : float
        Its step length (1 for the trust region).
    full : bool
        It is the QP's own answer: the full step, not cut by the trust region.
    retry : bool
        The trust region shrank: solve the QP again at the same linearisation.
    """

    trial: _Trial | None
    alpha: float
    full: bool = False
    retry: bool = False


class _Run:
    """The state of one SQP run from one initial plan (advanced in slices, see ``solve``)."""

    def __init__(self, name: str, u: np.ndarray, x: np.ndarray, f: np.ndarray, ms: bool,
                 base: float, start: tuple[np.ndarray, np.ndarray | None] | None,
                 mu: np.ndarray | None) -> None:  # fmt: skip
        self.name = name
        self.u, self.x, self.f, self.ms = u, x, f, ms
        self.u_start = u
        self.base = self.merit = base
        #: |x_{l+1} − F(x_l, u_l)| (N, n, %): zero in single shooting (the states are F's)
        self.defect = np.abs(x[1:] - f)
        self.nu = 0.0
        self.start = start
        self.mu = mu
        self.last: tuple[np.ndarray, np.ndarray] | None = None
        #: the run's last QP solution (None before its first QP)
        self.sol: QPSolution | None = None
        self.lin: _Linearisation | None = None
        self.blocks: np.ndarray | None = None
        self.w_ref: np.ndarray | None = None
        self.p: np.ndarray | None = None
        self.prox = 0.0
        self.radius = np.inf
        self.iterations = self.qp_iterations = 0
        self.status, self.message = MPCStatus.MAX_ITER, "iteration cap reached"
        self.done = False
        self.final: _Plan | None = None

    @property
    def converged(self) -> bool:
        return self.done and self.status is MPCStatus.OPTIMAL

    def stop(self, status: MPCStatus, message: str) -> None:
        self.status, self.message, self.done = status, message, True

    def move_to(self, trial: _Trial, last: tuple[np.ndarray, np.ndarray] | None) -> None:
        """Make ``trial`` the iterate; ``last`` is the QP solution it came from."""
        self.x, self.u, self.f, self.base, self.merit = trial
        self.last = last


class SQPMPC:
    """SQP solver of the MPC problem on a nonlinear :class:`DynamicsModel`.

    Parameters
    ----------
    model : DynamicsModel
        The prediction model F (occupancy %, rates veh/h).
    config : MPCConfig, optional
        Problem and solver settings; the study's by default.
    jacobian_masks : (ndarray, ndarray), optional
        Boolean sparsity masks of A (n, n) and B (n, m); default: the model's
        ``jacobian_sparsity()`` if it has one, else :func:`probe_sparsity`.

    Raises
    ------
    ConfigError
        A weight or target vector does not match the model's sizes, or bad masks.
    """

    def __init__(
        self,
        model: DynamicsModel,
        config: MPCConfig | None = None,
        *,
        jacobian_masks: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        self.config = cfg = config if config is not None else MPCConfig()
        _check_model(model, cfg)
        self.model = model
        self.problem = pr = Problem.for_model(cfg, model)
        if jacobian_masks is None:
            sparsity = getattr(model, JACOBIAN_SPARSITY, None)
            if callable(sparsity):
                jacobian_masks = sparsity()
            else:
                jacobian_masks = probe_sparsity(model, cfg)
        d = pr.n + pr.m
        self.curvature: Curvature | None = None
        curvature_mask = None
        self._dense_blocks = d <= cfg.hessian_dense_max
        if cfg.hessian == "exact":
            curv = model_curvature(model, cfg, jacobian_masks)
            if curv.kind != "zero":
                self.curvature = curv
                curvature_mask = (np.ones((d, d), dtype=bool) if self._dense_blocks
                                  else curv.mask)  # fmt: skip
        self._qp = qp = make_qp(pr, *jacobian_masks, curvature_mask=curvature_mask)
        #: convexify the condensed QP's reduced Hessian instead of each stage block
        self._reduced = curvature_mask is not None and cfg.formulation == "condensed"
        if self._reduced and isinstance(qp, CondensedQP):
            qp.convexify = True
        rng = np.random.default_rng(cfg.start_seed)
        self._random_plans = [rng.uniform(cfg.r_min, cfg.r_max, (pr.horizon, pr.m))
                              for _ in range(cfg.random_starts)]  # fmt: skip
        self._prev_plan: np.ndarray | None = None
        self._qp_lin: _Linearisation | None = None

    @property
    def n(self) -> int:
        """Number of stations (states)."""
        return self.problem.n

    @property
    def m(self) -> int:
        """Number of meters (inputs)."""
        return self.problem.m

    def update_state_bounds(self) -> None:
        """Solve with the problem's soft state bounds as changed in place (``problem.x_lo``,
        ``problem.x_hi``), e.g. queue limits that depend on the ramps' demand."""
        self._qp.update_state_bounds()

    @property
    def wait_soft(self) -> np.ndarray | None:
        """Per stage and meter (N, m), whether the last QP's wait row was soft (no rate in its
        box met it); None without wait limits or before a QP."""
        soft = self._qp.wait_soft
        return None if soft is None else soft.copy()

    @property
    def last_qp_rates(self) -> np.ndarray | None:
        """Rates (veh/h, shape (N, m)) of the last QP solution the returned plan took a step
        from, as OSQP returned them: not clipped into [r_min, r_max], so checking them checks the
        QP's bounds (to OSQP's tolerance). None when the last solve took no QP step."""
        rates = self._qp.last_rates
        return None if rates is None else rates * self.config.rate_scale

    def reset(self) -> None:
        """Forget the previous plan (the next solve starts cold)."""
        self._prev_plan = None

    def warm_state(self) -> tuple[np.ndarray | None, tuple[np.ndarray, np.ndarray] | None]:
        """The warm start the next solve takes: the previous plan (N, m) and the last QP's
        primal-dual pair, or None for either. With :meth:`set_warm_state`, several solves of
        one step (the district MPC's iterations) each start where the step's first did."""
        last = self._qp.last
        plan = None if self._prev_plan is None else self._prev_plan.copy()
        return plan, None if last is None else (last[0].copy(), last[1].copy())

    def set_warm_state(
        self, state: tuple[np.ndarray | None, tuple[np.ndarray, np.ndarray] | None]
    ) -> None:
        """Restore a warm start :meth:`warm_state` returned."""
        plan, last = state
        self._prev_plan = None if plan is None else plan.copy()
        self._qp.last = None if last is None else (last[0].copy(), last[1].copy())

    # -- helpers ------------------------------------------------------------------------------
    def _linearise(self, x: np.ndarray, u: np.ndarray, f: np.ndarray) -> _Linearisation | None:
        """A_l, scaled B_l and offsets c_l at the stage points; None if a value is not finite.

        ``x`` (N+1, n) are the iterate's states (x[0] = x0), ``f`` (N, n) the model's F(x_l, u_l)
        (the rollout's x[1:] in single shooting).
        """
        pr = self.problem
        n, m, n_h, su = pr.n, pr.m, pr.horizon, self.config.rate_scale
        a_s = np.empty((n_h, n, n))
        b_s = np.empty((n_h, n, m))
        for stage in range(n_h):
            a, b = self.model.jacobians(x[stage], u[stage])
            a_s[stage] = a
            b_s[stage] = b
        c = f - (b_s @ u[:, :, None])[:, :, 0]
        c[1:] -= (a_s[1:] @ x[1:-1, :, None])[:, :, 0]
        if not np.isfinite(c).all():  # a non-finite A_l (l >= 1) or B_l propagates into c
            return None
        b_s *= su
        qp = self._qp
        if not (qp.mask_a.all() and qp.mask_b.all()):
            new_a = (a_s[1:] != 0).any(axis=0) & ~qp.mask_a
            new_b = (b_s != 0).any(axis=0) & ~qp.mask_b
            if new_a.any() or new_b.any():
                qp.set_masks(qp.mask_a | new_a, qp.mask_b | new_b)
        return _Linearisation(a_s, b_s, c)

    def _step_values(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """F(x_l, u_l) for l = 0..N-1, shape (N, n)."""
        predict = self.model.predict
        return np.array([predict(x[stage], u[stage]) for stage in range(self.problem.horizon)])

    def _multipliers(self, x: np.ndarray, a_s: np.ndarray, mu: np.ndarray) -> np.ndarray:
        """Adjoint estimate p[l] of the multiplier of x_{l+1} = F(x_l, u_l), shape (N, n)."""
        pr = self.problem
        grad = pr.state_gradient(x[1:]) + mu
        p = np.empty_like(grad)
        p[-1] = grad[-1]
        for stage in range(pr.horizon - 2, -1, -1):
            p[stage] = grad[stage] + a_s[stage + 1].T @ p[stage + 1]
        return p

    def _penalty_duals(self, x_states: np.ndarray) -> np.ndarray:
        """Soft-bound multiplier estimate from the penalty's gradient at violated states."""
        pr = self.problem
        up = np.maximum(x_states - pr.x_hi, 0.0)
        down = np.maximum(pr.x_lo - x_states, 0.0)
        mu = np.where(up > 0, pr.rho1 + 2 * pr.rho2 * up, 0.0)
        return mu - np.where(down > 0, pr.rho1 + 2 * pr.rho2 * down, 0.0)

    def _stage_curvature(self, x: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray | None:
        """Convexified curvature blocks K_l (N, d, d) at (x_l, u_l) weighted by the multipliers
        ``p`` (N, n); None if not finite."""
        pr, curv = self.problem, self.curvature
        assert curv is not None  # called only for the exact Hessian of a curved model
        n, n_h, su = pr.n, pr.horizon, self.config.rate_scale
        d = n + pr.m
        if curv.kind == "constant":
            blocks = np.asarray(curv.tensor @ p.T).T.reshape(n_h, d, d)
        else:
            blocks = np.empty((n_h, d, d))
            for stage in range(n_h):
                w = np.concatenate([x[stage], u[stage] / su])
                h = 1e-4 * (1.0 + np.abs(w))
                for b in range(d):
                    wp, wm = w.copy(), w.copy()
                    wp[b] += h[b]
                    wm[b] -= h[b]
                    diff = _jac_w(self.model, wp, n, su) - _jac_w(self.model, wm, n, su)
                    blocks[stage, :, b] = p[stage] @ diff / (2.0 * h[b])
            blocks = 0.5 * (blocks + blocks.transpose(0, 2, 1))
            blocks[:, ~curv.mask] = 0.0
        if not np.isfinite(blocks).all():
            return None
        blocks[0, :n, :] = 0.0
        blocks[0, :, :n] = 0.0
        qdiag = np.arange(n)
        blocks[1:, qdiag, qdiag] += 2.0 * pr.stage_q[:-1]
        if not self._reduced and self._dense_blocks:
            blocks = _convexify_project(blocks)
        elif not self._reduced:
            blocks = _convexify_shift(blocks)
        blocks[1:, qdiag, qdiag] -= 2.0 * pr.stage_q[:-1]
        return blocks

    def _primary_plan(
        self, x0: np.ndarray, u_prev: np.ndarray, warm: bool
    ) -> tuple[str, np.ndarray]:
        """The shifted previous plan (warm, if there is one), else u_prev held; with ramp queue
        states, each rate lowered to the flow its queue can serve (``served_plan``)."""
        pr = self.problem
        if warm and self._prev_plan is not None:
            prev = self._prev_plan
            name, plan = "shifted", np.vstack([prev[1:], prev[-1:]])
        else:
            name, plan = "held", np.tile(u_prev, (pr.horizon, 1))
        served_plan = getattr(self.model, "served_plan", None)
        if served_plan is not None:
            served = np.asarray(served_plan(x0, plan), dtype=float)
            if np.all(np.isfinite(served)):
                plan = np.minimum(plan, served)
        return name, pr.block_plan(pr.clip_rates(plan))

    def _alternative_plans(
        self, u_prev: np.ndarray, tried: list[np.ndarray]
    ) -> list[tuple[str, np.ndarray]]:
        """The multi-start's alternative plans, without those already ``tried``."""
        pr, cfg = self.problem, self.config
        constant = {"r_min": cfg.r_min, "r_max": cfg.r_max, "mid": 0.5 * (cfg.r_min + cfg.r_max)}
        plans = [
            (
                name,
                np.tile(u_prev, (pr.horizon, 1))
                if name == "held"
                else np.full((pr.horizon, pr.m), constant[name]),
            )
            for name in cfg.starts
        ]
        plans += [(f"random{k}", pr.block_plan(plan)) for k, plan in enumerate(self._random_plans)]
        out: list[tuple[str, np.ndarray]] = []
        for name, plan in plans:
            if not any(np.array_equal(plan, other) for other in tried):
                out.append((name, plan))
                tried.append(plan)
        return out

    def _initial_states(
        self, x0: np.ndarray, u: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, bool] | None:
        """Initial states (N+1, n), F along them (N, n) and whether to use multiple shooting,
        for the plan ``u``; None if not finite.

        Multiple shooting starts from the rollout with each state clipped into its physical
        range (occupancy [0, 100] %, queues >= 0) before it is propagated (the rollout itself
        wherever it stays physical); single shooting from the plain rollout; ``"auto"`` takes
        multiple shooting only when the clipping changed something.
        """
        pr = self.problem
        x = np.empty((pr.horizon + 1, pr.n))
        x[0] = x0
        f = np.empty((pr.horizon, pr.n))
        mode = self.config.shooting
        predict = self.model.predict
        with np.errstate(all="ignore"):
            for stage in range(pr.horizon):
                f[stage] = predict(x[stage], u[stage])
                x[stage + 1] = (
                    f[stage] if mode == "single" else np.clip(f[stage], pr.box_lo, pr.box_hi)
                )
        if not np.isfinite(f).all():
            return None
        ms = mode == "multiple" or (mode == "auto" and bool(np.any(x[1:] != f)))
        if not ms and mode == "auto":
            x[1:] = f
        return x, f, ms

    def _new_run(
        self,
        name: str,
        x0: np.ndarray,
        u_prev: np.ndarray,
        u: np.ndarray,
        start: tuple[np.ndarray, np.ndarray | None] | None,
        mu: np.ndarray | None,
    ) -> _Run | None:
        """A run from the plan ``u``; None when the model's prediction of it is not finite."""
        init = self._initial_states(x0, u)
        if init is None:
            return None
        x, f, ms = init
        base = self.problem.merit(x[1:], u, u_prev)
        if not np.isfinite(base):
            return None
        run = _Run(name, u, x, f, ms, base, start, mu)
        run.radius = self.config.trust_radius / self.config.rate_scale
        return run

    def _result(
        self,
        *,
        x: np.ndarray,
        u: np.ndarray,
        u_prev: np.ndarray,
        status: MPCStatus,
        iterations: int,
        qp_iterations: int,
        qp_setups: int,
        t0: float,
        message: str,
        qp: QPSolution | None = None,
    ) -> MPCResult:
        costs = self.problem.costs(x, u, u_prev)
        if np.all(np.isfinite(u)):
            self._prev_plan = u.copy()
        return MPCResult(
            rates=u[0],
            u_plan=u,
            x_pred=x,
            objective=costs.objective,
            merit=costs.merit,
            max_violation=costs.max_violation,
            status=status,
            iterations=iterations,
            qp_iterations=qp_iterations,
            qp_setups=qp_setups,
            solve_time=time.perf_counter() - t0,
            message=message,
            config=self.config,
            qp=qp,
        )

    # -- solve --------------------------------------------------------------------------------
    def solve(self, x0: object, u_prev: object, *, warm: bool = True) -> MPCResult:
        """Solve the MPC problem from a measured state.

        Parameters
        ----------
        x0 : array_like, shape (n,)
            Measured occupancy (%), finite, in [0, 100] (it may violate [x_min, x_max]).
        u_prev : array_like, shape (m,)
            Last applied rates (veh/h), in [r_min, r_max].
        warm : bool
            Start from the previous solve's plan shifted by one step (if there is one).

        Returns
        -------
        MPCResult
            Always a plan; see :class:`MPCStatus` for how it was obtained (the winning run's
            status when several starts ran). ``iterations`` and ``qp_iterations`` add up over
            all runs; with several starts ``message`` names the start that won.

        Raises
        ------
        MeasurementError
            ``x0`` has the wrong shape, a non-finite, negative or > 100 % value.
        RateOutOfRangeError
            ``u_prev`` has the wrong shape or a value outside [r_min, r_max].
        """
        t0 = time.perf_counter()
        cfg, pr = self.config, self.problem
        x0 = pr.check_x0(x0)
        u_prev = check_u_prev(u_prev, pr.m, cfg.r_min, cfg.r_max)
        qp = self._qp
        setups0 = qp.setups
        multistart = bool(cfg.starts or cfg.random_starts)
        qp.set_u_prev(u_prev / cfg.rate_scale)
        # the primary run (falling back from a non-finite shifted plan to u_prev held)
        name, u = self._primary_plan(x0, u_prev, warm)
        start = qp.shifted_start() if name == "shifted" else None
        mu = qp.bound_duals(start[1]) if start is not None else None
        primary = self._new_run(name, x0, u_prev, u, start, mu)
        tried = [u]
        if primary is None and name == "shifted":
            name, u = self._primary_plan(x0, u_prev, False)
            primary = self._new_run(name, x0, u_prev, u, None, None)
            tried.append(u)
        if primary is None:
            u = np.tile(u_prev, (pr.horizon, 1))
            return self._result(
                x=rollout(self.model, x0, u), u=u, status=MPCStatus.SOLVER_ERROR, iterations=0,
                qp_iterations=0, qp_setups=0, t0=t0, u_prev=u_prev,
                message="the model's prediction of the initial plan is not finite",
            )  # fmt: skip
        runs = [primary]
        budget = min(cfg.starts_after, cfg.max_iter) if multistart else cfg.max_iter
        self._advance(primary, x0, u_prev, budget)
        if multistart and not primary.converged:
            # multi-start: screen the alternatives, continue the most promising runs
            for name, u in self._alternative_plans(u_prev, tried):
                run = self._new_run(name, x0, u_prev, u, None, None)
                if run is not None:
                    self._advance(run, x0, u_prev, min(cfg.screen_iter, cfg.max_iter))
                    runs.append(run)
            ranked = sorted(
                runs, key=lambda r: (not r.status.ok, self._finish(r, x0, u_prev).merit)
            )
            for run in ranked[: cfg.screen_keep]:
                if not run.done:
                    run.final = None
                    self._advance(run, x0, u_prev, cfg.max_iter)
            for run in ranked[cfg.screen_keep :]:
                if not run.done:
                    run.stop(MPCStatus.MAX_ITER,
                             f"screened out after {run.iterations} iterations")  # fmt: skip
        usable = [r for r in runs if r.status.ok]
        # no usable run: the primary's fallback plan (the shifted previous one or u_prev held)
        best = min(usable, key=lambda r: self._finish(r, x0, u_prev).merit) if usable else primary
        plan = self._finish(best, x0, u_prev)
        qp.last = best.last
        message = best.message
        if len(runs) > 1:
            message += f" (start {best.name!r}, best of {len(runs)})"
        return self._result(
            x=plan.x, u=plan.u, u_prev=u_prev, status=best.status,
            iterations=sum(r.iterations for r in runs),
            qp_iterations=sum(r.qp_iterations for r in runs), qp_setups=qp.setups - setups0,
            t0=t0, message=message, qp=best.sol,
        )  # fmt: skip

    def _finish(self, run: _Run, x0: np.ndarray, u_prev: np.ndarray) -> _Plan:
        """The run's plan, its rollout and merit (cached). A multiple-shooting run that has not
        converged keeps its initial plan when that one's prediction is better."""
        if run.final is not None:
            return run.final
        pr = self.problem
        u, x, merit = run.u, run.x, run.merit
        if run.ms:
            x = rollout(self.model, x0, u)
            merit = pr.merit(x[1:], u, u_prev)
            if not run.converged or not np.isfinite(merit):
                x_s = rollout(self.model, x0, run.u_start)
                merit_s = pr.merit(x_s[1:], run.u_start, u_prev)
                if merit_s < merit or not np.isfinite(merit):
                    u, x, merit = run.u_start, x_s, merit_s
        if not np.isfinite(merit):
            merit = np.inf
        run.final = _Plan(u, x, merit)
        return run.final

    def _advance(self, run: _Run, x0: np.ndarray, u_prev: np.ndarray, budget: int) -> None:
        """Iterate ``run`` until it stops or has done ``budget`` SQP iterations in total.

        The iterate is (x, u) with x[0] = x0. Single shooting keeps x the rollout of u (no
        defects); multiple shooting lets the states move on their own and adds the defects
        x_{l+1} − F(x_l, u_l) to the merit with an exact ℓ1 penalty ν (raised as needed so
        that the QP step is a descent direction). The first QP warm starts from the run's own
        start (or its last QP solution); later ones from OSQP's last iterate.
        """
        cfg = self.config
        start = run.start if run.start is not None else run.last
        if start is None:
            start = (self._qp.primal(run.x[1:], run.u / cfg.rate_scale), None)
        run.start = None
        while not run.done and run.iterations < budget:
            self._iterate(run, x0, u_prev, start)
            start = None
        if not run.done and run.iterations >= cfg.max_iter:
            run.stop(MPCStatus.MAX_ITER, "iteration cap reached")
        if run.ms and "multiple shooting" not in run.message:
            run.message += " (multiple shooting)"

    def _iterate(
        self,
        run: _Run,
        x0: np.ndarray,
        u_prev: np.ndarray,
        start: tuple[np.ndarray, np.ndarray | None] | None,
    ) -> None:
        """One SQP iteration (one QP) of ``run``: it moves the iterate, keeps it for another QP
        (a smaller trust region, a proximal term) or stops the run."""
        lin = run.lin if run.lin is not None else self._linearise_run(run)
        if lin is None:
            return
        sol = self._solve_qp(run, lin, start)
        if sol is None:
            return
        step = self._step(run, sol, u_prev)
        if self._converged_before_step(run, step, x0, u_prev):
            return
        if self.config.globalisation == "trust_region":
            found = self._trust_region(run, step, x0, u_prev)
        else:
            found = self._line_search(run, step, x0, u_prev)
        if found.retry:
            return  # the same linearisation, a smaller trust region
        if found.trial is None:
            self._no_acceptable_step(run, step)
            return
        full = found.full and run.prox == 0.0  # the QP's own answer, no proximal term
        self._accept(run, found.trial, step.mu)
        self._stop_after_step(run, step, found.alpha, full)

    def _linearise_run(self, run: _Run) -> _Linearisation | None:
        """Linearise the model at the run's iterate, with the dynamics' multiplier estimates
        (exact Hessian or multiple shooting) and the curvature blocks (exact Hessian); None,
        and the run stopped, when a value is not finite."""
        x, u = run.x, run.u
        lin = run.lin = self._linearise(x, u, run.f)
        if lin is None:
            run.stop(MPCStatus.SOLVER_ERROR, "the model's Jacobian is not finite")
            return None
        curv = self.curvature
        if curv is not None or run.ms:
            if run.mu is None:
                run.mu = self._penalty_duals(x[1:])
            run.p = self._multipliers(x, lin.a, run.mu)
            if curv is not None:
                run.blocks = self._stage_curvature(x, u, run.p)
                if run.blocks is None:
                    run.stop(MPCStatus.SOLVER_ERROR, "the model's curvature is not finite")
                    return None
                run.w_ref = np.hstack([x[:-1], u / self.config.rate_scale])
        return lin

    def _solve_qp(
        self,
        run: _Run,
        lin: _Linearisation,
        start: tuple[np.ndarray, np.ndarray | None] | None,
    ) -> QPSolution | None:
        """Load the linearisation, the trust region's rate box and the curvature (plus the
        proximal term) into the QP and solve it, warm started from ``start`` (or, when OSQP
        must be set up afresh, from the iterate). None, and the run stopped, when OSQP gave no
        usable solution."""
        qp, su = self._qp, self.config.rate_scale
        qp.set_dynamics(*lin, matrices_changed=lin is not self._qp_lin)
        self._qp_lin = lin
        if self.config.globalisation == "trust_region":
            v_k = run.u / su
            qp.set_rate_box(v_k - run.radius, v_k + run.radius)
        if self.curvature is not None:
            k = run.blocks
            assert k is not None  # set with the linearisation whenever there is curvature
            if run.prox > 0:
                k = k.copy()
                idx = np.arange(self.problem.n, self.problem.n + self.problem.m)
                k[:, idx, idx] += 2.0 * run.prox
            qp.set_curvature(k, run.w_ref)
        if start is None and qp.needs_setup:
            start = (qp.primal(run.x[1:], run.u / su), None)
        sol = run.sol = qp.solve(warm=start)
        run.iterations += 1
        run.qp_iterations += sol.iterations
        if not sol.usable:
            run.stop(qp_status(sol), f"QP {run.iterations}: OSQP status {sol.status!r}")
            return None
        return sol

    def _step(self, run: _Run, sol: QPSolution, u_prev: np.ndarray) -> _Step:
        """The QP's step and its predicted decrease. In multiple shooting this raises the
        defect penalty ν above the multipliers and far enough that the step is a descent
        direction, and re-prices the iterate's merit with it."""
        cfg, pr, qp = self.config, self.problem, self._qp
        su = cfg.rate_scale
        v = run.u / su
        v_new = np.clip(sol.v, pr.v_lo, pr.v_hi)
        # multiple shooting: the linear prediction of the rates actually taken (OSQP's may
        # leave the box by its tolerance, which would show up as a defect)
        x_qp = qp.propagate(v_new) if run.ms else sol.x
        dv = v_new - v
        model_merit = pr.merit(x_qp, v_new * su, u_prev)
        if self.curvature is not None:
            model_merit += qp.curvature_value(x_qp, v_new)
        merit = run.merit
        if run.ms:
            assert run.p is not None  # multiple shooting linearises with the multipliers
            total = float(run.defect.sum())
            if total > 0:  # exact penalty above the multipliers, and a descent direction
                run.nu = max(run.nu, 1.1 * float(np.abs(run.p).max()),
                             2.0 * (model_merit - run.base) / total)  # fmt: skip
            merit = run.merit = run.base + run.nu * total
        return _Step(
            v=v,
            dv=dv,
            x_qp=x_qp,
            model_merit=model_merit,
            merit=merit,
            predicted=merit - model_merit,
            size=float(np.abs(dv).max()) * su,
            mu=qp.bound_duals() if (self.curvature is not None or run.ms) else None,
            consistent=self._consistent(run),
        )

    def _consistent(self, run: _Run) -> bool:
        """Whether the run's states are its dynamics' (single shooting, or every defect below
        ``tol_defect``)."""
        return not run.ms or float(run.defect.max()) <= self.config.tol_defect

    def _converged_before_step(
        self, run: _Run, step: _Step, x0: np.ndarray, u_prev: np.ndarray
    ) -> bool:
        """The convergence test on the QP's answer: with consistent states, a predicted
        decrease below ``tol_decrease · (1 + |φ|)`` or a step below ``tol_step``. Then the run
        takes the full step if it is no worse and stops ``OPTIMAL``; returns whether it did."""
        cfg = self.config
        if not (
            step.consistent
            and (
                step.predicted <= cfg.tol_decrease * (1.0 + abs(step.merit))
                or step.size <= cfg.tol_step
            )
        ):
            return False
        trial = self._trial(run, step, 1.0, x0, u_prev)
        if trial is not None and trial.merit <= step.merit:
            run.move_to(trial, self._qp.last)
        run.mu = step.mu
        run.stop(MPCStatus.OPTIMAL, "converged")
        return True

    def _trust_region(
        self, run: _Run, step: _Step, x0: np.ndarray, u_prev: np.ndarray
    ) -> _Globalised:
        """The trust region's ratio test on the full step: accept it when the merit falls by at
        least ``_TR_ACCEPT`` of the predicted decrease, and adapt the radius to how well the
        two agree. A rejected step shrinks the radius and asks for another QP (``retry``)
        until the radius is below ``tol_step``: then no step is found."""
        cfg, pr = self.config, self.problem
        su = cfg.rate_scale
        radius_used = run.radius
        trial = self._trial(run, step, 1.0, x0, u_prev)
        ratio = -np.inf if trial is None else (step.merit - trial.merit) / step.predicted
        if ratio < _TR_ACCEPT:
            run.radius = _TR_SHRINK * min(run.radius, step.size / su)
            if run.radius * su > cfg.tol_step:
                return _Globalised(None, 1.0, retry=True)
            trial = None
        elif ratio > _TR_GOOD and step.size / su >= 0.8 * run.radius:
            run.radius = min(_TR_GROW * run.radius, pr.v_hi - pr.v_lo)
        elif ratio < _TR_POOR:
            run.radius = 0.5 * min(run.radius, step.size / su)
        return _Globalised(trial, 1.0, full=step.size / su < 0.99 * radius_used)

    def _line_search(
        self, run: _Run, step: _Step, x0: np.ndarray, u_prev: np.ndarray
    ) -> _Globalised:
        """Backtrack from the full step down to ``min_step``: the first step length whose
        merit meets the Armijo condition (``"line_search"``), or whose prediction is finite
        (``"none"``: full steps wherever the model allows)."""
        cfg = self.config
        armijo = cfg.globalisation == "line_search"
        alpha = 1.0
        while alpha >= cfg.min_step:
            trial = self._trial(run, step, alpha, x0, u_prev)
            if trial is not None and (
                not armijo or trial.merit <= step.merit - cfg.armijo * alpha * step.predicted
            ):
                return _Globalised(trial, alpha, full=alpha == 1.0)
            alpha *= cfg.backtrack
        return _Globalised(None, alpha)

    def _no_acceptable_step(self, run: _Run, step: _Step) -> None:
        """No point along the step was accepted: converged when the predicted decrease is
        within the QP's own accuracy; else, with the exact Hessian and a line search, another
        QP with a larger proximal term (up to ``_PROX_TRIES``); else the run stalls."""
        cfg = self.config
        trust = cfg.globalisation == "trust_region"
        noise = 10.0 * max(cfg.osqp_eps_abs, cfg.osqp_eps_rel)
        if step.consistent and step.predicted <= noise * (1.0 + abs(step.merit)):
            run.stop(MPCStatus.OPTIMAL, "converged to the QP's accuracy")
            return
        if (
            self.curvature is not None
            and not trust
            and run.prox < _PROX_START * _PROX_GROWTH ** (_PROX_TRIES - 1)
        ):
            run.prox = _PROX_START if run.prox == 0 else run.prox * _PROX_GROWTH
            return  # same linearisation, a shorter (proximal) step
        what = "the trust region collapsed" if trust else "line search found no decrease"
        run.stop(MPCStatus.STALLED, f"{what} (predicted {step.predicted:.3g})")

    def _accept(self, run: _Run, trial: _Trial, mu: np.ndarray | None) -> None:
        """Move the run to ``trial``, with the QP's multipliers ``mu``; the next iteration
        linearises there without a proximal term."""
        run.move_to(trial, self._qp.last)
        run.mu = mu
        run.lin = None
        run.prox = 0.0
        if run.ms:
            run.defect = np.abs(run.x[1:] - run.f)

    def _stop_after_step(self, run: _Run, step: _Step, alpha: float, full: bool) -> None:
        """The stopping tests after an accepted step, with consistent states: the step taken
        was below ``tol_step``, or it was the QP's ``full`` step and the new merit is what the
        QP model predicted (to ``tol_model``)."""
        cfg = self.config
        if not self._consistent(run):
            return
        if alpha * step.size <= cfg.tol_step:
            run.stop(MPCStatus.OPTIMAL, "converged (step size)")
        elif full and abs(run.merit - step.model_merit) <= cfg.tol_model * (1.0 + abs(run.merit)):
            run.stop(MPCStatus.OPTIMAL, "converged (model agrees with the step)")

    def _trial(
        self, run: _Run, step: _Step, alpha: float, x0: np.ndarray, u_prev: np.ndarray
    ) -> _Trial | None:
        """The point at step length ``alpha`` along ``step`` from the run's iterate; None if the
        model's prediction of it is not finite."""
        pr = self.problem
        u_try = pr.clip_rates((step.v + alpha * step.dv) * self.config.rate_scale)
        if run.ms:
            x_try = run.x.copy()
            x_try[1:] += alpha * (step.x_qp - run.x[1:])
            with np.errstate(all="ignore"):
                f_try = self._step_values(x_try, u_try)
            if not np.isfinite(f_try).all():
                return None
            base = pr.merit(x_try[1:], u_try, u_prev)
            merit = base + run.nu * float(np.abs(x_try[1:] - f_try).sum())
        else:
            x_try = rollout(self.model, x0, u_try)
            f_try = x_try[1:]
            base = merit = pr.merit(x_try[1:], u_try, u_prev)
        if not np.isfinite(merit):
            return None
        return _Trial(x_try, u_try, f_try, base, merit)


def _check_model(model: DynamicsModel, config: MPCConfig) -> None:
    """Reject objects that do not behave like a :class:`DynamicsModel` (one probe evaluation)."""
    for name in ("station_ids", "meter_ids", "predict", "jacobians"):
        if not hasattr(model, name):
            raise ConfigError(f"model lacks {name!r}: not a DynamicsModel")
    n, m = len(model.station_ids), len(model.meter_ids)
    pr = Problem.build(config, n, m)
    x = 0.5 * (pr.probe_lo + pr.probe_hi)
    u = np.full(m, 0.5 * (config.r_min + config.r_max))
    shapes = {
        "predict": np.shape(model.predict(x, u)),
        "jacobians A": np.shape(model.jacobians(x, u)[0]),
        "jacobians B": np.shape(model.jacobians(x, u)[1]),
    }
    expected = {"predict": (n,), "jacobians A": (n, n), "jacobians B": (n, m)}
    for key, shape in shapes.items():
        if shape != expected[key]:
            raise ConfigError(f"model {key} has shape {shape}, expected {expected[key]}")
