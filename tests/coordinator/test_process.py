"""The coordinator without the bus: plan numbering no clock can make look old; its solve log."""

from __future__ import annotations

import time

import pandas as pd
import pytest

from rampnet.agents.agent_process import AgentCore
from rampnet.agents.laws import Alinea
from rampnet.common.errors import ProtocolError
from rampnet.common.rates import RateBounds
from rampnet.common.wire.protocol import NetworkState, RampMeasurement
from rampnet.coordinator.config import CoordinatorConfig
from rampnet.coordinator.process import CoordinatorCore
from rampnet.networks import load_scenario
from rampnet.networks.registry import MODELS_DIR

BOUNDS = RateBounds(200.0, 1800.0)


def state(k: int) -> NetworkState:
    return NetworkState(k=k, t_s=120.0 * (k + 4), sender="bridge", occupancy_pct=(20.0,),
                        flow_veh_h=(4000.0,), speed_m_s=(25.0,), queue_veh=(2.0,),
                        rate_veh_h=(900.0,),
                        backlog_veh=(0.0,), served_veh_h=(900.0,))  # fmt: skip


def measurement(k: int) -> RampMeasurement:
    return RampMeasurement(k=k, t_s=120.0 * (k + 4), sender="bridge", meter="M1",
                           occupancy_pct=20.0, flow_veh_h=4000.0, queue_veh=2.0,
                           rate_veh_h=900.0, activation_occupancy_pct=20.0,
                           activation_flow_veh_h=4000.0)  # fmt: skip


def test_plans_stay_fresh_when_the_clock_steps_back(tmp_path, monkeypatch) -> None:
    scenario = load_scenario("single")
    now = [1.9e9]  # wall clock (s since the epoch), stepped back below
    monkeypatch.setattr(time, "time", lambda: now[0])
    monkeypatch.setattr(time, "time_ns", lambda: int(now[0] * 1e9))
    config = CoordinatorConfig(kind="dmdc", learn_online=True, min_steps=100)
    agent = AgentCore("M1", Alinea(BOUNDS), BOUNDS)
    first = CoordinatorCore(scenario, config, tmp_path / "state")
    sent = []
    for k in (0, 1):
        agent.on_measurement(measurement(k))
        plan = first.answer(state(k)).plan
        assert agent.check_plan(plan) is plan
        agent.answer(plan)
        sent.append(plan)
    first.solve_log.close()

    # The coordinator dies, the host's clock is stepped back an hour, and it restarts.
    agent.coordinator_gone()
    now[0] -= 3600.0
    second = CoordinatorCore(scenario, config, tmp_path / "state")
    assert second.stamps.incarnation != first.stamps.incarnation
    agent.on_measurement(measurement(2))
    plan = second.answer(state(2)).plan
    assert plan.seq == 0 < sent[-1].seq
    assert agent.check_plan(plan) is plan  # accepted: nothing compared a clock
    agent.answer(plan)
    second.solve_log.close()

    # Replays of either incarnation's plans are still refused.
    for old in (*sent, plan):
        with pytest.raises(ProtocolError) as info:
            agent.check_plan(old)
        assert info.value.reason == "replay"


def test_the_solve_log_names_the_meters_the_wait_rows_bind(tmp_path) -> None:
    # glendale's shipped model in the rampnet preset (wait rows on by default); one long queue.
    glendale = load_scenario("glendale")
    config = CoordinatorConfig(model_path=MODELS_DIR / "glendale_sindyc.json")
    core = CoordinatorCore(glendale, config, tmp_path / "state")
    n, m = len(glendale.station_ids), len(glendale.meter_ids)
    queues = (5.0, 5.0, 60.0, 5.0, 5.0, 5.0)
    answer = core.answer(NetworkState(k=0, t_s=1920.0, sender="bridge", occupancy_pct=(18.0,) * n,
                                      flow_veh_h=(5000.0,) * n, speed_m_s=(20.0,) * n,
                                      queue_veh=queues, rate_veh_h=(600.0,) * m,
                                      backlog_veh=(0.0,) * m,
                                      served_veh_h=(600.0,) * m))  # fmt: skip
    assert answer.plan.status == "ok"
    core.log_step(answer, 0.01)
    core.solve_log.close()
    row = pd.read_csv(tmp_path / "state" / "solve_log.csv", keep_default_na=False).iloc[0]
    for name in ("wait_on", "wait_active", "wait_violated", "wait_soft"):
        named = [m for m, on in zip(glendale.meter_ids, answer.solver[name], strict=True) if on]
        assert row[name] == ";".join(named), name
    assert row["wait_on"]  # some meter's rows apply
    assert set(str(row["wait_active"]).split(";")) - {""} <= set(row["wait_on"].split(";"))
    assert float(row["wait_over_veh"]) == pytest.approx(answer.solver["wait_over_veh"])
