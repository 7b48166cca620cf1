"""examples/train_marl.py end to end: train a few steps on ``single``, act, run it in compare."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rampnet.compare import run_comparison
from rampnet.controllers import parse_controllers
from rampnet.policy_controller import load_policy
from sim.observation import agent_observation_space
from sim.scenario import load_scenario

_SCRIPT = Path(__file__).resolve().parents[2] / "examples" / "train_marl.py"


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("marl")
    subprocess.run(
        [sys.executable, str(_SCRIPT), "--scenario", "single", "--duration", "480",
         "--burn-in", "120", "--timesteps", "80", "--n-steps", "20", "--batch-size", "20",
         "--n-epochs", "2", "--out", str(out), "--no-progress"],
        check=True, timeout=300,
    )  # fmt: skip
    return out


def test_training_writes_policy_log_and_info(trained: Path) -> None:
    info = json.loads((trained / "training.json").read_text())
    assert info["timesteps"] == 80 and info["episodes"] == 20  # 4 intervals per episode
    assert info["training_sumo_seeds"] == [1001, 1020] and info["train_wall_s"] > 0
    log = pd.read_csv(trained / "training_log.csv")
    assert len(log) == 20 and list(log["sumo_seed"]) == list(range(1001, 1021))
    assert (log["return_mean"] < 0).all()  # shared_tts: minus the window's TTS (veh h)
    model = load_policy(trained / "policy.zip")
    obs = np.stack([agent_observation_space().sample() for _ in range(16)])
    actions, _ = model.predict(obs, deterministic=True)
    box = model.action_space
    assert actions.shape == (16, 1) and ((actions >= box.low) & (actions <= box.high)).all()


def test_policy_runs_in_compare(trained: Path, tmp_path: Path) -> None:
    scenario = load_scenario("single").with_control(duration_s=600, burn_in_s=240)
    specs = parse_controllers(f"none,policy:{trained / 'policy.zip'}")
    output = run_comparison(scenario, specs, [1], tmp_path, progress=False)
    assert not output.failures
    assert list(output.summary["controller"]) == [s.label for s in specs]
    ts = pd.read_parquet(tmp_path / "timeseries.parquet")
    meter = ts[(ts["controller"] == specs[1].label) & (ts["element"] == "meter") & (ts["k"] >= 0)]
    assert len(meter) == 5 and set(meter["source"]) == {"policy"}
    assert meter["rate_veh_h"].between(200.0, 1800.0).all()
