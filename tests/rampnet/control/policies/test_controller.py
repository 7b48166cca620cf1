"""The ``policy:PATH`` controller: loading, errors, observations as the env builds them, clips."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pandas as pd
import pytest

from rampnet import sim
from rampnet.common.errors import ConfigError
from rampnet.common.scenario import Scenario
from rampnet.compare.run import run_comparison
from rampnet.control.policies.controller import (
    PolicyController,
    PolicySettings,
    load_policy,
    rate_from_action,
    settings_path,
)
from rampnet.control.specs import ControllerSpec, parse_controllers
from rampnet.networks import load_scenario
from rampnet.sim.measurement import IntervalMeasurement
from rampnet.sim.observation import ObservationScales, agent_observation_space
from tests.rampnet.policy_files import save_policy


def _residual_policy(folder: Path, observation: str = "neighbours", scale: float = 400.0) -> Path:
    """A residual policy whose mean is 0, with its settings file."""
    folder.mkdir(parents=True, exist_ok=True)
    path = save_policy(folder / "policy.zip", agent_observation_space(observation),
                        zero_mean=True)  # fmt: skip
    PolicySettings("residual", scale, observation, "local_tts", "single").write(settings_path(path))
    return path


@pytest.fixture(scope="module")
def policy_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return save_policy(tmp_path_factory.mktemp("policy") / "policy.zip", agent_observation_space())


@pytest.fixture(scope="module")
def reset() -> tuple[Scenario, dict[str, np.ndarray], IntervalMeasurement]:
    """``corridor:2`` after one reset: the scenario, the env's observations and measurement."""
    scenario = load_scenario("corridor:2").with_control(duration_s=240, burn_in_s=240)
    env = sim.parallel_env(scenario)
    try:
        obs, _ = env.reset(seed=3)
        assert env.last_measurement is not None
        return scenario, obs, env.last_measurement
    finally:
        env.close()


def test_rate_from_action_maps_the_box_onto_the_bounds() -> None:
    np.testing.assert_allclose(rate_from_action(np.array([-1.0, 0.0, 1.0, 2.0]), -1, 1, 200, 1800),
                               [200.0, 1000.0, 1800.0, 2600.0])  # fmt: skip


def test_spec_parse_and_errors(policy_file: Path, tmp_path: Path) -> None:
    spec = ControllerSpec.parse(f"policy:{policy_file}")
    assert spec.law == "policy" and spec.model_path == policy_file and not spec.is_mpc
    for bad in ["policy", f"policy:{tmp_path / 'missing.zip'}", f"policy:{policy_file}+q"]:
        with pytest.raises(ConfigError, match="needs an existing policy"):
            ControllerSpec.parse(bad)


def test_bad_files_and_missing_extra(
    policy_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    junk = tmp_path / "junk.zip"
    junk.write_text("not a zip")
    with pytest.raises(ConfigError, match="not a Stable-Baselines3 PPO policy"):
        load_policy(junk)
    wrong = save_policy(tmp_path / "wrong.zip", gymnasium.spaces.Box(0, 1, shape=(4,)))
    with pytest.raises(ConfigError, match="observes"):
        load_policy(wrong)
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    with pytest.raises(ConfigError, match="marl extra"):
        load_policy(policy_file)


def test_observations_are_the_envs_and_rates_the_policys(policy_file: Path, reset) -> None:
    scenario, obs, measurement = reset
    scales = ObservationScales.for_scenario(scenario)  # read from the files, not the world
    np.testing.assert_array_equal(scales.observations(measurement),
                                  np.stack([obs[a] for a in scenario.meter_ids]))  # fmt: skip
    controller = PolicyController(scenario, policy_file)
    decision = controller.decide(measurement)
    assert decision.sources == ("policy", "policy")
    # the policy's deterministic actions in [-1, 1] mapped onto [200, 1800] veh/h, then clipped
    model = load_policy(policy_file)
    actions, _ = model.predict(scales.observations(measurement), deterministic=True)
    by_hand = np.clip(200.0 + (actions.ravel() + 1.0) / 2.0 * 1600.0, 200.0, 1800.0)
    np.testing.assert_allclose(decision.rates_veh_h, by_hand, rtol=1e-6)
    again = controller.decide(measurement)  # deterministic
    np.testing.assert_array_equal(again.rates_veh_h, decision.rates_veh_h)


def test_clipped_rates_are_reported(
    policy_file: Path, reset, monkeypatch: pytest.MonkeyPatch
) -> None:
    scenario, _, measurement = reset
    controller = PolicyController(scenario, policy_file)
    monkeypatch.setattr(controller, "actions", lambda obs: np.array([3.0, 0.0]))
    decision = controller.decide(measurement)
    np.testing.assert_allclose(decision.rates_veh_h, [1800.0, 1000.0])
    assert decision.notes == (("M1", "policy rate 3400.0 veh/h clipped to 1800 veh/h"),)


def test_settings_file_round_trip_defaults_and_errors(tmp_path: Path) -> None:
    path = tmp_path / "policy.zip"
    assert settings_path(path) == tmp_path / "policy.json"
    assert PolicySettings.read(path) == PolicySettings("rate", 400.0, "local", None, None)
    settings = PolicySettings("residual", 250.0, "neighbours", "local_tts", "corridor:3")
    settings.write(settings_path(path))
    assert json.loads((tmp_path / "policy.json").read_text()) == {
        "action": "residual", "residual_scale_veh_h": 250.0, "observation": "neighbours",
        "reward": "local_tts", "scenario": "corridor:3",
    }  # fmt: skip
    assert PolicySettings.read(path) == settings
    for table, message in [
        ({"action": "offset"}, r"action must be one of \['rate', 'residual'\], got 'offset'"),
        (
            {"action": "residual", "residual_scale_veh_h": 0},
            "action.residual_scale_veh_h must be > 0, got 0.0",
        ),
        ({"observation": "global"}, "observation must be one of .*got 'global'"),
        ({"reward": "speed"}, "reward must be one of .*got 'speed'"),
        ({"reward": ["shared_tts"]}, r"reward must be one of .*got \['shared_tts'\]"),
        ({"scale": 3}, r"unknown key\(s\) \['scale'\]"),
    ]:
        (tmp_path / "policy.json").write_text(json.dumps(table))
        with pytest.raises(ConfigError, match="policy settings .*policy.json.*: " + message):
            PolicySettings.read(path)
    (tmp_path / "policy.json").write_text("{not json")
    with pytest.raises(ConfigError, match="cannot be read"):
        PolicySettings.read(path)


def test_spaces_must_fit_the_settings(tmp_path: Path) -> None:
    local = save_policy(tmp_path / "local.zip", agent_observation_space())
    PolicySettings(observation="neighbours").write(settings_path(local))
    with pytest.raises(ConfigError, match="observes .*observation 'neighbours'"):
        load_policy(local)
    wide = save_policy(tmp_path / "open.zip", agent_observation_space("neighbours"), low=-2.0,
                        high=0.0)  # fmt: skip
    PolicySettings("residual", observation="neighbours").write(settings_path(wide))
    with pytest.raises(ConfigError, match="is a residual policy .* acts in Box"):
        load_policy(wide)
    PolicySettings("rate", observation="neighbours").write(settings_path(wide))
    assert load_policy(wide).observation_space.shape == (11,)


def _busier(measurement: IntervalMeasurement) -> IntervalMeasurement:
    """The same interval with 8 % more occupancy everywhere and metered rates (900, 1200 veh/h):
    ALINEA lowers both rates from there."""
    return dataclasses.replace(measurement, occupancy_pct=measurement.occupancy_pct + 8.0,
                               rate_veh_h=np.array([900.0, 1200.0]))  # fmt: skip


def test_zero_residual_policy_decides_alineas_rates(reset, tmp_path: Path) -> None:
    scenario, _, measurement = reset  # corridor:2 after the burn-in: ALINEA meters from r_max
    controller = PolicyController(scenario, _residual_policy(tmp_path / "zero"))
    alinea = ControllerSpec.parse("alinea").build(scenario)
    for m in (measurement, _busier(measurement)):
        decision, expected = controller.decide(m), alinea.decide(m)
        np.testing.assert_array_equal(decision.rates_veh_h, expected.rates_veh_h)
        assert decision.sources == ("policy", "policy") and decision.notes == ()
    assert (expected.rates_veh_h < [900.0, 1200.0]).all()  # ALINEA acted: the test can fail
    scales = ObservationScales.for_scenario(scenario, observation="neighbours")
    np.testing.assert_array_equal(controller.actions(scales.observations(measurement)), [0, 0])


def test_residual_actions_are_added_to_alinea_and_clipped_with_a_note(
    reset, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    scenario, _, measurement = reset
    controller = PolicyController(scenario, _residual_policy(tmp_path / "r", "local", 300.0))
    busier = _busier(measurement)
    alinea = ControllerSpec.parse("alinea").build(scenario).decide(busier).rates_veh_h
    monkeypatch.setattr(controller, "actions", lambda obs: np.array([3.0, -0.5]))
    decision = controller.decide(busier)
    expected = np.clip(alinea + np.array([300.0, -150.0]), 200.0, 1800.0)
    np.testing.assert_allclose(decision.rates_veh_h, expected)
    assert decision.notes == (("M1", "policy residual 3.000 clipped to 1"),)


def test_zero_residual_policy_is_alinea_in_compare(tmp_path: Path) -> None:
    scenario = load_scenario("single").with_control(duration_s=1200, burn_in_s=360)
    path = _residual_policy(tmp_path / "zero")
    specs = parse_controllers(f"alinea,policy:{path}")
    output = run_comparison(scenario, specs, [2], tmp_path / "cmp", progress=False)
    assert not output.failures
    ts = pd.read_parquet(tmp_path / "cmp" / "timeseries.parquet")
    meters = ts[(ts["element"] == "meter") & (ts["k"] >= 0)]
    alinea = meters[meters["controller"] == "alinea"].set_index("k")
    policy = meters[meters["controller"] == specs[1].label].set_index("k")
    assert len(alinea) == len(policy) == 10 and set(policy["source"]) == {"policy"}
    np.testing.assert_array_equal(policy["rate_veh_h"], alinea["rate_veh_h"])
    assert alinea["rate_veh_h"].nunique() > 1  # ALINEA moved the rate: the comparison can fail
