"""``rampnet train`` end to end: train a few steps on ``single``, act, run it in compare; the
same with residual actions, ``neighbours`` observations and the ``local_tts`` reward; the
command line without the trainers, and the example script that runs the same program."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pandas as pd
import pytest

from rampnet.cli.main import main
from rampnet.compare.run import run_comparison
from rampnet.control.policies.controller import PolicySettings, load_policy
from rampnet.control.specs import parse_controllers
from rampnet.networks import load_scenario
from rampnet.sim.observation import (
    OBSERVATION_MODES,
    ObservationScales,
    agent_observation_space,
)
from rampnet.train.marl import OBSERVATIONS, STARTS

_SCRIPT = Path(__file__).resolve().parents[3] / "examples" / "train_marl.py"


def _train(*flags: str) -> int:
    """``rampnet train FLAGS`` in this process."""
    return main(["train", *flags])


def _local_observation(station: pd.Series, ramp: pd.Series, scales, control) -> list[float]:
    """The 6 ``local`` values (the env's layout) rebuilt by hand from the time series rows
    of one station and its meter: the queue as the controllers see it (the loops' estimate and
    no backlog where the meter declares queue loops, as ``single`` does)."""
    speed = station["speed_m_s"] / scales.speed_m_s[0]
    estimated = np.isfinite(ramp["queue_estimate_veh"])
    queue = ramp["queue_estimate_veh"] if estimated else ramp["queue_veh"]
    backlog = 0.0 if estimated else ramp["backlog_veh"]
    return [
        station["occupancy_pct"] / 100.0,
        station["flow_veh_h"] / scales.flow_veh_h[0],
        1.0 if np.isnan(speed) else speed,
        queue / scales.queue_veh[0],
        backlog / scales.queue_veh[0],
        ramp["rate_veh_h"] / control.r_max_veh_h,
    ]


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("marl")
    assert _train("--scenario", "single", "--duration", "480", "--burn-in", "120",
                  "--timesteps", "80", "--n-steps", "20", "--batch-size", "20", "--n-epochs", "2",
                  "--out", str(out), "--no-progress") == 0  # fmt: skip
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
    # Each step's rate is the policy's answer to the observation of the step before, rebuilt here
    # from the time series (the env's layout) and mapped from the policy's action box
    # ([-2, 0]: its mean 0 starts at r_max) onto the bounds.
    scales = ObservationScales.for_scenario(scenario)
    model = load_policy(trained / "policy.zip")
    low, high = float(model.action_space.low[0]), float(model.action_space.high[0])
    mine = ts[ts["controller"] == specs[1].label].set_index(["k", "element"])
    control = scenario.control
    for k in meter["k"]:
        station, ramp = mine.loc[(k - 1, "station")], mine.loc[(k - 1, "meter")]
        obs = np.array(_local_observation(station, ramp, scales, control), dtype=np.float32)
        action, _ = model.predict(obs, deterministic=True)
        expected = control.r_min_veh_h + (float(action[0]) - low) / (high - low) * (
            control.r_max_veh_h - control.r_min_veh_h
        )
        assert mine.loc[(k, "meter"), "rate_veh_h"] == pytest.approx(
            np.clip(expected, control.r_min_veh_h, control.r_max_veh_h), abs=1e-6
        )
    # The label holds a path; its trajectory is still one flat file in trajectories/.
    files = sorted(p.name for p in (tmp_path / "trajectories").iterdir())
    assert len(files) == 2 and all(p.is_file() for p in (tmp_path / "trajectories").iterdir())
    assert files[0] == "none_seed1.npz" and files[1].startswith("policy-")


def test_budget_stops_at_whole_episodes_and_mid_start_begins_mid_range(tmp_path: Path) -> None:
    assert _train("--scenario", "single", "--duration", "480", "--burn-in", "120",
                  "--timesteps", "400", "--n-steps", "20", "--batch-size", "20",
                  "--budget-s", "0.001", "--start", "mid", "--out", str(tmp_path),
                  "--no-progress") == 0  # fmt: skip
    info = json.loads((tmp_path / "training.json").read_text())
    # The budget ends the run at the first episode end, long before 400 timesteps.
    assert info["stopped_by_budget"] is True and info["budget_s"] == 0.001
    assert info["episodes"] == 1 and info["timesteps"] == 4
    assert len(pd.read_csv(tmp_path / "training_log.csv")) == 1
    model = load_policy(tmp_path / "policy.zip")
    assert (model.action_space.low[0], model.action_space.high[0]) == (-1.0, 1.0)
    # No update yet: the policy's mean is still about 0, the middle of [200, 1800] veh/h.
    scenario = load_scenario("single").with_control(duration_s=360, burn_in_s=120)
    specs = parse_controllers(f"policy:{tmp_path / 'policy.zip'}")
    run_comparison(scenario, specs, [1], tmp_path / "cmp", progress=False)
    ts = pd.read_parquet(tmp_path / "cmp" / "timeseries.parquet")
    rates = ts[(ts["element"] == "meter") & (ts["k"] >= 0)]["rate_veh_h"]
    assert len(rates) == 3 and rates.between(900.0, 1100.0).all()


def test_budget_must_be_positive(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="--budget-s must be > 0 s, got 0.0"):
        _train("--scenario", "single", "--budget-s", "0", "--out", str(tmp_path / "x"))
    assert not (tmp_path / "x").exists()


@pytest.fixture(scope="module")
def residual(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("marl_residual")
    assert _train("--scenario", "single", "--duration", "480", "--burn-in", "120",
                  "--timesteps", "240", "--n-steps", "40", "--batch-size", "40", "--n-epochs", "2",
                  "--action", "residual", "--residual-scale", "300", "--observation", "neighbours",
                  "--reward", "local_tts", "--out", str(out), "--no-progress") == 0  # fmt: skip
    return out


def test_residual_training_writes_its_settings(residual: Path) -> None:
    assert json.loads((residual / "policy.json").read_text()) == {
        "action": "residual", "residual_scale_veh_h": 300.0, "observation": "neighbours",
        "reward": "local_tts", "scenario": "single",
    }  # fmt: skip
    info = json.loads((residual / "training.json").read_text())
    assert info["timesteps"] == 240 and info["episodes"] == 60
    assert info["settings"]["action"] == "residual" and info["settings"]["start"] is None
    log = pd.read_csv(residual / "training_log.csv")
    assert len(log) == 60 and (log["return_mean"] < 0).all()  # local_tts: −TTS of one meter
    model = load_policy(residual / "policy.zip")
    assert model.observation_space.shape == (11,)
    assert (model.action_space.low[0], model.action_space.high[0]) == (-1.0, 1.0)
    weights = next(model.policy.action_net.parameters())
    assert float(weights.detach().abs().max()) > 0  # trained away from the zero start


def test_residual_policy_runs_in_compare_as_alinea_plus_its_action(
    residual: Path, tmp_path: Path
) -> None:
    scenario = load_scenario("single").with_control(duration_s=600, burn_in_s=240)
    specs = parse_controllers(f"policy:{residual / 'policy.zip'}")
    output = run_comparison(scenario, specs, [1], tmp_path, progress=False)
    assert not output.failures
    ts = pd.read_parquet(tmp_path / "timeseries.parquet").set_index(["k", "element"])
    model = load_policy(residual / "policy.zip")
    scales = ObservationScales.for_scenario(scenario)
    control = scenario.control
    ks = [k for k, element in ts.index if element == "meter" and k >= 0]
    assert ks == [0, 1, 2, 3, 4]
    assert {ts.loc[(k, "meter"), "source"] for k in ks} == {"policy"}
    for k in ks:
        station, ramp = ts.loc[(k - 1, "station")], ts.loc[(k - 1, "meter")]
        obs = np.array([
            *_local_observation(station, ramp, scales, control),
            0.0, 0.0, 0.0, 0.0,  # one station, one meter: no neighbours
            k / control.steps,  # the step the action runs, as a share of the window
        ], dtype=np.float32)  # fmt: skip
        action, _ = model.predict(obs, deterministic=True)
        # ALINEA by hand (K_R = 70 veh/h/%, ô = 15 %) from the interval before, plus the residual
        alinea = np.clip(ramp["rate_veh_h"] + 70.0 * (15.0 - station["occupancy_pct"]), 200, 1800)
        expected = np.clip(alinea + 300.0 * float(np.clip(action[0], -1, 1)), 200.0, 1800.0)
        assert ts.loc[(k, "meter"), "rate_veh_h"] == pytest.approx(expected, abs=1e-3)


def test_zero_action_mean_starts_the_policy_at_zero() -> None:
    from stable_baselines3 import PPO

    from rampnet.train.sb3 import zero_action_mean

    class Spaces(gymnasium.Env):
        def __init__(self) -> None:
            self.observation_space = agent_observation_space("neighbours")
            self.action_space = gymnasium.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    model = PPO("MlpPolicy", Spaces(), device="cpu", seed=3)
    obs = np.stack([agent_observation_space("neighbours").sample() for _ in range(32)])
    before, _ = model.predict(obs, deterministic=True)
    assert np.abs(before).max() > 0  # SB3's own start is only near 0
    zero_action_mean(model)
    after, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(after, np.zeros((32, 1)))


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--action", "residual", "--start", "mid"], "--start mid is for --action rate only"),
        (["--residual-scale", "100"], "--residual-scale 100 is for --action residual only"),
        (["--action", "residual", "--residual-scale", "-5"],
         "--residual-scale -5: action.residual_scale_veh_h must be > 0, got -5.0"),
    ],
)  # fmt: skip
def test_action_flags_are_checked(flags: list[str], message: str, tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match=message):
        _train("--scenario", "single", "--out", str(tmp_path / "x"), *flags)
    assert not (tmp_path / "x").exists()  # refused before anything ran


def test_rate_training_writes_default_settings(trained: Path) -> None:
    settings = PolicySettings.read(trained / "policy.zip")
    assert settings == PolicySettings("rate", 400.0, "local", "shared_tts", "single")
    info = json.loads((trained / "training.json").read_text())
    assert info["settings"]["start"] == "open" and info["settings"]["action"] == "rate"
    # the options only, not what the rampnet command line adds around them
    assert "command" not in info["settings"] and "func" not in info["settings"]
    assert info["settings"]["out"] == str(trained) and info["settings"]["trainer"] == "sb3"


@pytest.mark.parametrize(
    ("trainer", "missing", "hint"),
    [("sb3", "supersuit", "pip install 'rampnet[marl]'"),
     ("rllib", "ray.rllib", "pip install 'rampnet[marl,scale]'")],
)  # fmt: skip
def test_a_missing_trainer_names_the_extra_to_install(
    trainer: str, missing: str, hint: str, tmp_path: Path, monkeypatch, capsys
) -> None:
    monkeypatch.setitem(sys.modules, missing, None)  # an import of it fails as if not installed
    assert _train("--trainer", trainer, "--scenario", "single", "--out", str(tmp_path / "x")) == 2
    error = capsys.readouterr().err
    assert error.startswith(f"rampnet: error: rampnet train --trainer {trainer} needs {missing}")
    assert hint in error and not (tmp_path / "x").exists()


def test_the_command_line_imports_no_trainer() -> None:
    """``rampnet --help`` stays fast and works without the marl extra: building the parser
    (train's options included) imports none of the trainers."""
    code = ("import sys; from rampnet.cli.main import build_parser; build_parser().format_help(); "
            "print(sorted({m.split('.')[0] for m in sys.modules} & "
            "{'torch', 'stable_baselines3', 'supersuit', 'ray'}))")  # fmt: skip
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=True)  # fmt: skip
    assert done.stdout.strip() == "[]"


def test_the_options_name_what_the_env_and_the_trainer_take() -> None:
    from rampnet.train.sb3 import ACTION_BOXES

    assert STARTS == tuple(sorted(ACTION_BOXES)) and OBSERVATIONS == tuple(OBSERVATION_MODES)


def test_the_example_script_runs_the_same_program() -> None:
    done = subprocess.run([sys.executable, str(_SCRIPT), "--help"], capture_output=True,
                          text=True, timeout=120, check=True)  # fmt: skip
    assert done.stdout.startswith("usage: train_marl.py")
    for option in ("--trainer {sb3,rllib}", "--budget-s", "--residual-scale", "--ray-address"):
        assert option in done.stdout
