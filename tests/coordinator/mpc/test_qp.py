"""The MPC's QP with its queue states scaled (``MPCConfig.queue_scale``): the same optimum.

Inside the QP each ramp queue is in units of ``queue_scale`` vehicles (conditioning); the plans,
predictions, costs and multipliers the QP hands back stay in vehicles. Solved to OSQP 1e-9 (or
1e-8 on the recorded glendale model), the scaled and the unscaled QP must give the same plan,
prediction, merit and soft-bound multipliers: on a synthetic problem with an active storage
bound (its slack priced), through the SQP (both layouts, both Hessians) and on two recorded
glendale states.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from rampnet.common.errors import ConfigError
from rampnet.coordinator.mpc import SQPMPC, LinearMPC, MPCConfig
from rampnet.coordinator.mpc.augment import RampQueueModel
from rampnet.coordinator.mpc.problem import Problem
from rampnet.coordinator.mpc.qp import make_qp
from rampnet.coordinator.mpc.synthetic import AffineModel, corridor_model

T = 120.0
ROOT = Path(__file__).resolve().parents[3]
STATES = Path(__file__).parent / "data" / "glendale_rampnet_states.json"
TIGHT = {"osqp_eps_abs": 1e-9, "osqp_eps_rel": 1e-9, "osqp_max_iter": 100_000}


def _affine_queues(demand: list[float]) -> RampQueueModel:
    """Two stations, two meters, queues uncapped (an affine model: one QP is the optimum)."""
    base = AffineModel(np.array([[0.6, 0.0], [0.3, 0.5]]), np.array([[0.004, 0.0], [0.0, 0.005]]),
                       np.array([1.0, 0.5]))  # fmt: skip
    model = RampQueueModel(base, T, cap=False)
    model.set_demand(demand)
    return model


def _config(scale: float, **changes: object) -> MPCConfig:
    return MPCConfig(ramp_queues=True, queue_limits=(30.0, 60.0), queue_penalty=5.0,
                     interval_s=T, target=(15.0, 15.0), queue_scale=scale,
                     **{**TIGHT, **changes})  # type: ignore[arg-type]  # fmt: skip


def test_the_scaled_problem_prices_every_state_the_same() -> None:
    pr = Problem.build(_config(1.0, queue_weight=0.3, tts_weight=1.0, vehicles_per_pct=5.0), 4, 2)
    d = np.array([1.0, 1.0, 50.0, 7.0])
    scaled = pr.scaled(d)
    assert pr.scaled(np.ones(4)) is pr
    rng = np.random.default_rng(3)
    for _ in range(5):  # states inside and outside the bounds (queues over storage, negative)
        x = rng.uniform([0, 0, -20, -20], [100, 100, 200, 200], (pr.horizon, 4))
        assert scaled.state_cost(x / d) == pytest.approx(pr.state_cost(x), rel=1e-12)
        assert scaled._penalty(x / d)[0] == pytest.approx(pr._penalty(x)[0], rel=1e-12)
        assert scaled.violation(x / d) * d == pytest.approx(pr.violation(x), abs=1e-9)
    with pytest.raises(ConfigError, match="state scale"):
        pr.scaled(np.array([1.0, 1.0, 0.0, 2.0]))
    with pytest.raises(ConfigError, match="queue_scale"):
        MPCConfig(queue_scale=-1.0)


@pytest.mark.parametrize("formulation", ["sparse", "condensed"])
def test_the_scaled_qp_has_the_unscaled_optimum(formulation: str) -> None:
    # ramp 1's queue is past its storage (30 veh) with demand 1500 veh/h: its bound and slack are
    # active all along the horizon, so the penalty's scaling decides the plan
    model = _affine_queues([1500.0, 600.0])
    z0 = np.array([25.0, 25.0, 45.0, 3.0])
    u_prev = np.array([600.0, 600.0])
    plans = {}
    for scale in (1.0, 50.0, 7.3):
        mpc = LinearMPC(model, _config(scale, formulation=formulation))
        res = mpc.solve(z0, u_prev)
        assert res.is_optimal()
        plans[scale] = (res, mpc._qp.bound_duals())
    ref, ref_duals = plans[1.0]
    assert ref.max_violation > 1.0 and ref.x_pred[1, 2] > 30.0  # the bound is active
    for scale in (50.0, 7.3):
        res, duals = plans[scale]
        assert res.u_plan == pytest.approx(ref.u_plan, abs=1e-3)
        assert res.x_pred == pytest.approx(ref.x_pred, abs=1e-4)
        assert res.merit == pytest.approx(ref.merit, rel=1e-7)
        # multipliers in their own units (per % and per veh): over storage, the penalty's slope
        assert duals == pytest.approx(ref_duals, abs=1e-4)
        over = ref.x_pred[1:, 2] - 30.0
        assert over[0] > 1.0
        assert duals[over > 1e-3, 2] == pytest.approx(5.0 + 2e-3 * over[over > 1e-3], abs=1e-3)


@pytest.mark.parametrize("formulation", ["sparse", "condensed"])
def test_curvature_terms_are_the_same_on_scaled_queues(formulation: str) -> None:
    # one QP with curvature terms ½ Σ (w − w̄)' K (w − w̄) over (x, v), K coupling the queues
    n_occ, m, n_h = 2, 2, 4
    n = n_occ + m
    rng = np.random.default_rng(7)
    a_s = np.tile(np.block([[np.array([[0.6, 0.0], [0.3, 0.5]]), np.zeros((2, 2))],
                            [np.zeros((2, 2)), np.eye(2)]]), (n_h, 1, 1))  # fmt: skip
    b_s = np.tile(np.vstack([np.diag([0.4, 0.5]), -np.eye(2) * 100.0 * T / 3600.0]), (n_h, 1, 1))
    c = np.tile([1.0, 0.5, 40.0, 15.0], (n_h, 1))
    c[0] += a_s[0] @ np.array([25.0, 25.0, 45.0, 3.0])
    root = rng.normal(size=(n_h, n + m, n + m)) * np.concatenate([[1, 1, 0.05, 0.05], [1, 1]])
    k = np.einsum("lab,lcb->lac", root, root)  # positive semidefinite, queues in veh
    w_ref = np.hstack([rng.uniform(10, 30, (n_h, n_occ)), rng.uniform(0, 80, (n_h, m)),
                       rng.uniform(3, 15, (n_h, m))])  # fmt: skip
    out = []
    for scale in (1.0, 50.0):
        pr = Problem.build(_config(scale, formulation=formulation), n, m)
        qp = make_qp(pr, np.ones((n, n), bool), np.ones((n, m), bool),
                     curvature_mask=np.ones((n + m, n + m), bool))  # fmt: skip
        qp.set_dynamics(a_s, b_s, c)
        qp.set_u_prev(np.array([6.0, 6.0]))
        qp.set_curvature(k, w_ref)
        sol = qp.solve()
        assert sol.solved
        out.append((sol, qp.curvature_value(sol.x, sol.v)))
    (ref, ref_k), (sol, sol_k) = out
    assert ref_k > 1.0
    assert sol.v == pytest.approx(ref.v, abs=1e-4)
    assert sol.x == pytest.approx(ref.x, abs=1e-3)
    assert sol_k == pytest.approx(ref_k, rel=1e-6)


@pytest.mark.parametrize(
    ("formulation", "hessian"),
    [("sparse", "gauss_newton"), ("condensed", "gauss_newton"), ("sparse", "exact"),
     ("condensed", "exact")],
)  # fmt: skip
def test_the_sqp_on_scaled_queues_reaches_the_same_plan(formulation: str, hessian: str) -> None:
    base = corridor_model(3, seed=2)
    model = RampQueueModel(base, T, cap=True, smoothing_veh=2.0)
    model.set_demand([1200.0, 900.0, 1700.0])
    z0 = np.array([16.0, 20.0, 24.0, 10.0, 35.0, 60.0])
    results = []
    for scale in (1.0, 50.0):
        cfg = MPCConfig(ramp_queues=True, queue_limits=(40.0, 40.0, 40.0), queue_penalty=5.0,
                        interval_s=T, horizon=5, queue_scale=scale, formulation=formulation,
                        hessian=hessian, **TIGHT)  # type: ignore[arg-type]  # fmt: skip
        results.append(SQPMPC(model, cfg).solve(z0, np.full(3, 900.0), warm=False))
    a, b = results
    assert a.ok and b.ok
    assert a.max_violation > 0.5  # ramp 3's queue (60 veh) starts over its storage (40 veh)
    assert b.u_plan == pytest.approx(a.u_plan, abs=0.05)
    assert b.merit == pytest.approx(a.merit, rel=1e-7)


@pytest.fixture(scope="module")
def glendale_states():
    from rampnet.coordinator.identification.model_io import load_model

    data = json.loads(STATES.read_text())
    return load_model(ROOT / data["model"]), data["states"]


def _glendale_plan(model, state: dict, **changes: object):
    """The `rampnet` preset's problem on glendale (storage 36 veh, penalty 5 per veh, bounds
    as in force at the recorded step), solved cold."""
    queues = RampQueueModel(model, T)
    queues.set_demand(state["demand_veh_h"])
    cfg = MPCConfig(ramp_queues=True, queue_limits=(36.0,) * 6, queue_penalty=5.0,
                    queue_limits_where="reachable", interval_s=T, preset="rampnet",
                    **changes)  # type: ignore[arg-type]  # fmt: skip
    mpc = SQPMPC(queues, cfg)
    limits = [np.inf if v is None else v for v in state["queue_limits_veh"]]
    mpc.problem.x_hi[8:] = limits
    mpc.update_state_bounds()
    return mpc.solve(np.array(state["x0"]), np.array(state["u_prev"]), warm=False)


@pytest.mark.parametrize("index", [0, 1])
def test_scaled_queues_keep_the_plan_on_a_recorded_glendale_state(glendale_states, index) -> None:
    model, states = glendale_states
    state = states[index]
    tight = {**TIGHT, "osqp_eps_abs": 1e-8, "osqp_eps_rel": 1e-8}
    vehicles = _glendale_plan(model, state, queue_scale=1.0, **tight)
    scaled = _glendale_plan(model, state, queue_scale=50.0, **tight)
    assert vehicles.ok and scaled.ok
    assert scaled.u_plan == pytest.approx(vehicles.u_plan, abs=0.5)
    assert scaled.merit == pytest.approx(vehicles.merit, rel=1e-6)
    # the preset's settings (scaled, OSQP 1e-6, polished) reach that plan too
    preset = _glendale_plan(model, state, queue_scale=50.0, osqp_eps_abs=1e-6,
                            osqp_eps_rel=1e-6, osqp_polish=True)  # fmt: skip
    assert preset.rates == pytest.approx(vehicles.rates, abs=1.0)
    assert preset.objective == pytest.approx(vehicles.objective, rel=1e-4)
    if index == 0:  # step -1: a storage bound in force and violated (93 veh over)
        assert vehicles.max_violation > 50.0
    else:  # step 20: the QP in vehicles at OSQP's old 1e-5 plans 90 veh/h off the optimum
        loose = _glendale_plan(model, state, queue_scale=1.0)
        assert np.abs(loose.u_plan - vehicles.u_plan).max() > 10.0


def test_a_queue_scale_changes_nothing_without_queue_states() -> None:
    model = AffineModel(np.array([[0.6, 0.0], [0.3, 0.5]]), np.array([[0.004, 0.0], [0.0, 0.005]]),
                        np.array([1.0, 0.5]))  # fmt: skip
    a = LinearMPC(model, MPCConfig(queue_scale=1.0)).solve(np.array([30.0, 20.0]), [900.0, 900.0])
    b = LinearMPC(model, MPCConfig(queue_scale=50.0)).solve(np.array([30.0, 20.0]), [900.0, 900.0])
    assert np.array_equal(a.u_plan, b.u_plan)
    assert dataclasses.replace(MPCConfig(), queue_scale=2.0).queue_scale == 2.0
