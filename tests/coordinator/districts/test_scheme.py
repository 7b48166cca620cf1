"""The distributed MPC: districts iterating on boundary predictions (in-process)."""

from __future__ import annotations

import numpy as np
import pytest

from rampnet.common.errors import ConfigError
from rampnet.common.wire.protocol import BoundaryPrediction, Codec
from rampnet.coordinator.districts.scheme import DistrictMPC, DistrictSettings
from rampnet.coordinator.districts.split import split_districts
from rampnet.coordinator.mpc import MPCConfig
from rampnet.coordinator.mpc.planning import Planner, RampReadings

RAMPNET = dict(horizon=4, target=15.0, ramp_queues=True, queue_limits=60.0, queue_penalty=5.0,
               queue_limits_where="reachable")  # fmt: skip


def _ramps(u: np.ndarray) -> RampReadings:
    return RampReadings(np.full(u.size, 10.0), u.copy())


@pytest.mark.parametrize("ramp_queues", [False, True])
def test_one_district_is_the_central_mpc(corridor8, ramp_queues) -> None:
    model, top, chains, meters, traj = corridor8
    config = MPCConfig(**RAMPNET) if ramp_queues else MPCConfig(horizon=4, target=15.0)
    split = split_districts(chains, meters, top, 1)
    district = DistrictMPC(model, config, split)
    central = Planner(model, config, linear=False)
    for t in range(6):
        x, u = traj.x[t], traj.u[t]
        ramps = _ramps(u) if ramp_queues else None
        step = district.plan(x, u, ramps, k=t, t_s=120.0 * t)
        plan = central.plan(x, u, ramps)
        assert step.ok and plan.rates_veh_h is not None
        assert np.allclose(step.rates_veh_h, plan.rates_veh_h, atol=1e-9)
        assert np.allclose(step.solver["x_pred"], plan.solver["x_pred"], atol=1e-9)
        assert step.solver["messages"] == 0 and step.solver["deliveries"] == 0
        assert step.solver["district_iterations"] == 1 and step.solver["converged"]


@pytest.mark.parametrize("scheme", ["jacobi", "gauss-seidel"])
@pytest.mark.parametrize("k", [2, 3])
def test_districts_exchange_boundary_predictions(corridor8, scheme, k) -> None:
    model, top, chains, meters, traj = corridor8
    config = MPCConfig(**RAMPNET)
    settings = DistrictSettings(scheme=scheme, iterations=4)
    district = DistrictMPC(model, config, split_districts(chains, meters, top, k, distance=4),
                           settings)  # fmt: skip
    publishing = sum(1 for c in district.coordinators if c.export_s or c.export_m)
    assert publishing == k
    for t in range(5):
        x, u = traj.x[t], traj.u[t]
        step = district.plan(x, u, _ramps(u), k=t, t_s=120.0 * t)
        s = step.solver
        assert step.ok and s["status"] in ("optimal", "max_iter", "stalled")
        assert np.all((step.rates_veh_h >= 200.0) & (step.rates_veh_h <= 1800.0))
        iterations = s["district_iterations"]
        assert 1 <= iterations <= 4
        assert s["messages"] == iterations * k
        # the cooperative models read 4 hops: with 3 districts of 8 stations every pair
        assert s["deliveries"] == iterations * {2: 2, 3: 6}[k]
        assert s["message_bytes"] > 100 * s["messages"]
        pct, veh = s["boundary_change_pct"], s["boundary_change_veh_h"]
        close = pct is not None and pct <= 0.5 and veh is not None and veh <= 20.0
        assert s["converged"] == close
        assert close or iterations == 4  # it stops early only once the predictions settled
        if t == 0:
            assert iterations >= 2  # nothing to compare the first predictions with
        assert len(s["x_pred"]) == 5 and len(s["x_pred"][0]) == 16
        assert s["latency_s"] <= s["solve_time_s"] + 1e-9


def test_more_iterations_bring_the_predictions_together(corridor8) -> None:
    model, top, chains, meters, traj = corridor8
    config = MPCConfig(**RAMPNET)
    split = split_districts(chains, meters, top, 2, distance=4)
    changes = []
    for iterations in (1, 6):
        settings = DistrictSettings(iterations=iterations, tolerance_pct=0.0, tolerance_veh_h=0.0)
        district = DistrictMPC(model, config, split, settings)
        for t in range(4):
            step = district.plan(traj.x[t], traj.u[t], _ramps(traj.u[t]), k=t)
        changes.append(step.solver["boundary_change_pct"])
    assert changes[1] < changes[0]


def test_the_cooperative_districts_plan_closer_to_the_central_mpc(corridor8) -> None:
    model, top, chains, meters, traj = corridor8
    config = MPCConfig(**RAMPNET)
    central = Planner(model, config, linear=False)
    gaps = {}
    for cooperative in (False, True):
        split = split_districts(chains, meters, top, 2, distance=4)
        district = DistrictMPC(model, config, split, DistrictSettings(cooperative=cooperative))
        central = Planner(model, config, linear=False)
        gap = []
        for t in range(8):
            x, u = traj.x[t], traj.u[t]
            gap.append(np.abs(district.plan(x, u, _ramps(u)).rates_veh_h
                              - central.plan(x, u, _ramps(u)).rates_veh_h).mean())  # fmt: skip
        gaps[cooperative] = float(np.mean(gap))
    assert gaps[True] < gaps[False]


def test_the_messages_pass_through_the_signing_codec(corridor8) -> None:
    model, top, chains, meters, traj = corridor8
    codec = Codec(bytes(range(32)))
    split = split_districts(chains, meters, top, 2, distance=4)
    district = DistrictMPC(model, MPCConfig(horizon=4, target=15.0), split, codec=codec)
    c = district.coordinators[0]
    district.plan(traj.x[0], traj.u[0])
    c.begin(traj.x[1], traj.u[1], None, np.zeros(c.model.n_register))
    result = c.solve(np.zeros(c.model.n_register))
    message = c.message(1, 240.0, 1, result)
    assert isinstance(message, BoundaryPrediction) and message.district == "D1"
    assert message.station_ids and set(message.station_ids) <= {"S1", "S2", "S3", "S4"}
    assert set(message.meter_ids) <= {"M1", "M2", "M3", "M4"}
    assert len(message.occupancy_pct) == 5 and len(message.input_veh_h) == 4
    assert codec.decode(codec.encode(message), BoundaryPrediction) == message


def test_a_bad_measurement_gives_no_plan_and_settings_are_checked(corridor8) -> None:
    model, top, chains, meters, traj = corridor8
    district = DistrictMPC(model, MPCConfig(**RAMPNET), split_districts(chains, meters, top, 2,
                                                                         distance=4))  # fmt: skip
    bad = traj.x[0].copy()
    bad[3] = np.nan
    step = district.plan(bad, traj.u[0], _ramps(traj.u[0]))
    assert not step.ok and step.solver["status"] == "rejected_input"
    assert not district.plan(traj.x[0], traj.u[0], None).ok  # the ramp-aware MPC needs ramps
    district.observe(traj.x[0], traj.u[0], _ramps(traj.u[0]))
    assert district.plan(traj.x[1], traj.u[1], _ramps(traj.u[1])).ok
    for bad_settings, match in [
        (dict(scheme="admm"), "scheme"),
        (dict(iterations=0), "iterations"),
        (dict(relaxation=1.5), "relaxation"),
        (dict(tolerance_pct=-1.0), "tolerance_pct"),
        (dict(cooperative="yes"), "cooperative"),
    ]:
        with pytest.raises(ConfigError, match=match):
            DistrictSettings(**bad_settings)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="beyond its boundary"):  # cooperative reads 2 x 2 hops
        DistrictMPC(model, MPCConfig(), split_districts(chains, meters, top, 2, distance=2))
