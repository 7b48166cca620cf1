"""Configuration, status and result types of the MPC solvers.

The problem (the study's MPC, softened state bounds)::

    min  Σ_{l=1}^{N-1} (x_l − ô)' Q (x_l − ô) + (x_N − ô)' P (x_N − ô) + Σ_{l=0}^{N-1} Δu_l' R Δu_l
         + ε Σ_l ‖Δu_l / s_u‖²                                   (regularisation, see below)
         + Σ_{l=1}^{N} (ρ₁ 1's_l + ρ₂ ‖s_l‖²)                     (slack penalty)
    s.t. x_{l+1} = F(x_l, u_l),  x_0 = measured state,
         x_min − s_l ≤ x_l ≤ x_max + s_l,  s_l ≥ 0,   l = 1..N
         r_min ≤ u_l ≤ r_max,                           l = 0..N-1

with Δu_l = u_l − u_{l−1} and u_{−1} the last applied rates. Occupancies x are in %, rates u in
veh/h; Q, P in 1/%² · %² (dimensionless weights on %²), R in %² per (veh/h)² (so R = 1 would weigh a
1 veh/h change like a 1 % deviation: the study used R = 0). Internally rates are solved in units of
``rate_scale`` veh/h (default 100, so rates and occupancies are of the same order); ε
(``du_regularisation``) weighs the squared rate change in those units. It makes the QPs strictly
convex when R = 0 and, at the default 1e-5, costs at most ~3e-3 per meter and step even for a full
200 → 1800 veh/h swing: negligible against the tracking cost.

Ramp-aware options (all off in the study's formulation, :func:`study`; see
:mod:`rampnet.coordinator.presets` for the ``rampnet`` preset):

* ``ramp_queues``: the state becomes [occupancies (n), ramp queues w (m, veh)] with
  w_{l+1} = w_l + T (d − q_l), T = ``interval_s``, the ramp demand d estimated from the counts
  (:mod:`rampnet.coordinator.mpc.planning`), q_l the served flow (the rate, capped by what the queue
  holds, ``queue_cap``); queue soft bounds 0 <= w <= ``queue_limits`` (storage, veh) with their
  own exact penalty ``queue_penalty`` per vehicle and stage.
* ``wait_limits_s``: each queue servable within its meter's wait limit W at the planned rate,
  w_{l+1} <= (W / 3600) u_l, hard where the horizon can meet it, else priced at ``wait_penalty``.
* ``queue_weight``: a linear cost per queued vehicle and stage (a ramp-delay term).
* ``tts_weight``: the economic objective: predicted total time spent, T/3600 · (Σ_i κ_i x_i +
  Σ_j w_j) veh·h per stage, κ = ``vehicles_per_pct`` (veh per % of station occupancy, from the
  station's segment length and lanes); ``throughput_weight``: minus the stations' flows from a
  per-station fundamental diagram (a parabola with capacity ``fd_capacity_veh_h`` at
  ``fd_critical_pct``, fitted from the data), veh per stage.
* ``x_max`` per station: a soft occupancy ceiling (e.g. each station's critical occupancy).
* ``offset_free``: the model's last one-step prediction error is added to every prediction (a
  constant disturbance estimate, filtered by ``offset_filter``), so model bias cannot push plans
  to the bounds.
* ``move_blocks``: the rates are held constant over blocks of stages (lengths summing to N).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from rampnet.common.errors import ConfigError
from rampnet.coordinator.model import DynamicsModel
from rampnet.coordinator.mpc.solution import QPSolution, SolverError

__all__ = [
    "DEFAULT_PRESET",
    "PRESETS",
    "START_NAMES",
    "MPCConfig",
    "MPCResult",
    "MPCStatus",
    "PresetName",
    "SolverError",
    "Weight",
    "study",
]

#: The MPC presets' names (built in :mod:`rampnet.coordinator.presets`).
PresetName = Literal["study", "rampnet"]
PRESETS: tuple[str, ...] = ("study", "rampnet")
#: The preset of ``sindyc-mpc`` and ``dmd-mpc`` when none is named.
DEFAULT_PRESET: PresetName = "rampnet"

#: Names of the SQP's alternative initial plans (``MPCConfig.starts``).
START_NAMES = frozenset({"held", "r_min", "r_max", "mid"})

Weight = float | Sequence[float] | np.ndarray
"""A diagonal weight or a per-element value: a scalar, or a vector of the state / input size."""


def _as_weight(name: str, value: Weight, *, positive: bool = False) -> float | tuple[float, ...]:
    """Normalise a scalar-or-vector setting to ``float`` or a tuple of floats, validating it."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim > 1 or arr.size == 0:
        raise ConfigError(
            f"{name} must be a scalar or a non-empty 1-D vector, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be finite, got {value!r}")
    if positive and np.any(arr <= 0):
        raise ConfigError(f"{name} must be > 0, got {value!r}")
    if not positive and np.any(arr < 0):
        raise ConfigError(f"{name} must be >= 0, got {value!r}")
    return float(arr) if arr.ndim == 0 else tuple(float(a) for a in arr)


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ConfigError(f"{name} must be a finite number > 0, got {value!r}")


def _check_int(name: str, value: int, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")


@dataclass(frozen=True)
class MPCConfig:
    """Settings of the MPC problem and of its solvers (validated on construction).

    Parameters
    ----------
    horizon : int
        Prediction horizon N (control steps), >= 1.
    q_weight, p_weight : float or array_like, shape (n,)
        Diagonals of Q (stages 1..N-1) and of the terminal P (stage N), dimensionless (cost per %²).
    r_weight : float or array_like, shape (m,)
        Diagonal of R, cost per (veh/h)² of rate change.
    target : float or array_like, shape (n,)
        Desired occupancy ô (%), one value or one per station.
    x_min : float
        Soft lower occupancy bound (%).
    x_max : float or array_like, shape (n,)
        Soft upper occupancy bound (%), one value or one per station.
    r_min, r_max : float
        Hard rate bounds (veh/h).
    slack_penalty : float
        ρ₁, linear (exact ℓ1) penalty per % of state-bound violation per stage. Must exceed the
        bound's multiplier for the soft bound to be exact; the default is far above the tracking
        cost's gradient (2 · 80 % per stage).
    slack_penalty_quadratic : float
        ρ₂, quadratic penalty per %² of violation (keeps the slack part strictly convex).
    du_regularisation : float
        ε, weight of ‖Δu / rate_scale‖² added to the objective (see the module docstring).
    rate_scale : float
        veh/h per internal rate unit.
    queue_scale : float
        veh per internal queue unit (default 50, a ramp's storage in tens of vehicles): inside
        the QP only, each ramp queue state (and its slack) is in units of this many vehicles, so
        that queues of tens to thousands of vehicles sit beside occupancies in % (conditioning:
        the QP's optimum is the same, and the plans, predictions and costs the MPC reports stay
        in veh; OSQP's tolerances apply in the internal units). 1: the QP in vehicles, ~5x the
        ADMM iterations on ``glendale`` (BENCHMARKS.md, "Solve time: conditioning the QP").
        Used with ``ramp_queues`` only.
    formulation : {"sparse", "condensed"}
        QP layout: stacked states, rates and slacks with banded dynamics rows ("sparse"), or rates
        and slacks only with the states eliminated through the linearised dynamics ("condensed").
    shooting : {"auto", "multiple", "single"}
        SQP iterate: rates and states, the dynamics' defects in the merit with an exact penalty
        ("multiple", as the IPOPT reference's NLP), or rates only with the states their rollout
        ("single": every iterate a consistent plan, but an unstable model's rollout can blow up).
        "auto": multiple shooting for a start whose rollout leaves [0, 100] %, else single.
        Either way the returned plan's states are its rollout.
    tol_defect : float
        Multiple shooting converges only once every defect |x_{l+1} − F(x_l, u_l)| is below this
        (%).
    hessian : {"gauss_newton", "exact"}
        The SQP's QP Hessian: the objective's own only ("gauss_newton"), or plus the model's
        curvature weighted by the dynamics' multipliers ("exact", the Lagrangian's Hessian,
        convexified). Both are the same for an affine model; on the nonconvex recorded SINDYc
        model Gauss-Newton reached IPOPT's objective far more often (see
        :mod:`rampnet.coordinator.mpc.sqp`).
    hessian_dense_max : int
        Stage blocks (n + m variables) up to this size are convexified by clipping their negative
        eigenvalues (dense blocks); larger ones by a diagonal shift that keeps their sparsity.
    starts : tuple of str
        Named alternative initial plans of the multi-start (besides the primary one: the
        shifted previous plan, else u_prev held): ``"held"`` (u_prev held), ``"r_min"``,
        ``"r_max"``, ``"mid"`` (constant plans).
    random_starts : int
        Further alternative plans drawn uniformly in [r_min, r_max] (once, from ``start_seed``).
    start_seed : int
        Seed of the random plans.
    starts_after : int
        The alternatives run only when the primary run has not converged within this many SQP
        iterations (a well-behaved problem converges in one to three and pays nothing).
    screen_iter : int
        Each alternative first runs this many iterations; then the ``screen_keep`` runs with the
        best merits (primary included) continue to ``max_iter`` and the best plan wins.
    screen_keep : int
        Runs continued after the screening (>= 1).
    max_iter : int
        SQP iteration cap (QPs per control step and run).
    tol_step : float
        Converged when the accepted step's largest rate change is below this (veh/h).
    tol_decrease : float
        Converged when the QP model predicts a merit decrease below ``tol_decrease · (1 + |φ|)``.
    tol_model : float
        Converged after a full step when the merit of the new plan and the QP model's value for it
        differ by less than ``tol_model · (1 + |φ|)``: the linearisation is then accurate over
        the whole step, and the remaining suboptimality is of the order of that mismatch (this
        saves the confirming QP; a linear model always stops after one QP). Measured against
        IPOPT on glendale-sized models the default leaves < 1e-4 relative suboptimality.
    globalisation : {"line_search", "trust_region", "none"}
        A backtracking line search on the exact-penalty merit function along the QP step, a box
        trust region on the rate step (each QP's rates within ± the radius of the iterate's; a
        step is accepted when the merit falls by at least a tenth of the QP's prediction, the
        radius adapts to how well the two agree; measured worse on nonconvex models), or full
        steps.
    trust_radius : float
        Initial trust-region radius (veh/h) of every run; the default spans the rate range,
        so a well-behaved problem's first QP is not restricted.
    armijo : float
        Sufficient-decrease fraction of the predicted decrease, in (0, 1).
    backtrack : float
        Step shrink factor of the line search, in (0, 1).
    min_step : float
        Smallest step length tried before the line search gives up, in (0, 1]. A give-up whose
        predicted decrease is below the QP's own accuracy (10 · max(osqp_eps_abs, osqp_eps_rel)
        · (1 + |φ|)) counts as convergence; otherwise the status is ``STALLED``.
    osqp_eps_abs, osqp_eps_rel : float
        OSQP absolute / relative tolerances.
    osqp_polish : bool
        OSQP solution polishing (sharpens the active set).
    osqp_max_iter : int
        OSQP ADMM iteration cap per QP.
    osqp_adaptive_rho : bool
        OSQP's step-size adaptation (keep it on: a fixed ρ needs ~10x the ADMM iterations here).
    osqp_adaptive_rho_interval : int
        ADMM iterations between OSQP's ρ updates, >= 1 (OSQP 1.x's default, 50; counted in
        iterations, so the iterates do not depend on the machine's speed).
    osqp_rho : float
        OSQP's initial ADMM step size ρ.
    osqp_check_termination : int
        OSQP checks its termination criteria every this many ADMM iterations (0: never). Warm
        started QPs often finish in a few iterations, so checking often pays.
    osqp_scaling : int
        OSQP's Ruiz equilibration passes (0: none). OSQP redoes them on every matrix update,
        which is a third of the update's cost on glendale-sized problems.
    qp_solver : str
        ``"osqp"``: the QPs on OSQP directly (set up once, updated and warm started: the fast path).
        Any other installed qpsolvers backend (e.g. ``"clarabel"``, ``"piqp"``, ``"proxqp"``) solves
        each QP afresh through qpsolvers' ``Problem`` API, for cross-checks
        (:mod:`rampnet.coordinator.mpc.qp_cross`); the ``osqp_*`` settings do not apply.
    preset : str
        Name of the preset these settings came from (informational: ``"study"``, ``"rampnet"``
        or ``"custom"``).
    ramp_queues : bool
        Ramp queue states in the prediction (see the module docstring). The model the MPC gets
        must then be augmented (:class:`rampnet.coordinator.mpc.augment.RampQueueModel`).
    interval_s : float
        Control interval T (s) of the queue dynamics and the TTS cost.
    queue_limits : float or array_like, shape (m,), or None
        Soft upper bound of each ramp's queue w (veh): its storage. None: no upper bound.
    queue_penalty : float
        Exact penalty per vehicle and stage of queue-bound violation (also keeps w >= 0).
    queue_limits_where : {"reachable", "servable", "always"}
        Where the storage bounds apply: ``"always"``; only at ramps whose estimated demand d the
        meter can serve (d < r_max; ``"servable"``): a ramp whose demand exceeds r_max cannot
        hold its queue whatever the rate, and an exact penalty would only force it to r_max; or
        (``"reachable"``) at servable ramps whose queue w r_max could bring back within storage
        over the horizon, w - limit <= N T (r_max - d): a queue already past that (a ramp the
        merge cannot serve, thousands of vehicles waiting) has its bound dropped for the same
        reason.
    queue_cap : bool
        Served flow = min(rate, demand + w/T) (smoothly) in the prediction; else the rate, the
        cap only through the bound w >= 0. The linear MPC always uses the latter.
    wait_limits_s : float or array_like, shape (m,), or None
        Each meter's wait limit W (s): the queue at the end of every stage must be servable
        within W at that stage's rate, w_{l+1} <= (W / 3600) u_l (the rate r_w = w · 3600 / W of
        the queue override and HERO, :func:`rampnet.agents.queue_override.wait_limit_rate`).
        A mixed state-input row per stage and meter with a slack priced at ``wait_penalty``:
        hard (its slack fixed at 0) where the QP's linear dynamics meet it with every rate at the
        top of its box, soft where they cannot (a queue no rate clears in time), so the QP stays
        feasible. None: no wait rows. Needs ``ramp_queues`` and the sparse layout.
    wait_limits_where : {"reachable", "always"}
        Which meters have wait rows: all (``"always"``), or (``"reachable"``) those whose queue
        r_max brings within the limit by the end of the horizon, w_N <= (W / 3600) r_max with
        every rate at r_max (set by the planner each step from the queues and demand, as the
        storage bounds are): a queue no rate clears in time even then (hundreds of vehicles
        waiting to enter, as on ``glendale``) would only force its meter to r_max.
    wait_penalty : float
        Exact penalty per vehicle and stage by which a queue exceeds its wait limit's
        (w_{l+1} − (W / 3600) u_l): the soft rows' price and the merit's term for every row.
    queue_weight : float
        Linear cost per queued vehicle and stage.
    tts_weight : float
        Weight of the predicted total time spent (per veh·h).
    vehicles_per_pct : float or array_like, shape (n,)
        κ: vehicles on each station's segment per % of occupancy (veh/%).
    throughput_weight : float
        Weight of minus the stations' flows per stage (per vehicle).
    fd_capacity_veh_h, fd_critical_pct : float or array_like, shape (n,)
        Each station's fundamental diagram for the throughput term: capacity (veh/h) at the
        critical occupancy (%).
    offset_free : bool
        Correct every prediction by the last one-step prediction error of the occupancies.
    offset_filter : float
        In (0, 1]: the disturbance estimate follows the last error with this weight (1: the last
        error itself).
    move_blocks : tuple of int
        Lengths of the blocks of stages over which each rate is held (summing to the horizon);
        empty: every stage free.
    """

    horizon: int = 4
    q_weight: Weight = 1.0
    p_weight: Weight = 1.0
    r_weight: Weight = 0.0
    target: Weight = 15.0
    x_min: float = 0.0
    x_max: float = 80.0
    r_min: float = 200.0
    r_max: float = 1800.0
    slack_penalty: float = 1.0e3
    slack_penalty_quadratic: float = 1.0
    du_regularisation: float = 1.0e-5
    rate_scale: float = 100.0
    queue_scale: float = 50.0
    formulation: Literal["sparse", "condensed"] = "sparse"
    shooting: Literal["auto", "multiple", "single"] = "auto"
    tol_defect: float = 1.0e-4
    hessian: Literal["exact", "gauss_newton"] = "gauss_newton"
    hessian_dense_max: int = 64
    starts: tuple[str, ...] = ("r_min", "mid", "r_max")
    random_starts: int = 4
    start_seed: int = 0
    starts_after: int = 5
    screen_iter: int = 5
    screen_keep: int = 3
    max_iter: int = 50
    tol_step: float = 0.5
    tol_decrease: float = 1.0e-7
    tol_model: float = 1.0e-3
    globalisation: Literal["line_search", "trust_region", "none"] = "line_search"
    trust_radius: float = 1600.0
    armijo: float = 1.0e-4
    backtrack: float = 0.5
    min_step: float = 1.0e-3
    osqp_eps_abs: float = 1.0e-5
    osqp_eps_rel: float = 1.0e-5
    osqp_polish: bool = False
    osqp_max_iter: int = 4000
    osqp_adaptive_rho: bool = True
    osqp_adaptive_rho_interval: int = 50
    osqp_rho: float = 0.1
    osqp_check_termination: int = 5
    osqp_scaling: int = 10
    qp_solver: str = "osqp"
    preset: str = "study"
    ramp_queues: bool = False
    interval_s: float = 120.0
    queue_limits: Weight | None = None
    queue_penalty: float = 1.0e3
    queue_limits_where: Literal["reachable", "servable", "always"] = "servable"
    queue_cap: bool = True
    wait_limits_s: Weight | None = None
    wait_limits_where: Literal["reachable", "always"] = "reachable"
    wait_penalty: float = 1.0e3
    queue_weight: float = 0.0
    tts_weight: float = 0.0
    vehicles_per_pct: Weight = 0.0
    throughput_weight: float = 0.0
    fd_capacity_veh_h: Weight = 0.0
    fd_critical_pct: Weight = 15.0
    offset_free: bool = False
    offset_filter: float = 1.0
    move_blocks: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        _check_int("horizon", self.horizon, 1)
        for name in ("q_weight", "p_weight", "r_weight"):
            object.__setattr__(self, name, _as_weight(name, getattr(self, name)))
        object.__setattr__(self, "target", _as_weight("target", self.target))
        for name in ("x_min", "r_min", "r_max"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise ConfigError(f"{name} must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        object.__setattr__(self, "x_max", _as_weight("x_max", self.x_max))
        if not 0.0 <= self.x_min < float(np.min(self.x_max)):
            raise ConfigError(
                f"need 0 <= x_min < x_max, got x_min={self.x_min}, x_max={self.x_max}"
            )
        if not 0.0 < self.r_min < self.r_max:
            raise ConfigError(f"need 0 < r_min < r_max, got r_min={self.r_min}, r_max={self.r_max}")
        _check_positive("slack_penalty", self.slack_penalty)
        rho2 = self.slack_penalty_quadratic
        if not (isinstance(rho2, int | float) and math.isfinite(rho2) and rho2 >= 0):
            raise ConfigError(f"slack_penalty_quadratic must be finite and >= 0, got {rho2!r}")
        if not (math.isfinite(self.du_regularisation) and self.du_regularisation >= 0):
            raise ConfigError(
                f"du_regularisation must be finite and >= 0, got {self.du_regularisation}"
            )
        r = np.atleast_1d(np.asarray(self.r_weight, dtype=float))
        if self.du_regularisation == 0 and np.any(r == 0):
            raise ConfigError(
                "du_regularisation = 0 with a zero entry in r_weight leaves the QP only "
                "positive semidefinite; use du_regularisation > 0 (default 1e-5)"
            )
        _check_positive("rate_scale", self.rate_scale)
        _check_positive("queue_scale", self.queue_scale)
        if self.formulation not in ("sparse", "condensed"):
            raise ConfigError(
                f"formulation must be 'sparse' or 'condensed', got {self.formulation!r}"
            )
        if self.shooting not in ("auto", "multiple", "single"):
            raise ConfigError(
                f"shooting must be 'auto', 'multiple' or 'single', got {self.shooting!r}"
            )
        _check_positive("tol_defect", self.tol_defect)
        if self.hessian not in ("exact", "gauss_newton"):
            raise ConfigError(f"hessian must be 'exact' or 'gauss_newton', got {self.hessian!r}")
        _check_int("hessian_dense_max", self.hessian_dense_max, 0)
        starts = self.starts
        if isinstance(starts, str) or not all(isinstance(v, str) for v in starts):
            raise ConfigError(f"starts must be a sequence of names, got {starts!r}")
        object.__setattr__(self, "starts", tuple(starts))
        bad = [v for v in self.starts if v not in START_NAMES]
        if bad:
            raise ConfigError(f"unknown start(s) {bad}; choose from {sorted(START_NAMES)}")
        _check_int("random_starts", self.random_starts, 0)
        _check_int("start_seed", self.start_seed, 0)
        _check_int("starts_after", self.starts_after, 1)
        _check_int("screen_iter", self.screen_iter, 1)
        _check_int("screen_keep", self.screen_keep, 1)
        _check_int("max_iter", self.max_iter, 1)
        _check_positive("tol_step", self.tol_step)
        _check_positive("tol_decrease", self.tol_decrease)
        _check_positive("tol_model", self.tol_model)
        if self.globalisation not in ("trust_region", "line_search", "none"):
            raise ConfigError(
                "globalisation must be 'trust_region', 'line_search' or 'none', got "
                f"{self.globalisation!r}"
            )
        _check_positive("trust_radius", self.trust_radius)
        for name in ("armijo", "backtrack"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0.0 < value < 1.0):
                raise ConfigError(f"{name} must be in (0, 1), got {value!r}")
        if not (isinstance(self.min_step, int | float) and 0.0 < self.min_step <= 1.0):
            raise ConfigError(f"min_step must be in (0, 1], got {self.min_step!r}")
        _check_positive("osqp_eps_abs", self.osqp_eps_abs)
        _check_positive("osqp_eps_rel", self.osqp_eps_rel)
        _check_int("osqp_max_iter", self.osqp_max_iter, 1)
        _check_positive("osqp_rho", self.osqp_rho)
        _check_int("osqp_check_termination", self.osqp_check_termination, 0)
        _check_int("osqp_adaptive_rho_interval", self.osqp_adaptive_rho_interval, 1)
        _check_int("osqp_scaling", self.osqp_scaling, 0)
        if self.qp_solver != "osqp":
            from rampnet.coordinator.mpc.qp_cross import check_backend

            check_backend(self.qp_solver)
        if not isinstance(self.osqp_polish, bool):
            raise ConfigError(f"osqp_polish must be a bool, got {self.osqp_polish!r}")
        if not isinstance(self.osqp_adaptive_rho, bool):
            raise ConfigError(f"osqp_adaptive_rho must be a bool, got {self.osqp_adaptive_rho!r}")
        if not isinstance(self.preset, str) or not self.preset:
            raise ConfigError(f"preset must be a non-empty name, got {self.preset!r}")
        for name in ("ramp_queues", "queue_cap", "offset_free"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name} must be a bool, got {getattr(self, name)!r}")
        _check_positive("interval_s", self.interval_s)
        if self.queue_limits is not None:
            object.__setattr__(
                self, "queue_limits", _as_weight("queue_limits", self.queue_limits, positive=True)
            )
        _check_positive("queue_penalty", self.queue_penalty)
        if self.wait_limits_s is not None:
            object.__setattr__(
                self, "wait_limits_s", _as_weight("wait_limits_s", self.wait_limits_s,
                                                  positive=True)
            )  # fmt: skip
            if not self.ramp_queues:
                raise ConfigError("wait_limits_s (the wait rows) needs ramp_queues = True")
            if self.formulation != "sparse":
                raise ConfigError("wait_limits_s needs formulation = 'sparse' (the condensed "
                                  "layout has no wait rows)")  # fmt: skip
        _check_positive("wait_penalty", self.wait_penalty)
        if self.wait_limits_where not in ("reachable", "always"):
            raise ConfigError(
                f"wait_limits_where must be 'reachable' or 'always', got {self.wait_limits_where!r}"
            )
        if self.queue_limits_where not in ("reachable", "servable", "always"):
            raise ConfigError(
                "queue_limits_where must be 'reachable', 'servable' or 'always', got "
                f"{self.queue_limits_where!r}"
            )
        for name in ("queue_weight", "tts_weight", "throughput_weight"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"{name} must be a finite number >= 0, got {value!r}")
        object.__setattr__(
            self, "vehicles_per_pct", _as_weight("vehicles_per_pct", self.vehicles_per_pct)
        )
        object.__setattr__(
            self, "fd_capacity_veh_h", _as_weight("fd_capacity_veh_h", self.fd_capacity_veh_h)
        )
        object.__setattr__(
            self,
            "fd_critical_pct",
            _as_weight("fd_critical_pct", self.fd_critical_pct, positive=True),
        )
        if not (isinstance(self.offset_filter, int | float) and 0.0 < self.offset_filter <= 1.0):
            raise ConfigError(f"offset_filter must be in (0, 1], got {self.offset_filter!r}")
        blocks = self.move_blocks
        if isinstance(blocks, str) or not all(
            isinstance(b, int | np.integer) and not isinstance(b, bool) and b >= 1 for b in blocks
        ):
            raise ConfigError(f"move_blocks must be positive integers, got {blocks!r}")
        object.__setattr__(self, "move_blocks", tuple(int(b) for b in blocks))
        if self.move_blocks and sum(self.move_blocks) != self.horizon:
            raise ConfigError(
                f"move_blocks {self.move_blocks} must sum to the horizon {self.horizon}"
            )
        if not self.ramp_queues and (self.queue_limits is not None or self.queue_weight > 0):
            raise ConfigError("queue_limits and queue_weight need ramp_queues = True")
        if self.tts_weight > 0 and not self.ramp_queues:
            raise ConfigError("tts_weight (the TTS objective) needs ramp_queues = True")

    @property
    def economic(self) -> bool:
        """True when the objective has a TTS or throughput term."""
        return self.tts_weight > 0 or self.throughput_weight > 0

    def osqp_settings(self) -> dict[str, object]:
        """OSQP 1.x setup settings derived from this configuration."""
        return {
            "eps_abs": self.osqp_eps_abs,
            "eps_rel": self.osqp_eps_rel,
            "polishing": self.osqp_polish,
            "max_iter": self.osqp_max_iter,
            "adaptive_rho": self.osqp_adaptive_rho,
            "adaptive_rho_interval": self.osqp_adaptive_rho_interval,
            "rho": self.osqp_rho,
            "check_termination": self.osqp_check_termination,
            "scaling": self.osqp_scaling,
            "warm_starting": True,
            "verbose": False,
        }


def study(**changes: object) -> MPCConfig:
    """The study's formulation (the paper cited in README), with ``changes`` applied.

    Q = P = I, R = 0, N = 4, uniform target 15 %, 0 <= x <= 80 % soft, no ramp states.
    """
    return MPCConfig(**{"preset": "study", **changes})  # type: ignore[arg-type]


class MPCStatus(enum.Enum):
    """How a solve ended. Every status comes with a usable plan (see :class:`MPCResult`)."""

    OPTIMAL = "optimal"
    """Converged: step or predicted decrease below tolerance (or the one QP of a linear MPC)."""
    MAX_ITER = "max_iter"
    """Iteration cap reached; the plan is the last accepted iterate (feasible in the rates)."""
    STALLED = "stalled"
    """The line search found no sufficient decrease; the plan is the last accepted iterate."""
    INFEASIBLE = "infeasible"
    """A QP was reported infeasible (not expected with soft state bounds); fallback plan."""
    SOLVER_ERROR = "solver_error"
    """The QP solver failed or the model returned non-finite values; fallback plan."""

    @property
    def ok(self) -> bool:
        """True when the plan is an optimiser's answer (optimal, or usable but not converged)."""
        return self in (MPCStatus.OPTIMAL, MPCStatus.MAX_ITER, MPCStatus.STALLED)


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class MPCResult:
    """The outcome of one MPC solve.

    Attributes
    ----------
    rates : ndarray, shape (m,)
        First move to apply (veh/h), inside [r_min, r_max].
    u_plan : ndarray, shape (N, m)
        Planned rates u_0..u_{N-1} (veh/h), inside [r_min, r_max].
    x_pred : ndarray, shape (N+1, n)
        The model's prediction under ``u_plan`` (%), x_pred[0] = x0. Non-finite only when the
        model itself returned non-finite values (status ``SOLVER_ERROR``).
    objective : float
        The study's objective J of the plan on the nonlinear prediction (%²).
    merit : float
        What was minimised: J + rate regularisation + slack penalty of the plan.
    max_violation : float
        Largest state-bound violation of ``x_pred[1:]`` (%), 0 when every bound holds.
    status : MPCStatus
        How the solve ended.
    iterations : int
        SQP iterations (QPs solved in the loop; 1 for a linear MPC).
    qp_iterations : int
        Total OSQP ADMM iterations.
    qp_setups : int
        OSQP setups (factorisation structures built) during this solve: 0 once set up.
    solve_time : float
        Wall time of the solve (s).
    message : str
        Human-readable detail (e.g. the QP solver's status on failure).
    config : MPCConfig or None
        The settings of the solve: the rate bounds and the tolerance :meth:`check` measures
        against (None for a result built by hand: the bounds are then not checked).
    qp : QPSolution or None
        The last QP solution of the run the plan came from, with its residuals (None when no QP
        was solved: the IPOPT reference, or a model that failed before the first QP).

    The result checks itself, as qpsolvers' ``Solution`` does: :meth:`primal_residual` (the
    plan's hard constraints), :meth:`dual_residual` (the last QP's), :meth:`is_optimal` and
    :meth:`check`, which raises :class:`SolverError` naming what is not optimal.
    """

    rates: np.ndarray
    u_plan: np.ndarray
    x_pred: np.ndarray
    objective: float
    merit: float
    max_violation: float
    status: MPCStatus
    iterations: int
    qp_iterations: int
    qp_setups: int
    solve_time: float
    message: str = ""
    config: MPCConfig | None = None
    qp: QPSolution | None = None

    def __post_init__(self) -> None:
        for name in ("rates", "u_plan", "x_pred"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))

    @property
    def ok(self) -> bool:
        """Shorthand for ``status.ok``."""
        return self.status.ok

    def _violations(self, model: DynamicsModel | None) -> list[tuple[float, bool, str]]:
        """Each hard constraint's largest violation, whether it is in rates (veh/h; else in
        states, %) and where it is (see :meth:`primal_residual`)."""
        u, x = self.u_plan, self.x_pred
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(x))):
            return [(math.inf, False, "the plan or its prediction is not finite")]
        out: list[tuple[float, bool, str]] = []
        if u.size:
            first = np.abs(self.rates - u[0])
            j = int(np.argmax(first))
            where = f"rates[{j}] = {float(self.rates[j])!r} veh/h is not u_plan[0]"
            out.append((float(first[j]), True, where))
        cfg = self.config
        if cfg is not None and u.size:
            over = np.maximum(u - cfg.r_max, cfg.r_min - u)
            at = np.unravel_index(int(np.argmax(over)), u.shape)
            where = f"u_plan[{at[0]}, {at[1]}] = {float(u[at])!r} veh/h against {cfg.r_min:g}"
            out.append((max(0.0, float(over[at])), True, f"{where}..{cfg.r_max:g} veh/h"))
            blocks = np.repeat(np.arange(len(cfg.move_blocks)), cfg.move_blocks)
            tied = np.flatnonzero(blocks[1:] == blocks[:-1]) + 1  # stages tied to the previous
            if tied.size:
                step = np.abs(u[tied] - u[tied - 1])
                at = np.unravel_index(int(np.argmax(step)), step.shape)
                where = f"u_plan[{int(tied[at[0]])}, {at[1]}] leaves its move block"
                out.append((float(step[at]), True, where))
        if model is not None and u.shape[0]:
            with np.errstate(all="ignore"):
                pred = [np.asarray(model.predict(x[k], u[k]), dtype=float) for k in range(len(u))]
                defect = np.abs(x[1:] - np.array(pred))
            if not np.all(np.isfinite(defect)):
                return [*out, (math.inf, False, "the model's prediction of the plan is not finite")]
            at = np.unravel_index(int(np.argmax(defect)), defect.shape)
            where = f"x_pred[{at[0] + 1}, {at[1]}] is off the model's prediction"
            out.append((float(defect[at]), False, where))
        return out

    def primal_residual(self, model: DynamicsModel | None = None) -> float:
        """Largest violation of the plan's hard constraints, each in its own unit.

        The terms: ``rates`` against ``u_plan[0]`` (veh/h); ``u_plan`` outside [r_min, r_max]
        and rates that leave their move block (veh/h, needs :attr:`config`; the QP ties blocked
        rates only to its tolerance); and with ``model`` the dynamics,
        max |x_pred[l+1] − F(x_pred[l], u_plan[l])| (%). The soft state bounds are not
        constraints (their violation is :attr:`max_violation`).

        Parameters
        ----------
        model : DynamicsModel, optional
            The model the MPC predicted with (with ramp queues or offset-free correction: the
            augmented model it was given).

        Returns
        -------
        float
            0 for a consistent plan; inf when the plan, its prediction or the model's
            prediction of it is not finite.
        """
        return max((value for value, _, _ in self._violations(model)), default=0.0)

    def dual_residual(self) -> float:
        """The last QP's dual residual ‖Pz + q + A'y‖_∞ (QP units, see :class:`QPSolution`);
        NaN when the result carries no QP solution (its optimality then rests on the status)."""
        return math.nan if self.qp is None else self.qp.dual_residual()

    def _failure(
        self, rate_tol: float | None, state_tol: float | None, model: DynamicsModel | None
    ) -> str | None:
        """What keeps the solve from being optimal (None when nothing does)."""
        if self.status is not MPCStatus.OPTIMAL:
            detail = f": {self.message}" if self.message else ""
            return f"MPC solve ended {self.status.value!r}, not optimal{detail}"
        cfg = self.config
        tol_rate = (
            float(rate_tol)
            if rate_tol is not None
            else (cfg.tol_step if cfg is not None else MPCConfig.tol_step)
        )
        tol_state = (
            float(state_tol)
            if state_tol is not None
            else (cfg.tol_defect if cfg is not None else MPCConfig.tol_defect)
        )
        for value, in_rates, where in self._violations(model):
            tol, unit = (tol_rate, "veh/h") if in_rates else (tol_state, "%")
            if not value <= tol:
                return (
                    f"MPC plan's primal residual {value:.6g} exceeds its tolerance {tol:.6g} "
                    f"{unit}: {where}"
                )
        if self.qp is not None:
            try:
                self.qp.check()
            except SolverError as exc:
                return f"MPC solve's last QP is not optimal: {exc}"
        return None

    def is_optimal(
        self,
        rate_tol: float | None = None,
        state_tol: float | None = None,
        *,
        model: DynamicsModel | None = None,
    ) -> bool:
        """Whether the status is ``OPTIMAL``, every hard constraint of the plan holds to its
        tolerance (see :meth:`primal_residual`) and the last QP, when there is one, is optimal
        to its own tolerances (:meth:`QPSolution.is_optimal`).

        Parameters
        ----------
        rate_tol : float, optional
            Tolerance of the rate terms (veh/h); default ``config.tol_step`` (the SQP's
            resolution in rates; 0.5 veh/h by default).
        state_tol : float, optional
            Tolerance of the dynamics term (%); default ``config.tol_defect`` (1e-4 %).
        model : DynamicsModel, optional
            Also check the prediction against this model (see :meth:`primal_residual`).
        """
        return self._failure(rate_tol, state_tol, model) is None

    def check(
        self,
        rate_tol: float | None = None,
        state_tol: float | None = None,
        *,
        model: DynamicsModel | None = None,
    ) -> None:
        """Raise :class:`SolverError` naming what is not optimal (see :meth:`is_optimal`).

        Raises
        ------
        SolverError
            The status is not ``OPTIMAL`` (the message gives it and :attr:`message`), a hard
            constraint is violated beyond its tolerance (the message gives the value and
            where), or the last QP is not optimal (the message gives its status or residual).
        """
        failure = self._failure(rate_tol, state_tol, model)
        if failure is not None:
            raise SolverError(failure)
