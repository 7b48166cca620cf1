"""The ramp-aware MPC: queue states, economic costs, queue bounds, offset-free, move blocking."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rampnet.common.errors import ConfigError, MeasurementError
from rampnet.coordinator.mpc import SQPMPC, LinearMPC, MPCConfig
from rampnet.coordinator.mpc.augment import OffsetFreeModel, RampQueueModel
from rampnet.coordinator.mpc.config import study
from rampnet.coordinator.mpc.planning import (
    DEMAND_FILTER,
    WAIT_TOLERANCE_VEH,
    Planner,
    RampReadings,
    wait_record,
)
from rampnet.coordinator.mpc.problem import Problem
from rampnet.coordinator.mpc.synthetic import AffineModel, corridor_model

T = 120.0
H = T / 3600.0


def two_station_affine() -> AffineModel:
    """Station 1 fed by meter 1; station 2 by station 1 and meter 2 (% per veh/h)."""
    a = np.array([[0.6, 0.0], [0.3, 0.5]])
    b = np.array([[0.004, 0.0], [0.0, 0.005]])
    return AffineModel(a, b, np.array([1.0, 0.5]))


def _fd_jacobians(model, x, u, eps=1e-5):
    f0 = model.predict(x, u)
    a = np.column_stack([(model.predict(x + eps * e, u) - f0) / eps for e in np.eye(x.size)])
    b = np.column_stack([(model.predict(x, u + eps * e) - f0) / eps for e in np.eye(u.size)])
    return a, b


class TestRampQueueModel:
    def test_uncapped_queue_dynamics_by_hand(self) -> None:
        model = RampQueueModel(two_station_affine(), T, cap=False)
        model.set_demand([1500.0, 900.0])
        z = np.array([20.0, 10.0, 30.0, 5.0])
        u = np.array([600.0, 1200.0])
        nxt = model.predict(z, u)
        # queues: w + h (d - u) = 30 + (1500 - 600)/30, 5 + (900 - 1200)/30
        assert nxt[2:] == pytest.approx([60.0, -5.0])
        assert nxt[:2] == pytest.approx(two_station_affine().predict(z[:2], u))
        assert model.station_ids[2:] == ("queue:r0", "queue:r1")

    def test_capped_queue_serves_what_it_holds(self) -> None:
        model = RampQueueModel(two_station_affine(), T, cap=True, smoothing_veh=0.01)
        model.set_demand([1500.0, 900.0])
        z = np.array([20.0, 10.0, 30.0, 5.0])
        u = np.array([600.0, 1200.0])
        nxt = model.predict(z, u)
        assert nxt[2] == pytest.approx(60.0, abs=1e-6)
        # ramp 2 cannot serve 1200 veh/h: it serves its demand plus what was queued
        assert nxt[3] == pytest.approx(0.0, abs=0.02)
        served = np.array([600.0, 900.0 + 5.0 / H])
        assert nxt[:2] == pytest.approx(two_station_affine().predict(z[:2], served), abs=1e-3)

    @pytest.mark.parametrize("cap", [True, False])
    def test_jacobians_match_differences(self, cap: bool) -> None:
        base = corridor_model(3, seed=1)
        model = RampQueueModel(base, T, cap=cap, smoothing_veh=2.0)
        model.set_demand([800.0, 1100.0, 1300.0])
        z = np.array([14.0, 18.0, 22.0, 3.0, 0.5, 40.0])
        u = np.array([700.0, 1500.0, 900.0])
        a, b = model.jacobians(z, u)
        a_fd, b_fd = _fd_jacobians(model, z, u)
        assert a == pytest.approx(a_fd, abs=1e-3)
        assert b == pytest.approx(b_fd, abs=1e-4)
        mask_a, mask_b = model.jacobian_sparsity()
        assert not np.any(a[~mask_a]) and not np.any(b[~mask_b])

    def test_bad_demand_is_refused(self) -> None:
        model = RampQueueModel(two_station_affine(), T)
        for bad in ([1.0], [np.nan, 1.0], [-5.0, 1.0]):
            with pytest.raises(MeasurementError, match="ramp demand"):
                model.set_demand(bad)


def test_offset_free_model_adds_its_bias_to_the_occupancies_only() -> None:
    inner = RampQueueModel(two_station_affine(), T, cap=False)
    inner.set_demand([1000.0, 1000.0])
    model = OffsetFreeModel(inner, 2)
    z, u = np.array([20.0, 10.0, 30.0, 5.0]), np.array([600.0, 1200.0])
    model.set_bias(np.array([1.5, -2.0]))
    assert model.predict(z, u) - inner.predict(z, u) == pytest.approx([1.5, -2.0, 0.0, 0.0])


class TestProblem:
    def test_study_is_the_default_and_has_no_extra_terms(self) -> None:
        pr = Problem.build(study(), 3, 2)
        assert pr.n_occ == 3 and np.all(pr.stage_c == -2.0 * 15.0)
        assert np.all(pr.stage_residual == 0.0) and pr.residual_const == 0.0
        assert pr.x_hi == pytest.approx([80.0] * 3)

    def test_tts_and_queue_terms_by_hand(self) -> None:
        cfg = MPCConfig(
            ramp_queues=True, q_weight=0.0, p_weight=0.0, tts_weight=2.0,
            vehicles_per_pct=(10.0, 20.0), queue_weight=0.5, queue_limits=(40.0, 25.0),
            interval_s=T,
        )  # fmt: skip
        pr = Problem.build(cfg, 4, 2)
        assert pr.n_occ == 2
        # per stage: 2 veh·h weight · T/3600 · [κ, 1] + queue weight on the queues
        assert pr.stage_c[0] == pytest.approx([2 * H * 10, 2 * H * 20, 2 * H + 0.5, 2 * H + 0.5])
        assert pr.x_hi[2:] == pytest.approx([40.0, 25.0]) and pr.x_lo[2:] == pytest.approx(0.0)
        x = np.array([[10.0, 20.0, 30.0, 50.0]] * cfg.horizon)
        expected = cfg.horizon * (2 * H * (10 * 10 + 20 * 20 + 30 + 50) + 0.5 * 80)
        assert pr.state_cost(x) == pytest.approx(expected)
        # the queue bound's violation (50 > 25) is priced by the queue penalty
        assert pr.merit(x, np.full((cfg.horizon, 2), 600.0), np.full(2, 600.0)) > expected
        with pytest.raises(MeasurementError, match="ramp queue"):
            pr.check_x0([10.0, 20.0, -1.0, 3.0])
        with pytest.raises(MeasurementError, match="occupancy"):
            pr.check_x0([101.0, 20.0, 1.0, 3.0])

    def test_throughput_term_is_the_parabola_through_the_critical_occupancy(self) -> None:
        cfg = MPCConfig(throughput_weight=1.0, q_weight=0.0, p_weight=0.0,
                        fd_capacity_veh_h=6000.0, fd_critical_pct=20.0, interval_s=T)  # fmt: skip
        pr = Problem.build(cfg, 1, 1)
        for occ in (0.0, 10.0, 20.0, 30.0):
            flow = 6000.0 * (2 * occ / 20 - (occ / 20) ** 2)
            cost = pr.state_cost(np.full((cfg.horizon, 1), occ))
            assert cost == pytest.approx(-cfg.horizon * H * flow)

    @pytest.mark.parametrize(
        "changes",
        [
            {"queue_limits": (10.0,)},
            {"tts_weight": 1.0},
            {"move_blocks": (1, 2)},
            {"move_blocks": (2, 0, 2)},
            {"offset_filter": 0.0},
            {"ramp_queues": "yes"},
        ],
    )
    def test_bad_settings_are_clear_errors(self, changes: dict) -> None:
        with pytest.raises(ConfigError):
            MPCConfig(**changes)


def _queue_mpc(cls, limits, demand, **changes):
    base = two_station_affine()
    model = RampQueueModel(base, T, cap=False)
    model.set_demand(demand)
    cfg = MPCConfig(ramp_queues=True, queue_limits=limits, queue_penalty=1e3, interval_s=T,
                    target=(15.0, 15.0), **changes)  # fmt: skip
    return cls(model, cfg), model


@pytest.mark.parametrize("cls", [SQPMPC, LinearMPC])
def test_a_full_ramp_is_let_go_to_keep_its_queue_within_storage(cls) -> None:
    # Tracking alone would meter both ramps hard (occupancy above target); ramp 1's queue is at
    # its limit with a demand of 1500 veh/h, so only serving about that keeps it within storage.
    mpc, _ = _queue_mpc(cls, limits=(30.0, 1e4), demand=[1500.0, 600.0])
    free, _ = _queue_mpc(cls, limits=(1e4, 1e4), demand=[1500.0, 600.0])
    z0 = np.array([25.0, 25.0, 30.0, 0.0])
    u_prev = np.array([600.0, 600.0])
    tied = mpc.solve(z0, u_prev)
    loose = free.solve(z0, u_prev)
    assert loose.rates[0] < 800.0
    assert tied.rates[0] == pytest.approx(1500.0, abs=20.0)
    assert np.max(tied.x_pred[1:, 2]) <= 30.0 + 0.5


@pytest.mark.parametrize("cls", [SQPMPC, LinearMPC])
def test_move_blocking_holds_the_rates_within_each_block(cls) -> None:
    model = two_station_affine()
    cfg = MPCConfig(horizon=6, move_blocks=(1, 2, 3), target=(10.0, 10.0))
    res = cls(model, cfg).solve(np.array([30.0, 30.0]), np.array([1800.0, 1800.0]))
    u = res.u_plan
    assert np.allclose(u[1], u[2]) and np.allclose(u[3], u[4]) and np.allclose(u[4], u[5])
    free = cls(model, MPCConfig(horizon=6, target=(10.0, 10.0))).solve(
        np.array([30.0, 30.0]), np.array([1800.0, 1800.0])
    )
    assert not (
        np.allclose(free.u_plan[1], free.u_plan[2]) and np.allclose(free.u_plan[3], free.u_plan[5])
    )


def test_ipopt_reference_agrees_on_the_ramp_aware_problem() -> None:
    pytest.importorskip("casadi", reason="CasADi (test extra) is not installed")
    from rampnet.coordinator.mpc.reference import IpoptMPC

    base = corridor_model(3, seed=2)
    model = RampQueueModel(base, T, cap=True, smoothing_veh=2.0)
    model.set_demand([1200.0, 900.0, 1600.0])
    cfg = MPCConfig(
        ramp_queues=True, queue_limits=(40.0, 40.0, 40.0), queue_penalty=50.0, tts_weight=1.0,
        vehicles_per_pct=(8.0, 8.0, 8.0), q_weight=0.0, p_weight=0.0, x_max=(18.0, 18.0, 18.0),
        slack_penalty=20.0, r_weight=1e-5, interval_s=T, horizon=5,
    )  # fmt: skip
    sqp, ipopt = SQPMPC(model, cfg), IpoptMPC.from_model(model, cfg)
    for z0 in ([16.0, 20.0, 24.0, 10.0, 35.0, 60.0], [12.0, 14.0, 30.0, 0.0, 5.0, 20.0]):
        a = sqp.solve(np.array(z0), np.full(3, 900.0), warm=False)
        b = ipopt.solve(np.array(z0), np.full(3, 900.0), warm=False)
        assert a.ok and b.ok
        assert a.merit <= b.merit + 0.01 * abs(b.merit) + 1e-6


class TestPlanner:
    def test_demand_is_estimated_from_queue_changes_and_served_flow(self) -> None:
        cfg = MPCConfig(ramp_queues=True, interval_s=T, target=(15.0, 15.0))
        planner = Planner(two_station_affine(), cfg, linear=True)
        occ, applied = np.array([14.0, 16.0]), np.array([900.0, 900.0])
        planner.plan(occ, applied, RampReadings(np.array([10.0, 0.0]), np.array([900.0, 700.0])))
        assert planner.demand_veh_h == pytest.approx([900.0, 700.0])  # first step: what was served
        planner.plan(occ, applied, RampReadings(np.array([30.0, 0.0]), np.array([900.0, 750.0])))
        sample = np.array([(30.0 - 10.0) / H + 900.0, 750.0])
        expected = (1 - DEMAND_FILTER) * np.array([900.0, 700.0]) + DEMAND_FILTER * sample
        assert planner.demand_veh_h == pytest.approx(expected)

    def test_offset_free_bias_is_the_last_prediction_error(self) -> None:
        model = two_station_affine()
        cfg = MPCConfig(offset_free=True, offset_filter=1.0, target=(15.0, 15.0))
        planner = Planner(model, cfg, linear=True)
        x1, u1 = np.array([14.0, 16.0]), np.array([900.0, 1000.0])
        planner.plan(x1, u1)
        assert planner.bias_pct == pytest.approx([0.0, 0.0])
        x2, u2 = np.array([20.0, 12.0]), np.array([800.0, 800.0])
        planner.plan(x2, u2)
        assert planner.bias_pct == pytest.approx(x2 - model.predict(x1, u2))

    def test_observing_the_burn_in_warms_the_estimators_as_planning_would(self) -> None:
        """The study's start: the planner takes in the burn-in's measurements without planning,
        so at the hour its demand and disturbance estimates are those of a planner that planned
        them; a measurement it cannot use is skipped, not raised."""
        cfg = MPCConfig(ramp_queues=True, offset_free=True, interval_s=T, target=(15.0, 15.0))
        steps = [
            (np.array([14.0, 16.0]), np.array([900.0, 900.0]), [10.0, 0.0], [900.0, 700.0]),
            (np.array([18.0, 15.0]), np.array([800.0, 900.0]), [30.0, 5.0], [800.0, 750.0]),
            (np.array([21.0, 13.0]), np.array([700.0, 1000.0]), [45.0, 2.0], [700.0, 800.0]),
        ]
        watching = Planner(two_station_affine(), cfg, linear=True)
        planning = Planner(two_station_affine(), cfg, linear=True)
        assert watching.demand_veh_h is None
        for occ, applied, queue, served in steps:
            ramps = RampReadings(np.array(queue), np.array(served))
            watching.observe(occ, applied, ramps)
            planning.plan(occ, applied, ramps)
        assert watching.demand_veh_h == pytest.approx(planning.demand_veh_h)
        assert watching.bias_pct == pytest.approx(planning.bias_pct)
        watching.observe(np.array([np.nan, 10.0]), np.array([900.0, 900.0]),
                         RampReadings(np.array([1.0, 1.0]), np.array([900.0, 900.0])))  # fmt: skip
        assert watching.demand_veh_h == pytest.approx(planning.demand_veh_h)

    def test_storage_bounds_apply_only_where_the_meter_can_serve_the_demand(self) -> None:
        cfg = MPCConfig(ramp_queues=True, interval_s=T, target=(15.0, 15.0),
                        queue_limits=(30.0, 40.0), r_max=1800.0)  # fmt: skip
        planner = Planner(two_station_affine(), cfg, linear=True)
        # ramp 1 serves 1900 veh/h of demand (above r_max), ramp 2 700 veh/h
        planner.plan(np.array([14.0, 16.0]), np.array([1800.0, 900.0]),
                     RampReadings(np.array([50.0, 5.0]), np.array([1900.0, 700.0])))  # fmt: skip
        assert planner.mpc.problem.x_hi[2:] == pytest.approx([np.inf, 40.0])
        always_cfg = dataclasses.replace(cfg, queue_limits_where="always")
        always = Planner(two_station_affine(), always_cfg, linear=True)
        always.plan(np.array([14.0, 16.0]), np.array([1800.0, 900.0]),
                    RampReadings(np.array([50.0, 5.0]), np.array([1900.0, 700.0])))  # fmt: skip
        assert always.mpc.problem.x_hi[2:] == pytest.approx([30.0, 40.0])

    def test_reachable_bounds_drop_a_queue_the_horizon_cannot_bring_back(self) -> None:
        cfg = MPCConfig(ramp_queues=True, interval_s=T, target=(15.0, 15.0), horizon=4,
                        queue_limits=(30.0, 40.0), r_max=1800.0,
                        queue_limits_where="reachable")  # fmt: skip
        planner = Planner(two_station_affine(), cfg, linear=True)
        # Both ramps' demand (1000 veh/h) is below r_max: r_max clears N T (1800 - 1000) =
        # 4 * 800 / 30 = 106.7 vehicles over the horizon. Ramp 1 is 100 over its limit (within
        # reach), ramp 2 is 1000 over (out of reach, like a ramp the merge cannot serve).
        occ, applied = np.array([14.0, 16.0]), np.array([1800.0, 1800.0])
        readings = RampReadings(np.array([130.0, 1040.0]), np.array([1000.0, 1000.0]))
        planner.plan(occ, applied, readings)
        assert planner.mpc.problem.x_hi[2:] == pytest.approx([30.0, np.inf])
        servable_cfg = dataclasses.replace(cfg, queue_limits_where="servable")
        servable = Planner(two_station_affine(), servable_cfg, linear=True)
        servable.plan(occ, applied, readings)
        assert servable.mpc.problem.x_hi[2:] == pytest.approx([30.0, 40.0])

    def test_bad_ramp_readings_are_refused_not_raised(self) -> None:
        cfg = MPCConfig(ramp_queues=True, interval_s=T, target=(15.0, 15.0))
        planner = Planner(two_station_affine(), cfg, linear=True)
        out = planner.plan(
            np.array([14.0, 16.0]), np.array([900.0, 900.0]),
            RampReadings(np.array([np.nan, 0.0]), np.array([900.0, 700.0])),
        )  # fmt: skip
        assert out.rates_veh_h is None and out.solver["status"] == "rejected_input"
        assert "queue_veh[0]" in str(out.solver["message"])
        missing = planner.plan(np.array([14.0, 16.0]), np.array([900.0, 900.0]))
        assert missing.solver["status"] == "rejected_input"


class TestServedStart:
    def test_served_plan_caps_each_stage_at_what_the_queue_supplies(self) -> None:
        model = RampQueueModel(two_station_affine(), T, cap=True, smoothing_veh=0.01)
        model.set_demand([900.0, 600.0])
        z = np.array([10.0, 10.0, 3.0, 60.0])
        plan = np.array([[1800.0, 300.0], [1800.0, 300.0]])
        served = model.served_plan(z, plan)
        # ramp 1: first stage its demand plus the 3 queued vehicles, then its demand only;
        # ramp 2 holds its queue (the rate is below demand): the rate itself
        assert served[:, 0] == pytest.approx([900.0 + 3.0 / H, 900.0], abs=0.5)
        assert served[:, 1] == pytest.approx([300.0, 300.0], abs=1e-6)
        wrapped = OffsetFreeModel(model, 2)
        assert wrapped.served_plan(z, plan) == pytest.approx(served)
        assert OffsetFreeModel(two_station_affine(), 2).served_plan(z[:2], plan) == pytest.approx(
            plan
        )

    def test_sqp_meters_a_ramp_whose_rate_is_above_its_supply(self) -> None:
        """From r_max held, a rate above what the queue supplies has no gradient through the
        cap; started from the served flows, the SQP sees that metering lowers occupancy."""
        base = two_station_affine()
        cfg = MPCConfig(ramp_queues=True, interval_s=T, target=(15.0, 15.0), r_max=1800.0,
                        queue_limits=(200.0, 200.0), queue_limits_where="always",
                        queue_penalty=1.0)  # fmt: skip
        planner = Planner(base, cfg, linear=False)
        readings = RampReadings(np.array([0.0, 0.0]), np.array([900.0, 900.0]))
        out = planner.plan(np.array([40.0, 40.0]), np.array([1800.0, 1800.0]), readings)
        assert out.rates_veh_h is not None
        assert np.all(out.rates_veh_h < 900.0), out.rates_veh_h  # held below the demand


class TestWaitLimits:
    """w_{l+1} <= (W / 3600) u_l per stage and meter: hard where the rates can meet it, soft and
    reported where they cannot."""

    Z0 = np.array([30.0, 30.0, 10.0, 5.0])  # both stations far above target: tracking meters hard
    U_PREV = np.array([600.0, 600.0])

    @staticmethod
    def _mpc(cls, cap: bool, wait, demand=(900.0, 700.0)):
        model = RampQueueModel(two_station_affine(), T, cap=cap)
        model.set_demand(list(demand))
        cfg = MPCConfig(ramp_queues=True, interval_s=T, target=(15.0, 15.0), queue_cap=cap,
                        wait_limits_s=wait)  # fmt: skip
        return cls(model, cfg)

    @pytest.mark.parametrize(("cls", "cap"), [(SQPMPC, True), (SQPMPC, False), (LinearMPC, False)])
    def test_the_plan_keeps_every_queue_servable_within_its_wait_limit(self, cls, cap) -> None:
        limits = np.array([120.0, 240.0])
        free = self._mpc(cls, cap, None).solve(self.Z0, self.U_PREV)
        tied_mpc = self._mpc(cls, cap, tuple(limits))
        tied = tied_mpc.solve(self.Z0, self.U_PREV)
        assert free.ok and tied.ok

        def excess(res):
            return res.x_pred[1:, 2:] - limits / 3600.0 * res.u_plan

        # tracking alone holds both meters at r_min and lets the queues grow past their limits
        assert free.rates == pytest.approx([200.0, 200.0], abs=1.0)
        assert excess(free).max() > 20.0
        assert excess(tied).max() <= 0.05  # (OSQP's tolerance)
        assert tied.rates[0] > 500.0  # 10 veh + 30 arriving in 120 s need ~600 veh/h
        assert not tied_mpc.wait_soft.any()  # r_max meets every row: all hard
        assert tied.objective > free.objective  # the limit costs tracking
        costs = tied_mpc.problem.costs(tied.x_pred, tied.u_plan, self.U_PREV)
        assert costs.max_wait_violation <= 0.05

    @pytest.mark.parametrize(("cls", "cap"), [(SQPMPC, True), (LinearMPC, False)])
    def test_a_queue_no_rate_clears_in_time_stays_solvable_with_its_slack_reported(
        self, cls, cap
    ) -> None:
        # ramp 1 holds 500 veh: within 120 s only 60 can pass even at r_max
        mpc = self._mpc(cls, cap, (120.0, 120.0))
        z0 = np.array([30.0, 30.0, 500.0, 5.0])
        res = mpc.solve(z0, self.U_PREV)
        assert res.ok
        assert res.u_plan[:, 0] == pytest.approx(1800.0, abs=0.5)  # the best it can do
        assert mpc.wait_soft[:, 0].all() and not mpc.wait_soft[:, 1].any()
        record = wait_record(mpc.problem, res.x_pred, res.u_plan, mpc.wait_soft)
        assert record["wait_soft"] == [True, False]
        assert record["wait_violated"] == [True, False]
        assert record["wait_active"][0] and record["wait_active"][1]  # ramp 2 at its limit
        over = res.x_pred[1:, 2] - 120.0 / 3600.0 * res.u_plan[:, 0]
        assert record["wait_over_veh"] == pytest.approx(over.max(), abs=1e-6)
        assert over.max() > 300.0
        assert res.merit > res.objective + mpc.problem.wait_rho1 * over.sum() - 1.0

    def test_the_planner_reports_the_wait_rows_each_step(self) -> None:
        cfg = MPCConfig(ramp_queues=True, interval_s=T, target=(15.0, 15.0),
                        wait_limits_s=(120.0, 240.0))  # fmt: skip
        planner = Planner(two_station_affine(), cfg, linear=False)
        readings = RampReadings(np.array([10.0, 5.0]), np.array([900.0, 700.0]))
        out = planner.plan(self.Z0[:2], self.U_PREV, readings)
        assert out.ok
        assert out.solver["wait_soft"] == [False, False]
        assert out.solver["wait_violated"] == [False, False]
        assert out.solver["wait_active"] == [True, True]
        assert 0.0 <= out.solver["wait_over_veh"] <= WAIT_TOLERANCE_VEH
        plain = Planner(two_station_affine(), dataclasses.replace(cfg, wait_limits_s=None),
                        linear=False)  # fmt: skip
        out = plain.plan(self.Z0[:2], self.U_PREV, readings)
        assert "wait_active" not in out.solver

    def test_reachable_wait_rows_drop_a_queue_the_horizon_cannot_clear(self) -> None:
        # ramp 1: 500 veh; even at r_max over N = 4 steps (1800 - 900 veh/h demand: 30 fewer per
        # step) 380 remain, against 1800 · 120 / 3600 = 60 servable in 120 s. Ramp 2: 5 veh.
        cfg = MPCConfig(ramp_queues=True, interval_s=T, target=(15.0, 15.0),
                        wait_limits_s=(120.0, 120.0))  # fmt: skip
        readings = RampReadings(np.array([500.0, 5.0]), np.array([900.0, 700.0]))
        reachable = Planner(two_station_affine(), cfg, linear=False)
        out = reachable.plan(self.Z0[:2], self.U_PREV, readings)
        assert out.ok and out.solver["wait_on"] == [False, True]
        assert out.solver["wait_soft"] == [False, False]
        assert out.solver["wait_violated"] == [False, False]  # ramp 1's rows do not apply
        assert out.rates_veh_h[0] < 1000.0  # tracking meters ramp 1 as without a limit
        always_cfg = dataclasses.replace(cfg, wait_limits_where="always")
        always = Planner(two_station_affine(), always_cfg, linear=False)
        out = always.plan(self.Z0[:2], self.U_PREV, readings)
        assert out.ok and out.solver["wait_on"] == [True, True]
        assert out.solver["wait_soft"] == [True, False]
        assert out.solver["wait_violated"] == [True, False]
        assert out.rates_veh_h[0] == pytest.approx(1800.0, abs=0.5)
        # within reach by the horizon's end (ramp 1: 100 veh): on, soft at first, r_max
        near = RampReadings(np.array([100.0, 5.0]), np.array([900.0, 700.0]))
        out = Planner(two_station_affine(), cfg, linear=False).plan(self.Z0[:2], self.U_PREV,
                                                                     near)  # fmt: skip
        assert out.solver["wait_on"] == [True, True] and out.solver["wait_soft"][0]
        assert out.rates_veh_h[0] == pytest.approx(1800.0, abs=0.5)

    def test_the_ipopt_reference_agrees_with_the_wait_rows(self) -> None:
        pytest.importorskip("casadi", reason="CasADi (test extra) is not installed")
        from rampnet.coordinator.mpc.reference import IpoptMPC

        for z0 in (self.Z0, np.array([30.0, 30.0, 500.0, 5.0])):
            sqp = self._mpc(SQPMPC, True, (120.0, 240.0))
            model = sqp.model
            ipopt = IpoptMPC.from_model(model, sqp.config)
            a = sqp.solve(z0, self.U_PREV, warm=False)
            b = ipopt.solve(z0, self.U_PREV, warm=False)
            assert a.ok and b.ok
            assert a.merit == pytest.approx(b.merit, rel=1e-3)
            assert a.rates == pytest.approx(b.rates, abs=5.0)

    @pytest.mark.parametrize(
        ("changes", "match"),
        [
            ({"wait_limits_s": 120.0}, "ramp_queues"),
            ({"wait_limits_s": (120.0, 0.0), "ramp_queues": True}, "wait_limits_s"),
            ({"wait_limits_s": 120.0, "ramp_queues": True, "formulation": "condensed"},
             "sparse"),
            ({"wait_penalty": 0.0}, "wait_penalty"),
        ],
    )  # fmt: skip
    def test_bad_wait_settings_are_clear_errors(self, changes, match) -> None:
        with pytest.raises(ConfigError, match=match):
            MPCConfig(**changes)


def test_linear_mpc_follows_a_demand_set_after_it_was_built() -> None:
    """The DMD-MPC's offset c is the model's at each solve: a demand set between solves (as the
    Planner sets it every step) moves the queue prediction as if the MPC had been built with it."""
    z0 = np.array([20.0, 20.0, 10.0, 5.0])
    u_prev = np.array([600.0, 600.0])
    model = RampQueueModel(two_station_affine(), T, cap=False)
    cfg = MPCConfig(ramp_queues=True, interval_s=T, target=(15.0, 15.0), queue_limits=(30.0, 30.0))
    built_before = LinearMPC(model, cfg)
    model.set_demand([1500.0, 900.0])
    fresh = LinearMPC(model, cfg)
    a, b = built_before.solve(z0, u_prev, warm=False), fresh.solve(z0, u_prev, warm=False)
    assert a.u_plan == pytest.approx(b.u_plan, abs=1e-6)
    assert a.x_pred == pytest.approx(b.x_pred, abs=1e-6)
    # and the prediction is the model's own rollout of the plan (queues grow with the demand)
    state = z0
    for stage, u in enumerate(a.u_plan):
        state = model.predict(state, u)
        assert a.x_pred[stage + 1] == pytest.approx(state, abs=1e-6)


@pytest.mark.parametrize("cap", [True, False])
def test_reference_built_once_follows_demand_bounds_and_wait_rows(cap: bool) -> None:
    """IPOPT built once on a RampQueueModel takes the demand as a parameter and the problem's
    bounds and wait rows as they are at each solve: the same answer as a reference built afresh
    for the new values."""
    pytest.importorskip("casadi", reason="CasADi (test extra) is not installed")
    from rampnet.coordinator.mpc.reference import IpoptMPC

    model = RampQueueModel(two_station_affine(), T, cap=cap)
    cfg = MPCConfig(ramp_queues=True, interval_s=T, target=(15.0, 15.0), queue_cap=cap,
                    queue_limits=(30.0, 30.0), queue_penalty=5.0,
                    wait_limits_s=(240.0, 240.0))  # fmt: skip
    z0 = np.array([30.0, 30.0, 25.0, 900.0])  # ramp 2's queue: far beyond what a wait row allows
    u_prev = np.array([600.0, 600.0])
    once = IpoptMPC.from_model(model, cfg, ipopt_options={"tol": 1e-10})
    first = once.solve(z0, u_prev, warm=False)
    model.set_demand([1500.0, 900.0])
    for pr in (once.problem,):
        pr.x_hi[2:] = (30.0, np.inf)
        pr.wait_on[:] = (True, False)
    again = once.solve(z0, u_prev, warm=False)
    fresh = IpoptMPC.from_model(model, cfg, ipopt_options={"tol": 1e-10})
    fresh.problem.x_hi[2:] = (30.0, np.inf)
    fresh.problem.wait_on[:] = (True, False)
    new = fresh.solve(z0, u_prev, warm=False)
    assert first.ok and again.ok and new.ok
    assert again.u_plan == pytest.approx(new.u_plan, abs=1e-3)
    assert not np.allclose(first.u_plan, again.u_plan, atol=1.0)  # the changes did matter
    # the wait row of ramp 2 is off: its excess is not priced in the answer
    assert again.merit == pytest.approx(new.merit, rel=1e-9)


def test_capped_queue_step_in_casadi_does_not_overflow_for_long_queues() -> None:
    """The smooth cap β softplus(z) of a queue of thousands of vehicles stays finite (a plain
    log1p(exp(z)) overflows beyond z ≈ 709) and equals the numpy model's."""
    ca = pytest.importorskip("casadi", reason="CasADi (test extra) is not installed")
    model = RampQueueModel(two_station_affine(), T, cap=True, smoothing_veh=1.0)
    model.set_demand([1500.0, 900.0])
    z = np.array([20.0, 10.0, 3000.0, 0.5])
    u = np.array([600.0, 1200.0])
    xs, us = ca.SX.sym("x", 4), ca.SX.sym("u", 2)
    fun = ca.Function("F", [xs, us], [model.casadi_step(xs, us)])
    jac = ca.Function("J", [xs, us], [ca.jacobian(model.casadi_step(xs, us), xs)])
    value = np.asarray(fun(z, u), dtype=float).ravel()
    assert np.all(np.isfinite(value))
    assert value == pytest.approx(model.predict(z, u), rel=1e-12, abs=1e-9)
    assert np.asarray(jac(z, u), dtype=float) == pytest.approx(model.jacobians(z, u)[0], abs=1e-9)


def test_estimate_then_solve_is_a_plan_and_a_warm_start_can_be_taken_again() -> None:
    cfg = MPCConfig(horizon=4, target=15.0, ramp_queues=True, queue_limits=40.0)
    model = corridor_model(4)
    rng = np.random.default_rng(7)
    one, two = Planner(model, cfg, linear=False), Planner(model, cfg, linear=False)
    for step in range(3):
        occ, u = rng.uniform(8.0, 30.0, 4), rng.uniform(300.0, 1500.0, 4)
        ramps = RampReadings(rng.uniform(0.0, 20.0, 4), u * 0.9)
        plan = one.plan(occ, u, ramps)
        state = two.estimate(occ, u, ramps)
        assert isinstance(two.mpc, SQPMPC)
        warm = two.mpc.warm_state()
        outcome, result = two.solve(state, u)
        assert plan.rates_veh_h is not None and outcome.rates_veh_h is not None
        assert np.array_equal(result.rates, outcome.rates_veh_h)
        if step == 0:  # the same plan while the two planners have solved alike (later the
            # second one's extra solves left OSQP another iterate to start from)
            assert np.array_equal(plan.rates_veh_h, outcome.rates_veh_h)
        # solved again from the same warm start: that plan again, not the plan shifted twice
        two.mpc.set_warm_state(warm)
        again, _ = two.solve(state, u)
        assert again.rates_veh_h is not None
        assert np.allclose(again.rates_veh_h, outcome.rates_veh_h, atol=5.0)
