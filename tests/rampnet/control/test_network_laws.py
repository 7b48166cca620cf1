"""HERO and METALINE as planners: by hand on ``corridor:3``, and inside the coordinator.

``corridor:3``: the chain M1 -> M2 -> M3 (M1 upstream), meter i reading station S<i>, storage
36 veh each, T = 120 s (1 veh per interval is 30 veh/h), ô = 15 %, K_R = 70 veh/h/%.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rampnet.agents.agent_process import AgentCore
from rampnet.agents.law_spec import LawSpec
from rampnet.common.errors import ConfigError
from rampnet.common.rates import RateBounds
from rampnet.common.wire.protocol import NetworkState, RampMeasurement
from rampnet.control.network_laws import HeroPlanner, MetalinePlanner
from rampnet.control.specs import ControllerSpec, coordinator_planner
from rampnet.coordinator.config import CoordinatorConfig
from rampnet.coordinator.mpc.planning import RampReadings
from rampnet.coordinator.planner import LawOutcome
from rampnet.coordinator.process import CoordinatorCore
from rampnet.networks import load_scenario

APPLIED = np.array([1200.0, 900.0, 700.0])
OCCUPANCY = np.array([10.0, 13.0, 18.0])
# Queues on the ramp plus waiting to be inserted (veh), and the flows the stop lines served.
RAMPS = RampReadings(np.array([2.0, 13.0, 20.0]), np.array([1000.0, 900.0, 600.0]))


@pytest.fixture(scope="module")
def corridor():
    return load_scenario("corridor:3")


def test_hero_step_by_hand(corridor) -> None:
    planner = ControllerSpec.parse("hero").network_planner(corridor)
    assert isinstance(planner, HeroPlanner)
    outcome = planner.plan(OCCUPANCY, APPLIED, RAMPS)
    # First step, so demand = served flow.
    # M3: queue 20/36 = 0.56 >= 0.3 and 18 % >= 0.9 x 15 %: master. ALINEA 700 + 70 (15 - 18)
    #     = 490 over queue control (20 - 36) 30 + 600 = 120 -> 490.
    # M2: slave, and 13/36 = 0.36 >= 0.3 extends the cluster. ALINEA 900 + 70 x 2 = 1040,
    #     minimum queue (20/36) 36 = 20 veh: rate (13 - 20) 30 + 900 = 690, queue control
    #     (13 - 36) 30 + 900 = 210 -> max(210, min(1040, 690)) = 690.
    # M1: slave. ALINEA 1200 + 70 x 5 = 1550, minimum-queue rate (2 - 20) 30 + 1000 = 460.
    assert isinstance(outcome, LawOutcome)
    np.testing.assert_allclose(outcome.rates_veh_h, [460.0, 690.0, 490.0])
    assert outcome.sources == ("hero-slave", "hero-slave", "hero-master")
    assert outcome.notes[2] is not None and "became master" in outcome.notes[2]
    assert outcome.solver["status"] == "ok"
    assert "M2: recruited as slave of 'M3'" in str(outcome.solver["detail"])


def test_hero_without_ramp_readings_is_alinea_everywhere(corridor) -> None:
    planner = ControllerSpec.parse("hero").network_planner(corridor)
    outcome = planner.plan(OCCUPANCY, APPLIED)
    # No queue, no served flow: ALINEA alone, r + 70 (15 - o), and no one is recruited.
    np.testing.assert_allclose(outcome.rates_veh_h, [1550.0, 1040.0, 490.0])
    assert outcome.sources == ("local",) * 3
    assert all("ALINEA fallback" in note and "queue_veh=nan" in note for note in outcome.notes)


def test_a_bad_input_is_no_plan_naming_it(corridor) -> None:
    for label in ("hero", "metaline+q"):
        planner = ControllerSpec.parse(label).network_planner(corridor)
        outcome = planner.plan(OCCUPANCY[:2], APPLIED, RAMPS)
        assert outcome.rates_veh_h is None and outcome.solver["status"] == "rejected_input"
        assert "occupancies" in str(outcome.solver["message"])
        outcome = planner.plan(OCCUPANCY, np.array([1200.0, 900.0, 5000.0]), RAMPS)
        assert outcome.rates_veh_h is None and "5000" in str(outcome.solver["message"])


def test_metaline_queue_control_counts_the_vehicles_waiting_to_enter(corridor) -> None:
    planner = ControllerSpec.parse("metaline+q").network_planner(corridor)
    assert isinstance(planner, MetalinePlanner)
    # 30 veh on M1's ramp and 20 waiting to be inserted: 50 > 36 veh of storage.
    ramps = RampReadings(np.array([30.0 + 20.0, 0.0, 0.0]), np.full(3, 900.0))
    outcome = planner.plan(np.array([20.0, 15.0, 15.0]), np.full(3, 900.0), ramps)
    # METALINE M1: 900 + 70 (15 - 20) + 35 (15 - 15) = 550; queue control (50 - 36) 30 + 900
    # (first step: demand = the applied rate) = 1320.
    np.testing.assert_array_equal(outcome.rates_veh_h, [1320.0, 900.0, 900.0])
    assert outcome.sources == ("metaline",) * 3
    assert "queue override active" in str(outcome.notes[0])


def test_coordinator_planner_from_the_coordinators_config(corridor, tmp_path: Path) -> None:
    settings = tmp_path / "hero.toml"
    settings.write_text("max_slaves = 1\n")
    config = CoordinatorConfig(planner="hero", law_settings=settings)
    hero = coordinator_planner(corridor, config)
    assert isinstance(hero, HeroPlanner) and hero.hero.config.params.max_slaves == 1
    metaline = coordinator_planner(corridor, CoordinatorConfig(planner="metaline",
                                                               queue_override=True))  # fmt: skip
    assert isinstance(metaline, MetalinePlanner) and metaline.queue_controls is not None
    assert coordinator_planner(corridor, CoordinatorConfig(learn_online=True)) is None
    settings.write_text("slaves = 1\n")
    with pytest.raises(ConfigError, match="unknown setting.*'slaves'"):
        coordinator_planner(corridor, config)


def _state(k: int, queue: tuple[float, ...], backlog: tuple[float, ...]) -> NetworkState:
    return NetworkState(k=k, t_s=120.0 * (k + 5), sender="bridge",
                        occupancy_pct=tuple(OCCUPANCY), flow_veh_h=(4000.0,) * 3,
                        speed_m_s=(25.0,) * 3,
                        queue_veh=queue, rate_veh_h=tuple(APPLIED), backlog_veh=backlog,
                        served_veh_h=tuple(RAMPS.served_veh_h))  # fmt: skip


def test_the_coordinator_plans_hero_and_the_agents_apply_it(corridor, tmp_path: Path) -> None:
    config = CoordinatorConfig(planner="hero")
    core = CoordinatorCore(corridor, config, tmp_path, coordinator_planner(corridor, config))
    assert core.phase.value == "controlling"
    # The queues of RAMPS split into vehicles on the ramp and vehicles waiting to enter.
    plan = core.answer(_state(0, (1.0, 13.0, 15.0), (1.0, 0.0, 5.0))).plan
    assert plan.status == "ok" and plan.sources == ("hero-slave", "hero-slave", "hero-master")
    by_hand = ControllerSpec.parse("hero").network_planner(corridor).plan(OCCUPANCY, APPLIED, RAMPS)
    assert plan.rates_veh_h == tuple(by_hand.rates_veh_h)
    bounds = RateBounds(200.0, 1800.0)
    law = ControllerSpec.parse("hero").local_law
    assert law == LawSpec("alinea", queue_override=True)
    agent = AgentCore("M3", law.build(corridor, 2), bounds)
    agent.on_measurement(RampMeasurement(k=0, t_s=plan.t_s, sender="bridge", meter="M3",
                                         occupancy_pct=18.0, flow_veh_h=4000.0, queue_veh=15.0,
                                         rate_veh_h=700.0, activation_occupancy_pct=18.0,
                                         activation_flow_veh_h=4000.0))  # fmt: skip
    applied = agent.answer(agent.check_plan(plan))
    assert (applied.source, applied.rate_veh_h) == ("hero-master", plan.rates_veh_h[2])
    core.log_step(core.answer(_state(1, (1.0, 13.0, 15.0), (1.0, 0.0, 5.0))), 0.01)
    core.solve_log.close()
    log = pd.read_csv(tmp_path / "solve_log.csv")
    assert list(log.phase) == ["controlling"] and list(log.status) == ["ok"]
    assert not (tmp_path / "model.json").exists() and len(list((tmp_path / "data").iterdir()))


def test_the_coordinator_core_needs_the_planner_its_config_names(corridor, tmp_path) -> None:
    hero = coordinator_planner(corridor, CoordinatorConfig(planner="hero"))
    with pytest.raises(ConfigError, match="planner 'hero': give the network law"):
        CoordinatorCore(corridor, CoordinatorConfig(planner="hero"), tmp_path)
    with pytest.raises(ConfigError, match="planner 'mpc': the MPC is built from its model"):
        CoordinatorCore(corridor, CoordinatorConfig(learn_online=True), tmp_path, hero)
