"""``rampnet train --trainer rllib``: RLlib PPO on a local Ray, one SUMO per environment runner;
the untrained residual policy is ALINEA rate for rate, a trained one runs in compare and as the
agents' law in launch.

Each training is the package command in a process of its own (``python -m rampnet.cli train``), so
that the local Ray it starts ends with that process, not with this one."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rampnet.common.errors import ConfigError
from rampnet.compare.run import run_comparison
from rampnet.control.episode import run_episode
from rampnet.control.policies.rllib_policy import RllibPolicy
from rampnet.control.specs import ControllerSpec, parse_controllers
from rampnet.launch.config import LaunchConfig
from rampnet.launch.run import launch
from rampnet.networks import load_scenario

pytest.importorskip("ray.rllib")

_WINDOW = ["--duration", "600", "--burn-in", "240"]


def _train(out: Path, *flags: str) -> subprocess.CompletedProcess[str]:
    """``rampnet train --trainer rllib`` on ``single`` with one runner."""
    return subprocess.run(
        [sys.executable, "-m", "rampnet.cli", "train", "--trainer", "rllib", "--scenario",
         "single", "--runners", "1", *_WINDOW, "--out", str(out), *flags],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip


def _meter_rates(folder: Path) -> pd.DataFrame:
    ts = pd.read_parquet(folder / "timeseries.parquet")
    meters = ts[(ts["element"] == "meter") & (ts["k"] >= 0)]
    return meters.pivot_table(index="k", columns="controller", values="rate_veh_h")


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two iterations of one episode each: residual, neighbours observations, local_tts."""
    out = tmp_path_factory.mktemp("rllib")
    done = _train(out, "--action", "residual", "--observation", "neighbours",
                  "--reward", "local_tts", "--iterations", "2", "--batch-size", "5",
                  "--n-epochs", "2", "--log-std-init", "-0.5")  # fmt: skip
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return out


def test_rllib_training_writes_checkpoint_settings_log_and_curve(trained: Path) -> None:
    info = json.loads((trained / "training.json").read_text())
    assert info["trainer"] == "rllib" and info["iterations"] == 2 and info["episodes"] == 2
    assert info["argv"][:3] == ["train", "--trainer", "rllib"]  # the command line after rampnet
    assert info["env_steps"] == 10
    # Runner 1's chain from seed 1000 + 1 + 1000; a third episode may have begun at the end.
    assert info["training_sumo_seeds"][:2] == [2001, 2002] and min(info["training_sumo_seeds"]) > 10
    log = pd.read_csv(trained / "training_log.csv")
    assert list(log["iteration"]) == [1, 2] and list(log["episodes"]) == [1, 2]
    assert (log["return_mean"] < 0).all()  # local_tts: minus a share of the window's TTS
    assert (trained / "training_curve.png").stat().st_size > 5_000
    assert json.loads((trained / "policy.json").read_text()) == {
        "action": "residual", "residual_scale_veh_h": 400.0, "observation": "neighbours",
        "reward": "local_tts", "scenario": "single",
    }  # fmt: skip
    policy = RllibPolicy(trained / "policy")
    assert policy.observation_shape == (11,)
    actions = policy.actions(np.random.default_rng(0).uniform(0, 1, (8, 11)))
    assert actions.shape == (8,) and (np.abs(actions) <= 1.0).all()
    # The two updates moved the mean away from its zero start.
    assert np.abs(actions).max() > 0


def test_trained_rllib_policy_runs_in_compare(trained: Path, tmp_path: Path) -> None:
    scenario = load_scenario("single").with_control(duration_s=600, burn_in_s=240)
    specs = parse_controllers(f"alinea,policy:{trained / 'policy'}")
    output = run_comparison(scenario, specs, [3], tmp_path, progress=False)
    assert not output.failures
    ts = pd.read_parquet(tmp_path / "timeseries.parquet")
    ours = ts[(ts["element"] == "meter") & (ts["k"] >= 0) & (ts["controller"] != "alinea")]
    assert set(ours["source"]) == {"policy"} and len(ours) == 5
    assert ours["rate_veh_h"].between(200.0, 1800.0).all()


def test_trained_rllib_policy_is_the_agents_law_in_launch(trained: Path, tmp_path: Path) -> None:
    """Each agent process loads the checkpoint and applies the in-process run's rates."""
    scenario = load_scenario("single").with_control(duration_s=600, burn_in_s=240)
    spec = ControllerSpec.parse(f"policy:{trained / 'policy'}")
    in_process = run_episode(scenario, spec, seed=3)
    config = LaunchConfig(spec, seed=3, plan_timeout_s=20.0, deadline_s=30.0)
    out = launch(scenario, config, tmp_path / "run", progress=False)
    applied = [[m.rate_veh_h for m in r.measurements] for r in (out.result, in_process)]
    np.testing.assert_array_equal(*applied)
    assert out.distributed["sources"]["policy"] == 5 and out.distributed["misses"] == {}


def test_untrained_rllib_residual_policy_is_alinea(tmp_path: Path) -> None:
    done = _train(tmp_path / "zero", "--action", "residual", "--iterations", "0")
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    scenario = load_scenario("single").with_control(duration_s=600, burn_in_s=240)
    specs = parse_controllers(f"alinea,policy:{tmp_path / 'zero' / 'policy'}")
    output = run_comparison(scenario, specs, [2], tmp_path / "cmp", progress=False)
    assert not output.failures
    rates = _meter_rates(tmp_path / "cmp")
    assert rates.shape == (5, 2) and rates["alinea"].nunique() > 2  # ALINEA did meter
    np.testing.assert_array_equal(rates.iloc[:, 0].to_numpy(), rates.iloc[:, 1].to_numpy())


def test_rllib_flags_and_folders_are_checked(tmp_path: Path) -> None:
    done = _train(tmp_path / "x", "--start", "mid")
    assert done.returncode != 0 and "--start mid is for --trainer sb3" in done.stderr
    done = _train(tmp_path / "y", "--runners", "0")
    assert done.returncode != 0 and "--runners must be >= 1" in done.stderr
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()  # refused first
    with pytest.raises(ConfigError, match="not an RLlib checkpoint"):
        RllibPolicy(tmp_path)
    with pytest.raises(ConfigError, match="needs an existing policy"):
        parse_controllers(f"policy:{tmp_path / 'missing'}")
