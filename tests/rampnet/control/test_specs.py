"""The network-law controller specs (``hero``, ``metaline``): parsing and what they build."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from rampnet.common.errors import ConfigError
from rampnet.control.specs import ControllerSpec
from rampnet.control.step_controllers import HeroController, MetalineController
from rampnet.networks import load_scenario


@pytest.fixture(scope="module")
def corridor():
    return load_scenario("corridor:3")


def test_parse() -> None:
    hero = ControllerSpec.parse("hero")
    assert hero.is_network_law and not hero.is_mpc and hero.settings_path is None
    assert hero.uses_coordinator and not ControllerSpec.parse("alinea+q").uses_coordinator
    # The agents' fallback: HERO's own per-ramp layer is ALINEA with queue control.
    assert hero.local_law.label == "alinea+q"
    assert ControllerSpec.parse("metaline").local_law.label == "alinea"
    assert ControllerSpec.parse("metaline+q").queue_override
    assert ControllerSpec.parse("metaline+q").local_law.label == "alinea+q"
    for bad, message in [
        ("hero+q", "HERO takes no '\\+q'"),
        ("hero:missing.toml", "settings file 'missing.toml' does not exist"),
    ]:
        with pytest.raises(ConfigError, match=message):
            ControllerSpec.parse(bad)


def test_hero_build(corridor, tmp_path: Path) -> None:
    controller = ControllerSpec.parse("hero").build(corridor)
    assert isinstance(controller, HeroController)
    config = controller.hero.config
    assert config.chains == ((0, 1, 2),)
    assert config.queue_limit_veh == (36.0,) * 3 and config.target_occupancy_pct == (15.0,) * 3
    assert config.interval_s == 120.0 and config.params.activation_queue_share == 0.3
    settings = tmp_path / "hero.toml"
    settings.write_text("activation_queue_share = 0.5\nmax_slaves = 1\n")
    tuned = ControllerSpec.parse(f"hero:{settings}").build(corridor).hero.config.params
    assert (tuned.activation_queue_share, tuned.max_slaves) == (0.5, 1)
    settings.write_text("activation_share = 0.5\n")
    with pytest.raises(ConfigError, match="unknown setting.*activation_share.*valid"):
        ControllerSpec.parse(f"hero:{settings}").build(corridor)


def test_hero_needs_every_storage(corridor, tmp_path: Path) -> None:
    from rampnet.launch.config import LaunchConfig
    from rampnet.launch.run import launch

    meters = list(corridor.meters)
    meters[2] = dataclasses.replace(meters[2], queue_limit_veh=None)
    scenario = dataclasses.replace(corridor, meters=tuple(meters))
    with pytest.raises(ConfigError, match="meter 'M3' has no queue_limit_veh"):
        ControllerSpec.parse("hero").build(scenario)
    with pytest.raises(ConfigError, match="meter 'M3' has no queue_limit_veh"):
        launch(scenario, LaunchConfig(ControllerSpec.parse("hero")), tmp_path / "run")
    assert not (tmp_path / "run").exists()  # refused before any process started


def test_metaline_build(corridor, tmp_path: Path) -> None:
    controller = ControllerSpec.parse("metaline").build(corridor)
    assert isinstance(controller, MetalineController)
    gains = controller.metaline.config.gains
    # default design on the corridor's station chain S1 -> S2 -> S3
    np.testing.assert_array_equal(gains.k1, np.diag([35.0] * 3))
    np.testing.assert_array_equal(gains.k2, [[70, 35, 0], [0, 70, 35], [0, 0, 70]])
    design = tmp_path / "design.toml"
    design.write_text("coupling = 0.25\ncoupling_hops = 2\n")
    k2 = ControllerSpec.parse(f"metaline:{design}").build(corridor).metaline.config.gains.k2
    np.testing.assert_array_equal(k2[0], [70, 17.5, 4.375])
    matrices = tmp_path / "gains.toml"
    matrices.write_text(
        "k1 = [[0, 0, 0], [0, 0, 0], [0, 0, 0]]\nk2 = [[50, 0, 0], [0, 50, 0], [0, 0, 50]]\n"
    )
    given = ControllerSpec.parse(f"metaline:{matrices}").build(corridor).metaline.config.gains
    np.testing.assert_array_equal(given.k2, np.diag([50.0] * 3))
    matrices.write_text("k1 = [[0, 0, 0]]\nk2 = [[50, 0, 0]]\ncoupling = 0.5\n")
    with pytest.raises(ConfigError, match="unknown keys \\['coupling'\\]"):
        ControllerSpec.parse(f"metaline:{matrices}").build(corridor)


def test_launch_settings_of_a_network_law() -> None:
    from rampnet.launch.config import LaunchConfig
    from rampnet.launch.fault_plan import FaultPlan

    hero = ControllerSpec.parse("hero")
    with pytest.raises(ConfigError, match="--learn-online needs an MPC controller; 'hero'"):
        LaunchConfig(hero, learn_online=True)
    faults = FaultPlan.parse(["kill-coordinator@3"], ("M1",))
    assert LaunchConfig(hero, faults=faults).faults.events  # a coordinator to kill
    with pytest.raises(ConfigError, match="coordinator faults need"):
        LaunchConfig(ControllerSpec.parse("alinea"), faults=faults)


def test_metaline_with_queue_override(corridor) -> None:
    from rampnet.sim.measurement import IntervalMeasurement

    def interval(queue: list[float]) -> IntervalMeasurement:
        three = np.array([20.0, 15.0, 15.0])
        return IntervalMeasurement(
            k=0,
            t_start_s=0.0,
            t_end_s=120.0,
            occupancy_pct=three,
            flow_veh_h=three,
            speed_m_s=three,
            rate_veh_h=np.full(3, 900.0),
            dark=np.zeros(3, bool),
            green_share_pct=np.full(3, 50.0),
            queue_veh=np.array(queue),
            max_queue_veh=np.array(queue),
            backlog_veh=np.zeros(3),
            discharged_veh=np.full(3, 30.0),
            ramp_time_veh_s=np.zeros(3),
            tts_veh_h=1.0,
            arrived_veh=0,
            running_veh=0,
            waiting_veh=0,
            teleports=0,
        )

    plain = ControllerSpec.parse("metaline").build(corridor).decide(interval([50.0, 0.0, 0.0]))
    # M1: 900 + 70 (15 - 20) + 35 (15 - 15) = 550; M2: 900 + 0 + 35 (15 - 15) = 900
    np.testing.assert_array_equal(plain.rates_veh_h, [550.0, 900.0, 900.0])
    raised = ControllerSpec.parse("metaline+q").build(corridor).decide(interval([50.0, 0.0, 0.0]))
    # M1's queue 50 > 36: queue-control rate (50 - 36) 30 + 900 (first step: demand = 900) = 1320
    np.testing.assert_array_equal(raised.rates_veh_h, [1320.0, 900.0, 900.0])
    assert raised.sources == ("metaline",) * 3
    ((meter, note),) = raised.notes
    assert meter == "M1" and "queue override active" in note and "metaline rate 550" in note


def test_mpc_preset_in_the_spec(tmp_path: Path) -> None:
    from rampnet.coordinator.presets import DEFAULT_PRESET

    model = tmp_path / "m.json"
    model.write_text("{}")
    plain = ControllerSpec.parse("sindyc-mpc")
    assert plain.mpc_preset is None and plain.preset == DEFAULT_PRESET
    named = ControllerSpec.parse("sindyc-mpc@rampnet")
    assert (named.law, named.model_path, named.preset) == ("sindyc-mpc", None, "rampnet")
    assert named.label == "sindyc-mpc@rampnet"
    with_model = ControllerSpec.parse(f"dmd-mpc:{model}@study")
    assert (with_model.law, with_model.model_path, with_model.preset) == ("dmd-mpc", model, "study")
    with pytest.raises(ConfigError, match="unknown MPC preset 'fast'"):
        ControllerSpec.parse("sindyc-mpc@fast")
    with pytest.raises(ConfigError, match="does not exist"):
        ControllerSpec.parse(f"sindyc-mpc:{tmp_path / 'none.json'}@study")


def test_the_cli_preset_fills_in_only_mpc_specs_without_one() -> None:
    specs = [ControllerSpec.parse(t) for t in ("sindyc-mpc", "sindyc-mpc@study", "alinea")]
    assert [s.with_preset("rampnet").mpc_preset for s in specs] == ["rampnet", "study", None]
    assert [s.with_preset(None).preset for s in specs[:2]] == [specs[0].preset, "study"]


def test_district_mpc_specs(tmp_path: Path) -> None:
    model = tmp_path / "model.json"
    model.write_text("{}")
    spec = ControllerSpec.parse(f"district-mpc:{model}:3")
    assert spec.is_mpc and spec.law == "district-mpc" and spec.districts == 3
    assert spec.model_path == model and spec.uses_coordinator
    assert spec.local_law.label == "alinea"
    assert ControllerSpec.parse(f"district-mpc:{model}").districts == 2
    untrained = ControllerSpec.parse("district-mpc:4+q")
    assert untrained.model_path is None and untrained.districts == 4 and untrained.queue_override
    assert ControllerSpec.parse("district-mpc").districts == 2
    preset = ControllerSpec.parse(f"district-mpc:{model}:2@study")
    assert preset.preset == "study" and preset.districts == 2
    assert ControllerSpec.parse("sindyc-mpc").districts is None
    with pytest.raises(ConfigError, match="districts must be >= 1"):
        ControllerSpec.parse(f"district-mpc:{model}:0")
    with pytest.raises(ConfigError, match="takes no '\\+learn'"):
        ControllerSpec.parse(f"district-mpc:{model}+learn")
    with pytest.raises(ConfigError, match="does not exist"):
        ControllerSpec.parse("district-mpc:missing.json:2")
