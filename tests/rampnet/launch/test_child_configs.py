"""Each child of ``rampnet launch`` configured by one object: its file, its flags, its errors."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from rampnet.agents.agent_process import AgentProcessConfig
from rampnet.cli.main import build_parser
from rampnet.cli.processes import mpc_overrides, process_config_from_args
from rampnet.common.configfile import read_config
from rampnet.common.errors import BusError, ConfigError
from rampnet.common.wire.bus import BusConfig
from rampnet.control.specs import ControllerSpec
from rampnet.coordinator.config import CoordinatorProcessConfig
from rampnet.coordinator.presets import mpc_config
from rampnet.launch.child_configs import child_configs, write_child_configs
from rampnet.launch.config import LaunchConfig
from rampnet.launch.fault_plan import FaultPlan
from rampnet.launch.run import launch
from rampnet.networks import load_scenario
from rampnet.sim.bridge import BridgeProcessConfig

BUS = BusConfig(mode="client", connect=("tcp/127.0.0.1:7447",), multicast_scouting=False)
CLASSES = {"coordinator": CoordinatorProcessConfig, "agent": AgentProcessConfig,
           "bridge": BridgeProcessConfig}  # fmt: skip


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("single").with_control(duration_s=960.0, burn_in_s=360.0)


def mpc_launch(scenario) -> LaunchConfig:
    mpc = dataclasses.replace(mpc_config("study", scenario), horizon=6, hessian="exact")
    spec = dataclasses.replace(ControllerSpec.parse("dmd-mpc+q"),
                               model_path=Path("/models/dmdc.json"), mpc_config=mpc)  # fmt: skip
    faults = FaultPlan.parse(["drop=0.2,seed=3", "slow-coordinator:1.6s@1-2", "agent:delay=1s"],
                             scenario.meter_ids)  # fmt: skip
    return LaunchConfig(spec, seed=7, plan_timeout_s=2.0, deadline_s=5.0, faults=faults,
                        pace_s=0.5, bridge_grace_s=4.0)  # fmt: skip


def test_every_child_config_round_trips_through_its_file(tmp_path, scenario) -> None:
    configs = child_configs(scenario, mpc_launch(scenario), tmp_path, BUS)
    files = write_child_configs(tmp_path / "config", configs)
    assert [f.name for f in files] == ["coordinator", "agent:M1", "bridge"]
    objects = {"coordinator": configs.coordinator, "agent": configs.agents["M1"],
               "bridge": configs.bridge}  # fmt: skip
    for child in files:
        assert read_config(child.path, CLASSES[child.role]) == objects[child.role], child.name
    coordinator = configs.coordinator
    assert coordinator is not None and coordinator.coordinator.mpc.horizon == 6
    # The slow coordinator is its fault layer's stall, beside its bus fault.
    assert (coordinator.faults.drop, coordinator.faults.stall_s) == (0.2, 1.6)
    assert coordinator.faults.stall_steps == (1, 2)
    assert configs.agents["M1"].agent.law.queue_override and configs.bridge.bridge.seed == 7


def parse(argv: list[str]):
    return process_config_from_args(build_parser().parse_args(argv), CLASSES[argv[0]])


def test_by_hand_flags_give_the_objects_the_files_hold(tmp_path, scenario) -> None:
    launch_config = dataclasses.replace(
        mpc_launch(scenario), controller=dataclasses.replace(
            mpc_launch(scenario).controller, mpc_config=None))  # fmt: skip
    configs = child_configs(scenario, launch_config, tmp_path, BUS)
    files = {f.role: f.path for f in write_child_configs(tmp_path / "config", configs)}
    common = ["--scenario", str(scenario.path), "--duration", "960", "--burn-in", "360",
              "--start", "dark",
              "--mode", "client", "--connect", "tcp/127.0.0.1:7447", "--no-multicast"]  # fmt: skip
    by_hand = {
        "agent": ["agent", *common, "--meter", "M1", "--law", "alinea+q", "--plan-timeout", "2",
                  "--bridge-grace", "4", "--inject", "delay=1s",
                  "--stats", str(tmp_path / "agents" / "M1.json")],
        "coordinator": ["coordinator", *common, "--model", "/models/dmdc.json", "--kind",
                        "dmdc", "--state", str(tmp_path / "coordinator"), "--bridge-grace", "4",
                        "--inject", "drop=0.2,seed=3,stall=1.6s,steps=1-2"],
        "bridge": ["bridge", *common, "--seed", "7", "--out", str(tmp_path / "bridge"),
                   "--deadline", "5", "--pace", "0.5", "--expect-coordinator"],
    }  # fmt: skip
    for role, argv in by_hand.items():
        from_file = parse([role, "--config", str(files[role])])
        assert parse(argv) == from_file == read_config(files[role], CLASSES[role]), role
    with pytest.raises(ConfigError, match="give no other"):
        parse(["agent", "--config", str(files["agent"]), "--meter", "M2"])
    with pytest.raises(ConfigError, match="missing --meter"):
        parse(["agent", "--scenario", "single"])


def test_a_network_law_is_planned_by_the_coordinator(tmp_path, monkeypatch) -> None:
    scenario = load_scenario("corridor:3").with_control(duration_s=960.0, burn_in_s=360.0)
    monkeypatch.chdir(tmp_path)
    Path("gains.toml").write_text("coupling = 0.25\n")
    spec = ControllerSpec.parse("metaline:gains.toml+q")
    configs = child_configs(scenario, LaunchConfig(spec, seed=3), tmp_path, BUS)
    files = {f.name: f.path for f in write_child_configs(tmp_path / "config", configs)}
    assert list(files) == ["coordinator", "agent:M1", "agent:M2", "agent:M3", "bridge"]
    coordinator = read_config(files["coordinator"], CoordinatorProcessConfig)
    assert coordinator == configs.coordinator
    settings = coordinator.coordinator
    assert (settings.planner, settings.queue_override) == ("metaline", True)
    assert settings.law_settings == tmp_path / "gains.toml"  # absolute: the child's cwd may differ
    assert (settings.model_path, settings.mpc, settings.learn_online) == (None, None, False)
    agent = configs.agents["M2"].agent
    assert agent.law.label == "alinea+q" and agent.expect_plans
    assert configs.bridge.bridge.expect_coordinator
    hero = child_configs(scenario, LaunchConfig(ControllerSpec.parse("hero")), tmp_path, BUS)
    assert hero.coordinator is not None and hero.coordinator.coordinator.planner == "hero"
    assert {a.agent.law.label for a in hero.agents.values()} == {"alinea+q"}
    by_hand = ["coordinator", "--scenario", str(scenario.path), "--duration", "960", "--burn-in",
               "360", "--start", "dark", "--mode", "client", "--connect", "tcp/127.0.0.1:7447",
               "--no-multicast",
               "--planner", "metaline", "--law-settings", str(tmp_path / "gains.toml"),
               "--queue-override", "--state", str(tmp_path / "coordinator")]  # fmt: skip
    assert parse(by_hand) == coordinator


def test_a_bad_value_in_a_child_config_stops_it_with_code_2(tmp_path, scenario) -> None:
    configs = child_configs(scenario, mpc_launch(scenario), tmp_path, BUS)
    (child,) = [f for f in write_child_configs(tmp_path / "config", configs) if f.role == "agent"]
    data = json.loads(child.path.read_text())
    data["agent"]["plan_timeout_s"] = "soon"
    child.path.write_text(json.dumps(data))
    argv = [sys.executable, "-m", "rampnet.cli", "agent", "--config", str(child.path)]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert "field 'agent.plan_timeout_s' = 'soon' is not float" in done.stderr
    assert str(child.path) in done.stderr


def test_the_launcher_names_a_child_its_config_stopped(tmp_path, scenario, monkeypatch) -> None:
    import rampnet.launch.run as launcher

    def write_a_bad_one(folder, configs):
        files = write_child_configs(folder, configs)
        for child in files:
            if child.role == "agent":
                data = json.loads(child.path.read_text())
                data["agent"]["bridge_grace_s"] = -5.0
                child.path.write_text(json.dumps(data))
        return files

    monkeypatch.setattr(launcher, "write_child_configs", write_a_bad_one)
    config = LaunchConfig(ControllerSpec.parse("alinea"), start_timeout_s=60.0)
    with pytest.raises(BusError) as info:
        launch(scenario, config, tmp_path / "run", progress=False)
    message = str(info.value)
    assert "agent:M1 (exit code 2)" in message
    assert "bridge_grace_s must be in [0, 86400] s, got -5.0" in message
    log = (tmp_path / "run" / "logs" / "agent_M1.log").read_text()
    assert "rampnet: error:" in log and "got -5.0" in log


def test_mpc_settings_on_the_command_line() -> None:
    given = ["horizon=6", "hessian=exact", "q_weight=[1, 2]", 'formulation="sparse"']
    expected = {"horizon": 6, "hessian": "exact", "q_weight": [1, 2], "formulation": "sparse"}
    assert mpc_overrides(given) == expected
    with pytest.raises(ConfigError, match="NAME=VALUE"):
        mpc_overrides(["horizon"])


def test_the_launcher_resolves_the_targets_once_and_writes_them(tmp_path, monkeypatch) -> None:
    """Under target = "auto" the child configs read the targets file once; the agents and the
    run's ``targets.json`` (which the distributed result measures from) hold them."""
    import tomllib

    from rampnet.common.scenario import parse_scenario
    from rampnet.coordinator.identification import model_io
    from rampnet.launch.child_configs import read_run_targets

    scenario = load_scenario("corridor:2").with_control(duration_s=960.0, burn_in_s=360.0)
    monkeypatch.setattr(model_io, "read_model_file", lambda path, **kw: pytest.fail("read"))
    fixed = child_configs(scenario, LaunchConfig(ControllerSpec.parse("alinea")), tmp_path, BUS)
    write_child_configs(tmp_path / "fixed", fixed)
    written = read_run_targets(tmp_path / "fixed")
    assert written is not None and written.array is None  # target = "fixed": the one ô

    targets = [model_io.StationTarget(s, 20.0 + i, None, None, "fallback", "test", 0)
               for i, s in enumerate(scenario.station_ids)]  # fmt: skip
    saved = model_io.SavedModel(None, tuple(targets), None, {}, tmp_path / "m.json")
    reads: list[str] = []
    monkeypatch.setattr(model_io, "read_model_file",
                        lambda path, **kw: reads.append(str(path)) or saved)  # fmt: skip
    data = tomllib.loads(scenario.path.read_text())
    data["control"].update(target="auto", targets_file=str(tmp_path / "m.json"))
    auto = parse_scenario(data, scenario.path).with_control(duration_s=960.0, burn_in_s=360.0)
    configs = child_configs(auto, LaunchConfig(ControllerSpec.parse("alinea")), tmp_path, BUS)
    write_child_configs(tmp_path / "config", configs)
    assert reads == [str(tmp_path / "m.json")]
    expected = [20.0 + i for i in range(len(auto.station_ids))]
    written = read_run_targets(tmp_path / "config")
    assert written is not None and list(written.for_scenario(auto)) == expected
    by_station = dict(zip(auto.station_ids, expected, strict=True))
    for meter in auto.meters:
        assert configs.agents[meter.id].agent.target_pct == by_station[meter.station]
    assert read_run_targets(tmp_path) is None  # no file: nothing written there
