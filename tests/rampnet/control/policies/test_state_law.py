"""A policy as an agent's law: the network state as the policy observes it."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from rampnet.agents.law_spec import LawSpec
from rampnet.agents.laws import LocalMeasurement
from rampnet.common.errors import ConfigError, ProtocolError
from rampnet.common.wire.protocol import NetworkState
from rampnet.control.policies.controller import PolicySettings, settings_path
from rampnet.control.policies.state_law import PolicyStateLaw, StateReading
from rampnet.networks import load_scenario
from rampnet.sim.observation import agent_observation_space
from tests.rampnet.policy_files import save_policy

pytest.importorskip("stable_baselines3")

SCENARIO = load_scenario("corridor:3")
STATE = NetworkState(k=4, t_s=1080.0, sender="bridge", occupancy_pct=(12.0, 21.5, 30.0),
                     flow_veh_h=(5200.0, 6100.0, 4000.0), speed_m_s=(27.0, None, 9.5),
                     queue_veh=(3.0, 12.0, 40.0), rate_veh_h=(1200.0, 900.0, 450.0),
                     backlog_veh=(0.0, 2.0, 15.0), served_veh_h=(1100.0, 880.0, 450.0))  # fmt: skip


def _zero_residual(folder: Path) -> Path:
    folder.mkdir()
    path = save_policy(folder / "policy.zip", agent_observation_space("neighbours"), zero_mean=True)
    PolicySettings("residual", 400.0, "neighbours").write(settings_path(path))
    return path


def test_an_untrained_residual_policy_agent_applies_its_alinea_rate(tmp_path: Path) -> None:
    path = _zero_residual(tmp_path / "zero")
    for i, meter in enumerate(SCENARIO.meters):
        decided = PolicyStateLaw(SCENARIO, path, meter.id).decide(STATE)
        s = SCENARIO.station_index(meter.station)
        local = (
            LawSpec("alinea")
            .build(SCENARIO, i)
            .decide(
                LocalMeasurement(STATE.occupancy_pct[s], STATE.flow_veh_h[s], STATE.queue_veh[i]),
                STATE.rate_veh_h[i],
            )
        )
        assert decided.source == "policy"
        assert decided.rate_veh_h == pytest.approx(local.rate_veh_h, abs=1e-9), meter.id


def test_a_state_that_does_not_fit_the_scenario_is_named(tmp_path: Path) -> None:
    law = PolicyStateLaw(SCENARIO, _zero_residual(tmp_path / "zero"), "M2")
    short = dataclasses.replace(STATE, speed_m_s=(27.0,))
    with pytest.raises(ProtocolError, match="step 4: speed_m_s has 1 entries.*3 stations"):
        law.decide(short)
    reading = StateReading.of(STATE, SCENARIO)
    assert reading.speed_m_s[1] != reading.speed_m_s[1]  # no reading: NaN, as the world gives
    with pytest.raises(ConfigError, match="meter 'M9' is not in scenario"):
        PolicyStateLaw(SCENARIO, tmp_path / "zero" / "policy.zip", "M9")
