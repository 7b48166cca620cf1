"""The coordinator without the bus: plan numbering that no clock can make look old."""

from __future__ import annotations

import time

import pytest

from rampnet.agents.agent_process import AgentCore
from rampnet.agents.laws import Alinea
from rampnet.common.errors import ProtocolError
from rampnet.common.rates import RateBounds
from rampnet.common.wire.protocol import NetworkState, RampMeasurement
from rampnet.coordinator.config import CoordinatorConfig
from rampnet.coordinator.process import CoordinatorCore
from rampnet.networks import load_scenario

BOUNDS = RateBounds(200.0, 1800.0)


def state(k: int) -> NetworkState:
    return NetworkState(k=k, t_s=120.0 * (k + 4), sender="bridge", occupancy_pct=(20.0,),
                        flow_veh_h=(4000.0,), speed_m_s=(25.0,), queue_veh=(2.0,),
                        rate_veh_h=(900.0,),
                        backlog_veh=(0.0,), served_veh_h=(900.0,))  # fmt: skip


def measurement(k: int) -> RampMeasurement:
    return RampMeasurement(k=k, t_s=120.0 * (k + 4), sender="bridge", meter="M1",
                           occupancy_pct=20.0, flow_veh_h=4000.0, queue_veh=2.0,
                           rate_veh_h=900.0)  # fmt: skip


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
