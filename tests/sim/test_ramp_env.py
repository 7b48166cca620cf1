"""The PettingZoo ParallelEnv: API tests, spaces, rewards, determinism across processes, the
residual action mode (a zero action is ALINEA) and the ``neighbours`` observation."""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

import numpy as np
import pytest
from gymnasium import spaces
from pettingzoo.test import api_test, parallel_api_test

from rampnet import sim
from rampnet.agents.baseline import alinea_baseline
from rampnet.common.errors import ConfigError, RateOutOfRangeError
from rampnet.networks import load_scenario
from rampnet.sim.observation import ObservationScales

SHORT = {"duration_s": 480, "burn_in_s": 120}


def test_parallel_api() -> None:
    env = sim.parallel_env("single", **SHORT)
    try:
        parallel_api_test(env, num_cycles=8)
    finally:
        env.close()


def test_aec_api() -> None:
    env = sim.env("corridor:2", **SHORT)
    try:
        api_test(env, num_cycles=8)
    finally:
        env.close()


def test_episode_spaces_rewards_and_infos() -> None:
    env = sim.parallel_env("corridor:2", reward="local_occupancy", **SHORT)
    try:
        obs, infos = env.reset(seed=4)
        assert env.agents == env.possible_agents == ["M1", "M2"]
        assert env.state().shape == env.state_space.shape == (12,)
        steps = 0
        while env.agents:
            actions = {a: np.array([1800.0 if steps == 0 else 250.0]) for a in env.agents}
            obs, rewards, terms, truncs, infos = env.step(actions)
            steps += 1
            for a in env.possible_agents:
                assert env.observation_space(a).contains(obs[a])
                assert rewards[a] == pytest.approx(-abs(infos[a]["occupancy_pct"] - 15.0))
                assert not terms[a]
            assert infos["M1"]["rate_veh_h"] == (1800.0 if steps == 1 else 250.0)
        assert steps == 4 and all(truncs.values()) and env.agents == []
    finally:
        env.close()


def test_out_of_box_actions_are_clipped_and_reported_nan_rejected() -> None:
    env = sim.parallel_env("single", **SHORT)
    try:
        env.reset(seed=1)
        _, _, _, _, infos = env.step({"M1": np.array([5000.0])})
        assert infos["M1"]["rate_veh_h"] == 1800.0 and infos["M1"]["action_clipped"]
        with pytest.raises(RateOutOfRangeError, match="NaN"):
            env.step({"M1": np.array([np.nan])})
        with pytest.raises(RateOutOfRangeError, match="no action"):
            env.step({})
        # a misspelled agent is named as unknown, not reported as M1's missing action
        with pytest.raises(RateOutOfRangeError, match=r"action for unknown agent\(s\) \['m1'\]; "
                           r"the agents are \['M1'\]; and no action for \['M1'\]"):  # fmt: skip
            env.step({"m1": np.array([600.0])})
        with pytest.raises(RateOutOfRangeError, match=r"unknown agent\(s\) \['M2'\]"):
            env.step({"M1": np.array([600.0]), "M2": np.array([600.0])})
    finally:
        env.close()


def test_unknown_reward_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="unknown reward 'speed'"):
        sim.parallel_env("single", reward="speed")


_TRAJECTORY = """
import json, sys
import numpy as np
from rampnet import sim
env = sim.parallel_env("single", duration_s=2520, burn_in_s=120)
obs, _ = env.reset(seed=int(sys.argv[1]))
rng = np.random.default_rng(0)
rows = []
while env.agents:
    obs, rew, _, _, info = env.step({a: [float(rng.uniform(200, 1800))] for a in env.agents})
    rows.append([float(x) for x in obs["M1"]] + [rew["M1"], info["M1"]["queue_veh"]])
env.close()
print(json.dumps(rows))
"""


def _trajectory(seed: int) -> list[list[float]]:
    out = subprocess.run(
        [sys.executable, "-c", _TRAJECTORY, str(seed)],
        capture_output=True, text=True, check=True, timeout=600,
    )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_same_seed_same_trajectory_different_seed_differs() -> None:
    a, b, c = _trajectory(11), _trajectory(11), _trajectory(12)
    assert len(a) == 21
    assert a == b
    assert a != c


_ALINEA_RUN = """
import json, sys
from rampnet.networks import load_scenario
from rampnet.sim.observation import ObservationScales
from rampnet.control.specs import ControllerSpec
from rampnet.control.episode import run_episode
scenario = load_scenario("single").with_control(duration_s=1800, burn_in_s=360)
result = run_episode(scenario, ControllerSpec.parse("alinea"), int(sys.argv[1]))
print(json.dumps([m.rate_veh_h.tolist() for m in result.measurements]))
"""


def test_zero_residual_reproduces_the_in_process_alinea_rate_for_rate() -> None:
    # the in-process ALINEA controller in its own process (libsumo: one SUMO per process)
    out = subprocess.run(
        [sys.executable, "-c", _ALINEA_RUN, "3"],
        capture_output=True, text=True, check=True, timeout=600,
    )  # fmt: skip
    alinea = np.array(json.loads(out.stdout.strip().splitlines()[-1]))[:, 0]
    scenario = load_scenario("single")
    env = sim.parallel_env(scenario, duration_s=1800, burn_in_s=360, action="residual",
                           baseline=alinea_baseline(scenario))  # fmt: skip
    try:
        assert env.action_space("M1") == spaces.Box(-1.0, 1.0, (1,), np.float32)
        _, infos = env.reset(seed=3)
        announced, applied = [infos["M1"]["alinea_rate_veh_h"]], []
        while env.agents:
            _, _, _, _, infos = env.step({"M1": np.zeros(1, dtype=np.float32)})
            applied.append(infos["M1"]["rate_veh_h"])
            announced.append(infos["M1"]["alinea_rate_veh_h"])
            assert not infos["M1"]["action_clipped"] and infos["M1"]["alinea_note"] is None
    finally:
        env.close()
    assert alinea[0] == 1800.0 and len(alinea) == 16  # the dark burn-in's last interval, 15 steps
    np.testing.assert_array_equal(applied, alinea[1:])  # every applied rate, exactly
    np.testing.assert_array_equal(announced[:-1], applied)  # each step ran the rate announced
    assert len(set(applied)) > 3 and min(applied) < 1800.0  # ALINEA metered: the test can fail


def test_residual_offsets_clip_and_local_tts_shares() -> None:
    scenario = load_scenario("single")
    env = sim.parallel_env(scenario, action="residual", residual_scale_veh_h=300.0,
                           baseline=alinea_baseline(scenario), reward="local_tts",
                           **SHORT)  # fmt: skip
    try:
        _, infos = env.reset(seed=5)
        for action in (0.5, -3.0, 1.0):
            base = infos["M1"]["alinea_rate_veh_h"]
            _, rewards, _, _, infos = env.step({"M1": np.array([action])})
            expected = min(max(base + 300.0 * max(action, -1.0), 200.0), 1800.0)
            assert infos["M1"]["rate_veh_h"] == pytest.approx(expected)
            assert infos["M1"]["action_clipped"] == (action == -3.0)
            assert rewards["M1"] == pytest.approx(-infos["M1"]["tts_veh_h"])  # one meter: all
        with pytest.raises(RateOutOfRangeError, match="NaN"):
            env.step({"M1": np.array([np.nan])})
    finally:
        env.close()


def test_parallel_api_residual_neighbours() -> None:
    scenario = load_scenario("corridor:2")
    env = sim.parallel_env(scenario, action="residual", observation="neighbours",
                           baseline=alinea_baseline(scenario), **SHORT)  # fmt: skip
    try:
        parallel_api_test(env, num_cycles=8)
    finally:
        env.close()


def test_neighbours_observation_on_a_corridor() -> None:
    env = sim.parallel_env("corridor:3", observation="neighbours", **SHORT)
    try:
        assert env.observation_space("M1").shape == (11,)
        obs, _ = env.reset(seed=2)
        scenario = env.scenario
        local = ObservationScales.for_scenario(scenario)  # the ``local`` layout
        station_of = [scenario.station_index(m.station) for m in scenario.meters]
        limit = [x.queue_limit_veh or 100.0 for x in scenario.meters]
        n, ids = len(scenario.stations), scenario.meter_ids
        for step in range(3):
            m = env.last_measurement
            assert m is not None
            for i, agent in enumerate(ids):
                s = station_of[i]
                expected = [
                    m.occupancy_pct[s - 1] / 100 if s > 0 else 0.0,
                    m.occupancy_pct[s + 1] / 100 if s + 1 < n else 0.0,
                    m.queue_veh[i - 1] / limit[i - 1] if i > 0 else 0.0,
                    m.queue_veh[i + 1] / limit[i + 1] if i + 1 < len(ids) else 0.0,
                    step / scenario.control.steps,
                ]
                np.testing.assert_allclose(obs[agent][6:], expected, rtol=1e-6)
                np.testing.assert_array_equal(obs[agent][:6], local.observations(m)[i])
                assert env.observation_space(agent).contains(obs[agent])
            obs, *_ = env.step({a: np.array([600.0 + 300.0 * i]) for i, a in enumerate(ids)})
    finally:
        env.close()


def test_action_and_observation_options_are_checked() -> None:
    scenario = load_scenario("single")
    baseline = alinea_baseline(scenario)
    cases: list[tuple[dict[str, Any], str]] = [
        ({"action": "offset"}, r"action must be one of \['rate', 'residual'\], got 'offset'"),
        ({"action": "residual", "residual_scale_veh_h": 0.0, "baseline": baseline},
         "action.residual_scale_veh_h must be > 0, got 0.0"),
        ({"action": "residual"}, "action='residual' needs baseline="),
        ({"baseline": baseline}, "baseline is for action='residual' only"),
        ({"observation": "global"}, r"observation must be one of \['local', 'neighbours'\]"),
        ({"action": "residual", "baseline": alinea_baseline(load_scenario("corridor:2"))},
         "baseline has 2 laws, scenario 'single' has 1 meters"),
    ]  # fmt: skip
    for options, message in cases:
        with pytest.raises(ConfigError, match=message):
            sim.parallel_env(scenario, **options)
