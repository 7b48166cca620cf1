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
  solves the QP of the problem with those linear dynamics (:mod:`coordinator.mpc.qp`). OSQP is
  set up once per Jacobian sparsity; later QPs update values and warm start from the previous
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

import numpy as np
import scipy.sparse as sp

from common.errors import ConfigError
from coordinator.model import DynamicsModel
from coordinator.mpc.config import MPCConfig, MPCResult, MPCStatus
from coordinator.mpc.problem import Problem, check_u_prev, rollout
from coordinator.mpc.qp import make_qp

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


class _Run:
    """The state of one SQP run from one initial plan (advanced in slices, see ``solve``)."""

    def __init__(self, name: str, u: np.ndarray, x: np.ndarray, f: np.ndarray, ms: bool,
                 base: float, start: tuple[np.ndarray, np.ndarray | None] | None,
                 mu: np.ndarray | None) -> None:  # fmt: skip
        self.name = name
        self.u, self.x, self.f, self.ms = u, x, f, ms
        self.u_start = u
        self.base = self.merit = base
        self.defect = np.abs(x[1:] - f) if ms else None
        self.nu = 0.0
        self.start = start
        self.mu = mu
        self.last: tuple[np.ndarray, np.ndarray] | None = None
        self.lin: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.blocks: np.ndarray | None = None
        self.w_ref: np.ndarray | None = None
        self.p: np.ndarray | None = None
        self.prox = 0.0
        self.radius = np.inf
        self.iterations = self.qp_iterations = 0
        self.status, self.message = MPCStatus.MAX_ITER, "iteration cap reached"
        self.done = False
        self.final: tuple[np.ndarray, np.ndarray, float] | None = None

    @property
    def converged(self) -> bool:
        return self.done and self.status is MPCStatus.OPTIMAL

    def stop(self, status: MPCStatus, message: str) -> None:
        self.status, self.message, self.done = status, message, True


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
        self._qp = make_qp(pr, *jacobian_masks, curvature_mask=curvature_mask)
        #: convexify the condensed QP's reduced Hessian instead of each stage block
        self._reduced = curvature_mask is not None and cfg.formulation == "condensed"
        if self._reduced:
            self._qp.convexify = True
        rng = np.random.default_rng(cfg.start_seed)
        self._random_plans = [rng.uniform(cfg.r_min, cfg.r_max, (pr.horizon, pr.m))
                              for _ in range(cfg.random_starts)]  # fmt: skip
        self._prev_plan: np.ndarray | None = None
        self._qp_lin: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def n(self) -> int:
        """Number of stations (states)."""
        return self.problem.n

    @property
    def m(self) -> int:
        """Number of meters (inputs)."""
        return self.problem.m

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

    # -- helpers ------------------------------------------------------------------------------
    def _linearise(
        self, x: np.ndarray, u: np.ndarray, f: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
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
        return a_s, b_s, c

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

    def _primary_plan(self, u_prev: np.ndarray, warm: bool) -> tuple[str, np.ndarray]:
        """The shifted previous plan (warm, if there is one), else u_prev held."""
        pr = self.problem
        if warm and self._prev_plan is not None:
            prev = self._prev_plan
            return "shifted", pr.block_plan(pr.clip_rates(np.vstack([prev[1:], prev[-1:]])))
        return "held", np.tile(u_prev, (pr.horizon, 1))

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
        name, u = self._primary_plan(u_prev, warm)
        start = qp.shifted_start() if name == "shifted" else None
        mu = qp.bound_duals(start[1]) if start is not None else None
        primary = self._new_run(name, x0, u_prev, u, start, mu)
        tried = [u]
        if primary is None and name == "shifted":
            name, u = self._primary_plan(u_prev, False)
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
            ranked = sorted(runs, key=lambda r: (not r.status.ok, self._finish(r, x0, u_prev)[2]))
            for run in ranked[: cfg.screen_keep]:
                if not run.done:
                    run.final = None
                    self._advance(run, x0, u_prev, cfg.max_iter)
            for run in ranked[cfg.screen_keep :]:
                if not run.done:
                    run.stop(MPCStatus.MAX_ITER,
                             f"screened out after {run.iterations} iterations")  # fmt: skip
        elif not primary.done:
            self._advance(primary, x0, u_prev, cfg.max_iter)
        usable = [r for r in runs if r.status.ok]
        # no usable run: the primary's fallback plan (the shifted previous one or u_prev held)
        best = min(usable, key=lambda r: self._finish(r, x0, u_prev)[2]) if usable else primary
        u, x, _ = self._finish(best, x0, u_prev)
        qp.last = best.last
        message = best.message
        if len(runs) > 1:
            message += f" (start {best.name!r}, best of {len(runs)})"
        return self._result(
            x=x, u=u, u_prev=u_prev, status=best.status,
            iterations=sum(r.iterations for r in runs),
            qp_iterations=sum(r.qp_iterations for r in runs), qp_setups=qp.setups - setups0,
            t0=t0, message=message,
        )  # fmt: skip

    def _finish(
        self, run: _Run, x0: np.ndarray, u_prev: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float]:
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
        run.final = (u, x, merit)
        return run.final

    def _advance(self, run: _Run, x0: np.ndarray, u_prev: np.ndarray, budget: int) -> None:
        """Iterate ``run`` until it stops or has done ``budget`` SQP iterations in total.

        The iterate is (x, u) with x[0] = x0. Single shooting keeps x the rollout of u (no
        defects); multiple shooting lets the states move on their own and adds the defects
        x_{l+1} − F(x_l, u_l) to the merit with an exact ℓ1 penalty ν (raised as needed so
        that the QP step is a descent direction).
        """
        cfg, pr, qp = self.config, self.problem, self._qp
        su = cfg.rate_scale
        ms = run.ms
        line_search = cfg.globalisation == "line_search"
        trust = cfg.globalisation == "trust_region"
        curvature = self.curvature is not None
        n, d = pr.n, pr.n + pr.m
        noise = 10.0 * max(cfg.osqp_eps_abs, cfg.osqp_eps_rel)
        start = run.start if run.start is not None else run.last
        if start is None:
            start = (qp.primal(run.x[1:], run.u / su), None)
        run.start = None
        while not run.done and run.iterations < budget:
            x, u = run.x, run.u
            if run.lin is None:
                run.lin = self._linearise(x, u, run.f)
                if run.lin is None:
                    run.stop(MPCStatus.SOLVER_ERROR, "the model's Jacobian is not finite")
                    break
                if curvature or ms:
                    if run.mu is None:
                        run.mu = self._penalty_duals(x[1:])
                    run.p = self._multipliers(x, run.lin[0], run.mu)
                if curvature:
                    run.blocks = self._stage_curvature(x, u, run.p)
                    if run.blocks is None:
                        run.stop(MPCStatus.SOLVER_ERROR, "the model's curvature is not finite")
                        break
                    run.w_ref = np.hstack([x[:-1], u / su])
            qp.set_dynamics(*run.lin, matrices_changed=run.lin is not self._qp_lin)
            self._qp_lin = run.lin
            if trust:
                v_k = u / su
                qp.set_rate_box(v_k - run.radius, v_k + run.radius)
            if curvature:
                k = run.blocks
                if run.prox > 0:
                    k = k.copy()
                    idx = np.arange(n, d)
                    k[:, idx, idx] += 2.0 * run.prox
                qp.set_curvature(k, run.w_ref)
            if start is None and qp.needs_setup:
                start = (qp.primal(x[1:], u / su), None)
            sol = qp.solve(warm=start)
            start = None
            run.iterations += 1
            run.qp_iterations += sol.iterations
            if not sol.usable:
                run.stop(MPCStatus.INFEASIBLE if sol.infeasible else MPCStatus.SOLVER_ERROR,
                         f"QP {run.iterations}: OSQP status {sol.status!r}")  # fmt: skip
                break
            v = u / su
            v_new = np.clip(sol.v, pr.v_lo, pr.v_hi)
            # multiple shooting: the linear prediction of the rates actually taken (OSQP's may
            # leave the box by its tolerance, which would show up as a defect)
            x_qp = qp.propagate(v_new) if ms else sol.x
            step = v_new - v
            model_merit = pr.merit(x_qp, v_new * su, u_prev)
            if curvature:
                model_merit += qp.curvature_value(x_qp, v_new)
            merit = run.merit
            if ms:
                total = float(run.defect.sum())
                if total > 0:  # exact penalty above the multipliers, and a descent direction
                    run.nu = max(run.nu, 1.1 * float(np.abs(run.p).max()),
                                 2.0 * (model_merit - run.base) / total)  # fmt: skip
                merit = run.merit = run.base + run.nu * total
            predicted = merit - model_merit
            step_size = float(np.abs(step).max()) * su
            mu_qp = qp.bound_duals() if (curvature or ms) else None
            consistent = not ms or float(run.defect.max()) <= cfg.tol_defect
            if consistent and (
                predicted <= cfg.tol_decrease * (1.0 + abs(merit)) or step_size <= cfg.tol_step
            ):
                trial = self._trial(x0, x, u, x_qp, v, step, 1.0, u_prev, run.nu, ms)
                if trial is not None and trial[4] <= merit:
                    run.x, run.u, run.f, run.base, run.merit = trial
                    run.last = qp.last
                run.mu = mu_qp
                run.stop(MPCStatus.OPTIMAL, "converged")
                break
            alpha, trial = 1.0, None
            if trust:
                radius_used = run.radius
                trial = self._trial(x0, x, u, x_qp, v, step, 1.0, u_prev, run.nu, ms)
                ratio = -np.inf if trial is None else (merit - trial[4]) / predicted
                if ratio < _TR_ACCEPT:
                    run.radius = _TR_SHRINK * min(run.radius, step_size / su)
                    if run.radius * su > cfg.tol_step:
                        continue  # same linearisation, a smaller trust region
                    trial = None
                elif ratio > _TR_GOOD and step_size / su >= 0.8 * run.radius:
                    run.radius = min(_TR_GROW * run.radius, pr.v_hi - pr.v_lo)
                elif ratio < _TR_POOR:
                    run.radius = 0.5 * min(run.radius, step_size / su)
            else:
                while alpha >= cfg.min_step:
                    trial = self._trial(x0, x, u, x_qp, v, step, alpha, u_prev, run.nu, ms)
                    if trial is not None and (
                        not line_search or trial[4] <= merit - cfg.armijo * alpha * predicted
                    ):
                        break
                    trial = None
                    alpha *= cfg.backtrack
            if trial is None:
                if consistent and predicted <= noise * (1.0 + abs(merit)):
                    run.stop(MPCStatus.OPTIMAL, "converged to the QP's accuracy")
                    break
                if (
                    curvature
                    and not trust
                    and run.prox < _PROX_START * _PROX_GROWTH ** (_PROX_TRIES - 1)
                ):
                    run.prox = _PROX_START if run.prox == 0 else run.prox * _PROX_GROWTH
                    continue  # same linearisation, a shorter (proximal) step
                what = "the trust region collapsed" if trust else "line search found no decrease"
                run.stop(MPCStatus.STALLED, f"{what} (predicted {predicted:.3g})")
                break
            run.x, run.u, run.f, run.base, run.merit = trial
            run.last = qp.last
            run.mu = mu_qp
            run.lin = None
            # a full step that the trust region did not cut: the QP's own answer
            full = (
                alpha == 1.0
                and run.prox == 0.0
                and (not trust or step_size / su < 0.99 * radius_used)
            )
            run.prox = 0.0
            if ms:
                run.defect = np.abs(run.x[1:] - run.f)
                consistent = float(run.defect.max()) <= cfg.tol_defect
            if consistent and alpha * step_size <= cfg.tol_step:
                run.stop(MPCStatus.OPTIMAL, "converged (step size)")
                break
            if (
                consistent
                and full
                and abs(run.merit - model_merit) <= cfg.tol_model * (1.0 + abs(run.merit))
            ):
                run.stop(MPCStatus.OPTIMAL, "converged (model agrees with the step)")
                break
        if not run.done and run.iterations >= cfg.max_iter:
            run.stop(MPCStatus.MAX_ITER, "iteration cap reached")
        if run.ms and "multiple shooting" not in run.message:
            run.message += " (multiple shooting)"

    def _trial(
        self,
        x0: np.ndarray,
        x: np.ndarray,
        u: np.ndarray,
        x_qp: np.ndarray,
        v: np.ndarray,
        step: np.ndarray,
        alpha: float,
        u_prev: np.ndarray,
        nu: float,
        ms: bool,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float] | None:
        """The trial point at step length ``alpha``: (x, u, F along it, base merit, merit), or
        None if the model's prediction is not finite."""
        pr = self.problem
        u_try = pr.clip_rates((v + alpha * step) * self.config.rate_scale)
        if ms:
            x_try = x.copy()
            x_try[1:] += alpha * (x_qp - x[1:])
            with np.errstate(all="ignore"):
                f_try = self._step_values(x_try, u_try)
            if not np.isfinite(f_try).all():
                return None
            base = pr.merit(x_try[1:], u_try, u_prev)
            merit = base + nu * float(np.abs(x_try[1:] - f_try).sum())
        else:
            x_try = rollout(self.model, x0, u_try)
            f_try = x_try[1:]
            base = merit = pr.merit(x_try[1:], u_try, u_prev)
        if not np.isfinite(merit):
            return None
        return x_try, u_try, f_try, base, merit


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
