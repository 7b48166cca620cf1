"""The distributed runtime end to end: real processes on a loopback Zenoh bus."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from rampnet.common.configfile import read_config
from rampnet.common.errors import BusError, ConfigError
from rampnet.control.episode import run_episode
from rampnet.control.specs import ControllerSpec
from rampnet.coordinator.mpc import MPCConfig
from rampnet.launch.config import LaunchConfig
from rampnet.launch.run import launch
from rampnet.networks import load_scenario

pytestmark = pytest.mark.timeout(300)


def rates(result) -> np.ndarray:
    return np.array([m.rate_veh_h for m in result.measurements])


def test_distributed_alinea_reproduces_the_in_process_run(tmp_path) -> None:
    scenario = load_scenario("corridor:3").with_control(duration_s=960.0, burn_in_s=360.0)
    spec = ControllerSpec.parse("alinea")
    in_process = run_episode(scenario, spec, seed=4)
    # Generous deadlines: equality is the point here, not timing on a loaded CI machine.
    out = launch(scenario, LaunchConfig(spec, seed=4, deadline_s=30.0), tmp_path / "run",
                 progress=False)  # fmt: skip
    np.testing.assert_array_equal(rates(out.result), rates(in_process))
    a, b = out.result.metrics, in_process.metrics
    for name in a.__dataclass_fields__:
        if name == "waits_s":  # one array per meter, of that meter's vehicles
            for x, y in zip(a.waits_s, b.waits_s, strict=True):
                np.testing.assert_array_equal(x, y, err_msg=name)
        else:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    d = out.distributed
    assert d["sources"]["local"] == 8 * 3 and sum(d["sources"].values()) == 8 * 3
    assert d["misses"] == {} and d["plan_share"] is None
    assert set(d["exit_codes"].values()) == {0}  # every child stopped by itself
    assert d["latency_s"]["p99"] < 3.0
    for name in (
        "summary.csv",
        "stations.csv",
        "meters.csv",
        "timeseries.parquet",
        "tables.md",
        "runs.json",
        "distributed.json",
        "bridge/steps.jsonl",
    ):
        assert (tmp_path / "run" / name).is_file(), name
    ts = pd.read_parquet(tmp_path / "run" / "timeseries.parquet")
    meters = ts[(ts.element == "meter") & (ts.k >= 0)]
    assert set(meters.source) == {"local"}
    stats = json.loads((tmp_path / "run" / "agents" / "M2.json").read_text())
    assert stats["steps"] == 8 and stats["max_rss_mib"] > 10


@pytest.mark.parametrize(("name", "kind"), [("sindyc-mpc", "sindyc"), ("dmd-mpc", "dmdc")])
def test_distributed_mpc_matches_the_in_process_run(tmp_path, single_models, name, kind) -> None:
    scenario, models, runs = single_models
    model = json.loads((models / "runs.json").read_text())["models"][name]  # sindyc: rejected
    spec = ControllerSpec.parse(f"{name}:{model}")
    config = LaunchConfig(spec, seed=1, plan_timeout_s=20.0, deadline_s=30.0, allow_rejected=True)
    out = launch(scenario, config, tmp_path / "run", progress=False)
    in_process = runs[name]
    assert [s for s in out.result.sources] == in_process.sources
    np.testing.assert_allclose(rates(out.result), rates(in_process), rtol=1e-6, atol=1e-3)
    assert out.result.metrics.tts_veh_h == pytest.approx(in_process.metrics.tts_veh_h, rel=1e-6)
    statuses = [s.get("status") for s in out.result.solver]
    assert statuses == [s.get("status") for s in in_process.solver]
    log = pd.read_csv(tmp_path / "run" / "coordinator" / "solve_log.csv")
    assert len(log) == 8 and set(log.phase) == {"controlling"}
    assert out.distributed["plan_share"] == pytest.approx(
        np.mean([s == "mpc" for step in in_process.sources for s in step])
    )


@pytest.mark.parametrize("label", ["hero", "metaline+q"])
def test_distributed_network_law_matches_the_in_process_run(tmp_path, label) -> None:
    """The coordinator computes the law from each network state: the same rates, every step."""
    scenario = load_scenario("corridor:3").with_control(duration_s=1200.0, burn_in_s=600.0)
    spec = ControllerSpec.parse(label)
    in_process = run_episode(scenario, spec, seed=1)
    config = LaunchConfig(spec, seed=1, plan_timeout_s=20.0, deadline_s=30.0)
    out = launch(scenario, config, tmp_path / "run", progress=False)
    np.testing.assert_array_equal(rates(out.result), rates(in_process))
    assert out.result.sources == in_process.sources
    used = {s for step in in_process.sources for s in step}
    # seed 1 congests S1 from the start: HERO has a master and its slave in the window
    assert used >= {"hero-master", "hero-slave"} if label == "hero" else used == {"metaline"}
    d = out.distributed
    assert d["sources"]["local"] == d["sources"]["hold"] == 0 and d["plan_share"] == 1.0
    assert d["misses"] == {} and set(d["exit_codes"].values()) == {0}
    ts = pd.read_parquet(tmp_path / "run" / "timeseries.parquet")
    meters = ts[(ts.element == "meter") & (ts.k >= 0)]
    assert set(meters.source) == used
    log = pd.read_csv(tmp_path / "run" / "coordinator" / "solve_log.csv")
    assert len(log) == 10 and set(log.phase) == {"controlling"} and set(log.status) == {"ok"}
    for name in ("summary.csv", "stations.csv", "meters.csv", "tables.md", "runs.json",
                 "distributed.json"):  # fmt: skip
        assert (tmp_path / "run" / name).is_file(), name


def test_an_mpc_setting_reaches_the_coordinator(tmp_path, single_models) -> None:
    scenario, models, runs = single_models
    spec = ControllerSpec.parse(f"dmd-mpc:{models / 'models' / 'dmdc.json'}")
    mpc = dataclasses.replace(spec.default_mpc_config(scenario), horizon=2, r_weight=1e-4)
    spec = dataclasses.replace(spec, mpc_config=mpc)
    config = LaunchConfig(spec, seed=1, plan_timeout_s=20.0, deadline_s=30.0, allow_rejected=True)
    out = launch(scenario, config, tmp_path / "run", progress=False)
    assert read_config(tmp_path / "run" / "coordinator" / "mpc_config.json", MPCConfig) == mpc
    in_process = run_episode(scenario, spec, seed=1)
    np.testing.assert_allclose(rates(out.result), rates(in_process), rtol=1e-6, atol=1e-3)
    # ... and it changed the plans: the default MPC's run differs.
    assert not np.allclose(rates(in_process), rates(runs["dmd-mpc"]), atol=1.0)


def test_launch_rejects_an_mpc_without_a_model() -> None:
    with pytest.raises(ConfigError, match="needs a model file"):
        LaunchConfig(ControllerSpec.parse("sindyc-mpc"))
    with pytest.raises(ConfigError, match="must exceed"):
        LaunchConfig(ControllerSpec.parse("alinea"), plan_timeout_s=2.0, deadline_s=1.0)


def test_launch_reports_a_child_that_cannot_start(tmp_path) -> None:
    scenario = load_scenario("single").with_control(duration_s=240.0, burn_in_s=120.0)
    config = LaunchConfig(ControllerSpec.parse("alinea"), start_timeout_s=30.0)
    bad = scenario.__class__(**{**scenario.__dict__, "path": tmp_path / "gone.toml"})
    with pytest.raises(BusError, match="exited before the run started"):
        launch(bad, config, tmp_path / "run", progress=False)


def test_learn_online_collects_fits_validates_and_controls(
    tmp_path, single_models, bus_timing
) -> None:
    """The coordinator's whole life cycle, resuming from data it kept on disk (three earlier
    ALINEA runs with dither) plus what it records in this run."""
    import shutil

    scenario, models, _ = single_models
    scenario = scenario.with_control(duration_s=2400.0)
    data = tmp_path / "run" / "coordinator" / "data"
    data.mkdir(parents=True)
    for i, path in enumerate(sorted((models / "training" / "trajectories").glob("*.npz"))):
        shutil.copyfile(path, data / f"segment_{i:04d}.npz")
    spec = ControllerSpec.parse("dmd-mpc")
    timeout = bus_timing.plan_timeout_s()  # measured on this machine (tests/rampnet/conftest.py)
    deadline = timeout + bus_timing.margin_s
    config = LaunchConfig(spec, seed=1, learn_online=True, min_steps=16, pace_s=0.5,
                          plan_timeout_s=timeout, deadline_s=deadline)  # fmt: skip
    out = launch(scenario, config, tmp_path / "run", progress=False)
    log = pd.read_csv(tmp_path / "run" / "coordinator" / "solve_log.csv")
    phases = list(log.phase)
    assert phases[:2] == ["collecting", "fitting"] and "controlling" in phases, phases
    first = phases.index("controlling")
    assert set(phases[first:]) == {"controlling"}
    assert (tmp_path / "run" / "coordinator" / "model.json").is_file()
    sources = [s[0] for s in out.result.sources]
    assert sources[first + 1] == "mpc" and "hold" not in sources


def test_ctrl_c_stops_every_child(tmp_path) -> None:
    """SIGINT to the launcher (Ctrl-C) mid-run: it exits and leaves no process behind."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    launcher = subprocess.Popen(
        [sys.executable, "-m", "rampnet.cli", "launch", "--scenario", "corridor:3",
         "--duration", "2400", "--burn-in", "240", "--pace", "1", "--out", str(out),
         "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        # A shell running the tests in the background may have SIGINT ignored; a terminal's
        # Ctrl-C is not.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip

    def children() -> list[str]:
        found = subprocess.run(["pgrep", "-f", str(out)], capture_output=True, text=True)
        return [p for p in found.stdout.split() if int(p) != launcher.pid]

    def wait_for(condition, limit_s: float) -> bool:
        """Poll ``condition`` until it holds or ``limit_s`` passed (no fixed sleep to race)."""
        end = time.monotonic() + limit_s
        while not condition():
            if time.monotonic() > end:
                return False
            time.sleep(0.2)
        return True

    assert wait_for(lambda: (out / "bridge" / "steps.jsonl").exists(), 120)
    assert wait_for(lambda: len(children()) >= 4, 60)  # bridge and three agents running
    launcher.send_signal(signal.SIGINT)
    launcher.wait(timeout=60)
    assert launcher.returncode != 0
    assert wait_for(lambda: children() == [], 30), children()


def test_distributed_policy_matches_the_in_process_run(tmp_path) -> None:
    """Each agent runs the policy on the bridge's network state: the in-process rates, every
    step, for a residual policy whose corrections are not zero (an untrained head)."""
    pytest.importorskip("stable_baselines3")
    from rampnet.control.policies.controller import PolicySettings, settings_path
    from rampnet.sim.observation import agent_observation_space
    from tests.rampnet.policy_files import save_policy

    policy = save_policy(tmp_path / "policy.zip", agent_observation_space("neighbours"))
    PolicySettings("residual", 400.0, "neighbours").write(settings_path(policy))
    scenario = load_scenario("corridor:3").with_control(duration_s=960.0, burn_in_s=360.0)
    spec = ControllerSpec.parse(f"policy:{policy}")
    in_process = run_episode(scenario, spec, seed=4)
    alinea = run_episode(scenario, ControllerSpec.parse("alinea"), seed=4)
    assert not np.allclose(rates(in_process), rates(alinea))  # the policy does correct ALINEA
    config = LaunchConfig(spec, seed=4, plan_timeout_s=20.0, deadline_s=30.0)
    out = launch(scenario, config, tmp_path / "run", progress=False)
    np.testing.assert_array_equal(rates(out.result), rates(in_process))
    assert out.result.metrics.tts_veh_h == in_process.metrics.tts_veh_h
    d = out.distributed
    assert d["sources"]["policy"] == 8 * 3 and sum(d["sources"].values()) == 8 * 3
    assert d["misses"] == {} and set(d["exit_codes"].values()) == {0}
    ts = pd.read_parquet(tmp_path / "run" / "timeseries.parquet")
    assert set(ts[(ts.element == "meter") & (ts.k >= 0)].source) == {"policy"}
