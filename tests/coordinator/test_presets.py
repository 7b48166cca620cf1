"""The MPC presets: ``study`` unchanged, ``rampnet`` the study's tracking plus ramp queue states."""

from __future__ import annotations

import dataclasses

import pytest

from rampnet.common.errors import ConfigError
from rampnet.coordinator.mpc.config import DEFAULT_PRESET, PRESETS, study
from rampnet.coordinator.presets import mpc_config
from rampnet.networks import bundled_model, load_scenario


@pytest.fixture(scope="module")
def glendale():
    scenario = load_scenario("glendale")
    return scenario, bundled_model("glendale", "sindyc")


def test_study_is_the_papers_formulation(glendale) -> None:
    scenario, model = glendale
    config = mpc_config("study", scenario, model)
    assert config == study(interval_s=120.0)
    assert (config.horizon, config.q_weight, config.p_weight, config.r_weight) == (4, 1.0, 1.0, 0.0)
    assert not config.ramp_queues and config.queue_limits is None


def test_rampnet_adds_ramp_queues_bounded_by_storage(glendale) -> None:
    scenario, model = glendale
    config = mpc_config("rampnet", scenario, model)
    base = mpc_config("study", scenario, model)
    changed = {
        f.name
        for f in dataclasses.fields(config)
        if getattr(config, f.name) != getattr(base, f.name)
    }
    assert changed == {"preset", "ramp_queues", "queue_limits", "queue_penalty",
                       "queue_limits_where", "vehicles_per_pct", "fd_critical_pct",
                       "fd_capacity_veh_h", "osqp_eps_abs", "osqp_eps_rel",
                       "osqp_polish", "wait_limits_s"}  # fmt: skip
    # every meter's wait limit (glendale: the default 240 s at a local ramp)
    assert config.wait_limits_s == scenario.wait_limits_s == (240.0,) * 6
    assert config.ramp_queues and config.queue_limits_where == "reachable"
    # the QPs with the queues scaled (MPCConfig.queue_scale), to 1e-6 and polished
    assert config.queue_scale == base.queue_scale == 50.0
    assert (config.osqp_eps_abs, config.osqp_eps_rel, config.osqp_polish) == (1e-6, 1e-6, True)
    # glendale's meters give queue_limit_veh = 36 veh each; without it the ramp's length would
    assert config.queue_limits == tuple(m.queue_limit_veh for m in scenario.meters) == (36.0,) * 6
    assert config.tts_weight == 0.0 and not config.offset_free


def test_storage_from_the_ramp_length_without_a_queue_limit() -> None:
    from rampnet.networks.geometry import scenario_geometry

    scenario = load_scenario("bottleneck")
    bare = dataclasses.replace(
        scenario,
        meters=tuple(dataclasses.replace(m, queue_limit_veh=None) for m in scenario.meters),
    )
    config = mpc_config("rampnet", bare, None)
    assert config.queue_limits == pytest.approx(tuple(scenario_geometry(bare).storage_veh))


def test_overrides_and_errors(glendale) -> None:
    scenario, model = glendale
    custom = mpc_config("rampnet", scenario, model, overrides={"horizon": 6})
    assert custom.horizon == 6 and custom.preset == "rampnet+custom"
    with pytest.raises(ConfigError, match="unknown MPC preset 'fast'"):
        mpc_config("fast", scenario, model)
    with pytest.raises(ConfigError, match=r"unknown MPC setting\(s\) \['horizn'\]"):
        mpc_config("rampnet", scenario, model, overrides={"horizn": 6})
    assert DEFAULT_PRESET in PRESETS
