"""An agent's decisions without the bus: local law, plan checks, replay and staleness."""

from __future__ import annotations

from pathlib import Path

import pytest

from rampnet.agents.agent_process import AgentConfig, AgentCore
from rampnet.agents.laws import Alinea
from rampnet.agents.state_law import StateDecision
from rampnet.common.activation import ActivationSettings, MeterActivation
from rampnet.common.errors import ConfigError, ProtocolError
from rampnet.common.rates import RateBounds
from rampnet.common.wire.protocol import Plan, RampMeasurement

BOUNDS = RateBounds(200.0, 1800.0)


def core() -> AgentCore:
    return AgentCore("M1", Alinea(BOUNDS), BOUNDS)


def meas(
    k: int,
    occ: float = 20.0,
    rate: float = 1000.0,
    meter: str = "M1",
    zone_occ: float | None = None,
    zone_flow: float | None = None,
) -> RampMeasurement:
    """A measurement; the zone's readings are the meter's own station's unless given."""
    return RampMeasurement(
        k=k,
        t_s=120.0 * (k + 10),
        sender="bridge",
        meter=meter,
        occupancy_pct=occ,
        flow_veh_h=4000.0,
        queue_veh=3.0,
        rate_veh_h=rate,
        activation_occupancy_pct=occ if zone_occ is None else zone_occ,
        activation_flow_veh_h=4000.0 if zone_flow is None else zone_flow,
    )


def plan(
    k: int,
    seq: int,
    rate: float = 700.0,
    status: str = "ok",
    incarnation: str = "a1",
    sources: tuple[str, str] = ("mpc", "mpc"),
) -> Plan:
    rates = (rate, 900.0) if status == "ok" else ()
    sources = sources if status == "ok" else ()
    return Plan(
        k=k,
        t_s=0.0,
        sender="coordinator",
        incarnation=incarnation,
        seq=seq,
        status=status,
        meter_ids=("M1", "M2"),
        rates_veh_h=rates,
        detail="test",
        sources=sources,
    )


def test_local_rate_is_alinea_from_the_applied_rate() -> None:
    agent = core()
    local = agent.on_measurement(meas(0, occ=20.0, rate=1000.0))
    assert local.rate_veh_h == pytest.approx(1000.0 + 70.0 * (15.0 - 20.0))
    applied = agent.answer(None)
    assert (applied.source, applied.rate_veh_h, applied.k) == ("local", 650.0, 0)
    assert not agent.open


def test_a_valid_fresh_plan_is_applied() -> None:
    agent = core()
    agent.on_measurement(meas(0))
    accepted = agent.check_plan(plan(0, seq=5, rate=444.0))
    applied = agent.answer(accepted, plan_wait_s=0.01)
    assert (applied.source, applied.rate_veh_h, applied.plan_wait_s) == ("mpc", 444.0, 0.01)
    assert agent.stats.sources == {"mpc": 1}


def test_the_agent_reports_the_law_its_plan_names_for_its_meter() -> None:
    agent = core()
    for k, sources in enumerate([("hero-slave", "hero-master"), ("metaline", "mpc")]):
        agent.on_measurement(meas(k))
        applied = agent.answer(agent.check_plan(plan(k, seq=k, sources=sources)))
        assert (applied.source, applied.rate_veh_h) == (sources[0], 700.0)
    agent.on_measurement(meas(2))
    assert agent.answer(None).source == "local"
    assert agent.stats.sources == {"hero-slave": 1, "metaline": 1, "local": 1}


def test_replayed_stale_and_out_of_range_plans_are_refused() -> None:
    agent = core()
    agent.on_measurement(meas(0))
    agent.answer(agent.check_plan(plan(0, seq=5)))
    agent.on_measurement(meas(1))
    with pytest.raises(ProtocolError) as info:
        agent.check_plan(plan(1, seq=5))  # same sequence number again: a replay
    assert info.value.reason == "replay"
    with pytest.raises(ProtocolError) as info:
        agent.check_plan(plan(0, seq=6))  # the previous step's plan, late
    assert info.value.reason == "stale"
    assert agent.stats.late_plans == 1
    with pytest.raises(ProtocolError) as info:
        agent.check_plan(plan(1, seq=7, rate=5000.0))
    assert info.value.reason == "range"
    agent_plan = agent.check_plan(plan(1, seq=8, rate=1800.0))
    assert agent.answer(agent_plan).rate_veh_h == 1800.0


def test_a_restarted_coordinator_takes_over_only_after_the_old_one_went_away() -> None:
    agent = core()
    agent.on_measurement(meas(0))
    agent.answer(agent.check_plan(plan(0, seq=40, incarnation="old")))
    agent.on_measurement(meas(1))
    # Another incarnation while the one followed is up: an earlier run's plan, say.
    with pytest.raises(ProtocolError, match="still up") as info:
        agent.check_plan(plan(1, seq=0, incarnation="new"))
    assert info.value.reason == "replay"
    agent.coordinator_gone()
    # Its sequence starts again from 0, far below the old one's: accepted all the same.
    assert agent.answer(agent.check_plan(plan(1, seq=0, incarnation="new"))).source == "mpc"
    agent.on_measurement(meas(2))
    agent.coordinator_gone()  # the new one restarts again: the old one stays replaced
    with pytest.raises(ProtocolError, match="replaced") as info:
        agent.check_plan(plan(2, seq=41, incarnation="old"))
    assert info.value.reason == "replay"
    # A third incarnation must plan a step after the last accepted plan's (step 1).
    with pytest.raises(ProtocolError, match="not after") as info:
        agent.check_plan(plan(1, seq=0, incarnation="third"))
    assert info.value.reason == "replay"
    assert agent.check_plan(plan(2, seq=0, incarnation="third")) is not None


def test_a_plan_without_this_meter_or_a_no_plan_falls_back() -> None:
    agent = core()
    agent.on_measurement(meas(0))
    other = Plan(
        k=0,
        t_s=0.0,
        sender="coordinator",
        incarnation="a1",
        seq=1,
        status="ok",
        meter_ids=("M2",),
        rates_veh_h=(900.0,),
        sources=("mpc",),
    )
    with pytest.raises(ProtocolError) as info:
        agent.check_plan(other)
    assert info.value.reason == "meter"
    no_plan = agent.check_plan(plan(0, seq=2, status="no_plan"))
    applied = agent.answer(no_plan)
    assert applied.source == "local" and "test" in applied.note


def test_a_plan_that_arrives_before_its_measurement_is_kept() -> None:
    agent = core()
    agent.on_measurement(meas(0))
    agent.answer(None)
    assert agent.check_plan(plan(1, seq=3, rate=321.0)) is None  # step 1 not measured yet
    agent.on_measurement(meas(1))
    early = agent.early_plan()
    assert agent.answer(early).rate_veh_h == 321.0


def test_bad_measurements_are_refused_without_touching_the_law() -> None:
    agent = core()
    for bad, reason in [(meas(0, meter="M2"), "meter"), (meas(0, rate=5000.0), "range")]:
        with pytest.raises(ProtocolError) as info:
            agent.on_measurement(bad)
        assert info.value.reason == reason
    agent.on_measurement(meas(4))
    agent.answer(None)
    with pytest.raises(ProtocolError) as info:
        agent.on_measurement(meas(3))
    assert info.value.reason == "stale"
    with pytest.raises(RuntimeError, match="before any measurement"):
        core().answer(None)


def test_a_state_law_rate_is_applied_with_its_source_and_note() -> None:
    c = core()
    c.on_measurement(meas(0))
    applied = c.answer(None, 0.02, decided=StateDecision(812.5, "policy", "clipped"))
    assert (applied.rate_veh_h, applied.source, applied.note) == (812.5, "policy", "clipped")
    assert c.stats.sources["policy"] == 1 and c.stats.plan_wait_s == [0.02]
    c.on_measurement(meas(1))
    fallback = c.answer(None, why="no network state before the deadline")
    assert fallback.source == "local" and fallback.rate_veh_h == c.local.rate_veh_h
    assert "no network state" in fallback.note


def test_a_policy_agent_takes_no_plans() -> None:
    with pytest.raises(ConfigError, match="takes no coordinator plans"):
        AgentConfig("M1", policy_path=Path("policy.zip"))
    assert AgentConfig("M1", expect_plans=False, policy_path=Path("policy.zip")).policy_path


def _switched(settings: ActivationSettings) -> AgentCore:
    return AgentCore("M1", Alinea(BOUNDS), BOUNDS, activation=MeterActivation(settings))


def test_the_zone_reading_switches_the_meter_on_while_its_own_station_is_low() -> None:
    """The wave from downstream: the next station reads 29.4 % while the meter's own reads
    10.9 %; the agent switches on from the measurement's zone reading, not its own."""
    agent = _switched(ActivationSettings("occupancy", on=12.0, off=8.0))
    agent.on_measurement(meas(0, occ=10.9))  # no zone beyond its station: dark
    first = agent.answer(None)
    assert (first.source, first.rate_veh_h) == ("dark", BOUNDS.r_max_veh_h)
    local = agent.on_measurement(meas(1, occ=10.9, rate=1000.0, zone_occ=29.4))
    applied = agent.answer(None)
    assert agent.active and (applied.source, applied.rate_veh_h) == ("local", local.rate_veh_h)
    assert local.rate_veh_h == pytest.approx(1000.0 + 70.0 * (15.0 - 10.9))  # ALINEA: own station
    agent.on_measurement(meas(2, occ=7.0, rate=1800.0, zone_occ=9.0))  # zone still >= off
    assert agent.answer(None).source == "local"
    agent.on_measurement(meas(3, occ=7.0, rate=1800.0, zone_occ=7.5))  # zone below off: dark
    assert agent.answer(None).source == "dark"


def test_flow_activation_reads_the_zones_flow() -> None:
    agent = _switched(ActivationSettings("flow", on=5000.0, off=3000.0))
    agent.on_measurement(meas(0, zone_flow=4999.0))
    assert agent.answer(None).source == "dark"
    agent.on_measurement(meas(1, rate=1800.0, zone_flow=5000.0))  # its own station: 4000 veh/h
    assert agent.answer(None).source == "local"
