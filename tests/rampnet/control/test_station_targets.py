"""Per-station targets (``target = "auto"``) reach ALINEA, the MPC and the agents."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from rampnet.common.errors import ConfigError, ModelError, ScenarioError
from rampnet.common.scenario import parse_scenario
from rampnet.control.episode import EpisodeResult, run_episode
from rampnet.control.specs import ControllerSpec
from rampnet.results.frames import timeseries_frame
from rampnet.sim.ramp_env import RampMeteringEnv
from rampnet.sim.rewards import make_reward


def _auto_scenario(scenario, **control):
    data = tomllib.loads(scenario.path.read_text())
    data.setdefault("control", {}).update(control)
    return parse_scenario(data, scenario.path)


@pytest.fixture
def model_with_target(single_models, tmp_path):
    _, models, _ = single_models
    doc = json.loads((models / "models" / "dmdc.json").read_text())
    assert doc["targets"] and doc["targets"][0]["station_id"] == "S1"
    doc["targets"][0]["target_pct"] = 21.5
    path = tmp_path / "dmdc_target.json"
    path.write_text(json.dumps(doc))
    return path


def test_alinea_and_mpc_use_the_saved_station_target(single_models, model_with_target) -> None:
    scenario, _, _ = single_models
    auto = _auto_scenario(scenario, target="auto", targets_file=str(model_with_target))
    law = ControllerSpec.parse("alinea").build(auto).laws[0]
    assert law.params.target_occupancy_pct == 21.5
    mpc = ControllerSpec.parse(f"dmd-mpc:{model_with_target}")
    np.testing.assert_array_equal(mpc.default_mpc_config(auto).target, [21.5])
    # An MPC without targets_file takes the targets saved with its own model.
    own = _auto_scenario(scenario, target="auto")
    np.testing.assert_array_equal(mpc.default_mpc_config(own).target, [21.5])
    fixed = ControllerSpec.parse("alinea").build(scenario).laws[0]
    assert fixed.params.target_occupancy_pct == 15.0


def test_auto_without_targets_is_a_clear_error(single_models, tmp_path) -> None:
    scenario, _, _ = single_models
    with pytest.raises(ModelError, match="no targets_file"):
        ControllerSpec.parse("alinea").build(_auto_scenario(scenario, target="auto"))
    with pytest.raises(ScenarioError, match='"fixed" or "auto"'):
        _auto_scenario(scenario, target="critical")


def test_metrics_time_series_and_env_reward_measure_from_the_tracked_targets(
    single_models, model_with_target
) -> None:
    scenario, _, _ = single_models
    auto = _auto_scenario(scenario, target="auto", targets_file=str(model_with_target))
    auto = auto.with_control(duration_s=480.0, burn_in_s=240.0)
    result = run_episode(auto, ControllerSpec.parse("alinea"), seed=1)
    np.testing.assert_array_equal(result.targets_pct, [21.5])
    occ = np.array([m.occupancy_pct[0] for m in result.measurements if m.k >= 0])
    assert occ.size == 4 and np.any(np.abs(occ - 15.0) != np.abs(occ - 21.5))
    assert result.metrics.occ_dev_pct[0] == pytest.approx(np.mean(np.abs(occ - 21.5)))
    ts = timeseries_frame([result])
    assert set(ts.loc[ts["element"] == "station", "target_pct"]) == {21.5}
    with pytest.raises(ConfigError, match='target = "auto" needs the per-station targets'):
        EpisodeResult("alinea", 1, auto, result.measurements)

    with pytest.raises(ConfigError, match="needs the per-station targets"):
        make_reward("local_occupancy", auto)
    make_reward("shared_tts", auto)  # measures no occupancy: needs no targets
    env = RampMeteringEnv(auto, reward="local_occupancy", targets_pct=[21.5])
    try:
        env.reset(seed=1)
        _, rewards, _, _, _ = env.step({a: 900.0 for a in env.agents})
        occupancy = env.last_measurement.occupancy_pct[0]
        assert rewards[env.possible_agents[0]] == pytest.approx(-abs(occupancy - 21.5))
    finally:
        env.close()


@pytest.fixture
def model_reads(monkeypatch):
    """Every read of a model or targets file in this process, by path (the one reader)."""
    from rampnet.coordinator.identification import model_io

    reads: list[str] = []
    real = model_io.read_model_file

    def counting(path, **kwargs):
        reads.append(str(path))
        return real(path, **kwargs)

    monkeypatch.setattr(model_io, "read_model_file", counting)
    return reads


@pytest.mark.parametrize("mpc", [False, True], ids=["alinea-targets-file", "dmd-mpc-own-model"])
def test_an_episode_reads_the_targets_once(single_models, model_with_target, model_reads, mpc):
    """One in-process run on `single` under target = "auto" reads its file once: the controller
    built resolves the targets and the result takes them from it; an MPC's one read of its
    model file gives the model, its targets and the preset's fits."""
    scenario, _, _ = single_models
    if mpc:
        auto = _auto_scenario(scenario, target="auto")
        spec = ControllerSpec.parse(f"dmd-mpc:{model_with_target}")
    else:
        auto = _auto_scenario(scenario, target="auto", targets_file=str(model_with_target))
        spec = ControllerSpec.parse("alinea")
    auto = auto.with_control(duration_s=240.0, burn_in_s=240.0)
    result = run_episode(auto, spec, seed=1)
    assert model_reads == [str(model_with_target)]
    np.testing.assert_array_equal(result.targets_pct, [21.5])


def test_given_targets_are_tracked_without_a_read(single_models, model_with_target, model_reads):
    scenario, _, _ = single_models
    auto = _auto_scenario(scenario, target="auto", targets_file=str(model_with_target))
    built = ControllerSpec.parse("alinea").build(auto, station_targets_pct=np.array([19.0]))
    assert model_reads == [] and built.laws[0].params.target_occupancy_pct == 19.0
    np.testing.assert_array_equal(built.station_targets_pct, [19.0])
    with pytest.raises(ConfigError, match=r"station_targets_pct has shape \(2,\)"):
        ControllerSpec.parse("alinea").build(auto, station_targets_pct=np.array([19.0, 20.0]))
    fixed = ControllerSpec.parse(f"dmd-mpc:{model_with_target}").build(scenario)
    assert fixed.station_targets_pct is None  # target = "fixed": the one ô
