"""``rampnet compare --train-input``: models identified on the training runs' commanded rates
(default) or on the flows their meters served, the choice recorded in the training trajectories,
the model and ``runs.json``; a bad value refused before anything runs.

The ``served`` fixture starts SUMO (short ALINEA training runs and one MPC run on ``single``);
the error tests do not.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rampnet.cli.main import main
from rampnet.common.errors import ConfigError
from rampnet.compare.run import run_comparison
from rampnet.control.specs import ControllerSpec
from rampnet.coordinator.identification.dataset import load_trajectory
from rampnet.coordinator.identification.model_io import read_model_file
from rampnet.networks import load_scenario

TRAIN_SEEDS = (101, 102, 103)


def _compare(out: Path, *extra: str) -> int:
    return main(["compare", "--scenario", "single", "--controllers", "sindyc-mpc", "--seeds", "1",
                 "--train-seeds", ",".join(map(str, TRAIN_SEEDS)), "--duration", "960",
                 "--burn-in", "360", "--allow-rejected", "--no-progress", "--out", str(out),
                 *extra])  # fmt: skip


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A comparison whose SINDYc model is identified on served flows (its 8-sample fit is
    rejected by its validation, as in ``single_models``; the tests need its records)."""
    out = tmp_path_factory.mktemp("served") / "cmp"
    assert _compare(out, "--train-input", "served") == 0
    return out


def _model(out: Path) -> Path:
    return Path(json.loads((out / "runs.json").read_text())["models"]["sindyc-mpc"])


def test_training_trajectories_carry_the_served_flows(served: Path) -> None:
    runs = json.loads((served / "runs.json").read_text())
    assert runs["identification"]["train_input"] == "served"
    differs = False
    for seed in TRAIN_SEEDS:
        traj = load_trajectory(served / "training" / "trajectories" / f"alinea_seed{seed}.npz")
        record = json.loads((served / "training" / "runs" / f"alinea_seed{seed}.json").read_text())
        kept = [m for m in record["measurements"] if m["k"] >= -1]
        per_hour = 3600.0 / traj.interval_s
        discharged = np.array([m["discharged_veh"] for m in kept[1:]], dtype=float)
        rates = np.array([m["rate_veh_h"] for m in kept[1:]], dtype=float)
        assert traj.input_kind == "served"
        np.testing.assert_allclose(traj.u, discharged * per_hour)  # u[k]: interval k+1's
        differs |= not np.allclose(traj.u, rates)
    assert differs  # the served flows are not the commanded rates


def test_the_model_says_it_was_fitted_on_served_flows(served: Path) -> None:
    saved = read_model_file(_model(served))
    assert saved.model.fit_info["input_kind"] == "served"
    assert saved.provenance["fit"]["input_kind"] == "served"


def test_the_evaluation_trajectories_stay_rates(served: Path) -> None:
    assert load_trajectory(served / "trajectories" / "sindyc-mpc_seed1.npz").input_kind == "rate"


def test_resume_with_rates_rewrites_the_training_trajectories(served: Path) -> None:
    """Resumed training runs are not run again, but their trajectories are rewritten with the
    input asked for, so the model is fitted on what the option says."""
    assert _compare(served, "--resume") == 0  # the default: rates
    runs = json.loads((served / "runs.json").read_text())
    assert runs["identification"]["train_input"] == "rate"
    for seed in TRAIN_SEEDS:
        traj = load_trajectory(served / "training" / "trajectories" / f"alinea_seed{seed}.npz")
        record = json.loads((served / "training" / "runs" / f"alinea_seed{seed}.json").read_text())
        rates = [m["rate_veh_h"] for m in record["measurements"] if m["k"] >= -1][1:]
        assert traj.input_kind == "rate"
        np.testing.assert_array_equal(traj.u, np.array(rates, dtype=float))
    assert read_model_file(_model(served)).model.fit_info["input_kind"] == "rate"


def test_the_cli_names_a_bad_train_input(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_:
        _compare(out, "--train-input", "commanded")
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "--train-input" in err and "'commanded'" in err and "'served'" in err
    assert not out.exists()


def test_run_comparison_names_a_bad_train_input(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with pytest.raises(ConfigError) as info:
        run_comparison(load_scenario("single"), [ControllerSpec.parse("sindyc-mpc")], [1], out,
                       train_input="Served", progress=False)  # fmt: skip
    assert "train_input must be one of 'rate', 'served', got 'Served'" in str(info.value)
    assert not out.exists()
