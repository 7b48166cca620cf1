"""Fail early and clearly: every input of ``compare`` and ``launch`` checked before any run, with
exit code 2, a message naming the bad entry and no results folder; rejected models refused
unless ``--allow-rejected``, evaluation seeds a model was fitted or validated on unless
``--allow-seed-overlap``; a batch whose every run fails reported one line per run.

The last three tests start SUMO (a broken demand file, short runs on ``single``); the others
fail before SUMO starts.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rampnet.cli.main import main
from rampnet.common.errors import ModelError
from rampnet.compare.run import RunsFailedError, failure_lines
from rampnet.control.preflight import preflight
from rampnet.control.specs import ControllerSpec
from rampnet.coordinator.identification.dataset import save_trajectory
from rampnet.coordinator.identification.identify import identify
from rampnet.coordinator.identification.synthetic import CorridorConfig, corridor_dataset
from rampnet.networks import load_scenario
from tests.scenario_files import broken_demand_scenario, scenario_copy

SHORT = ["--duration", "240", "--burn-in", "120", "--no-progress"]


def _error(capsys) -> str:
    err = capsys.readouterr().err
    assert err.startswith("rampnet: error: "), err
    return err


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """DMDc models over `single`'s station S1 and meter M1 (synthetic data, 120 s steps), one
    file whose saved validation accepted it, one that rejected it, and one over 3 stations."""
    root = tmp_path_factory.mktemp("models")
    for n in (1, 3):
        for traj in corridor_dataset(CorridorConfig(n=n, steps=25), range(5)):
            save_trajectory(traj, root / f"data{n}" / f"alinea_seed{traj.seed}.npz")
    fitted = identify([root / "data1"], root / "fit" / "m.json", kind="dmdc", rank=2)
    doc = json.loads(fitted.model_path.read_text())
    paths = {}
    for name, accepted in (("accepted", True), ("rejected", False)):
        doc["validation"] = {**doc["validation"], "accepted": accepted,
                             "reasons": [] if accepted else ["made up for the test"]}  # fmt: skip
        paths[name] = root / f"{name}.json"
        paths[name].write_text(json.dumps(doc))
    other = identify([root / "data3"], root / "fit" / "m3.json", kind="dmdc", rank=2)
    paths["three_stations"] = other.model_path
    return paths


def test_a_fixed_rate_out_of_bounds_fails_before_alinea_runs(tmp_path: Path, capsys) -> None:
    out = tmp_path / "cmp"
    code = main(["compare", "--scenario", "single", "--controllers", "alinea,fixed:99999",
                 "--out", str(out), *SHORT])  # fmt: skip
    assert code == 2
    err = _error(capsys)
    assert "controller 'fixed:99999' on scenario 'single'" in err and "99999" in err
    assert "[200, 1800]" in err or "200" in err
    assert not out.exists()


@pytest.mark.parametrize("command", ["compare", "launch"])
def test_a_bad_traffic_light_id_is_named_before_anything_starts(
    tmp_path: Path, capsys, command: str
) -> None:
    def edit(data):
        data["meters"][0]["tls"] = "nope"

    scenario = scenario_copy(tmp_path, "single", edit)
    out = tmp_path / "out"
    flag = "--controllers" if command == "compare" else "--controller"
    assert main([command, "--scenario", str(scenario), flag, "alinea", "--out", str(out),
                 *SHORT]) == 2  # fmt: skip
    assert "meter 'M1': traffic light 'nope' is not in the network" in _error(capsys)
    assert not out.exists()


def test_launch_names_a_bad_meter_of_a_fault(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert main(["launch", "--scenario", "single", "--inject", "kill-agent:M9@3",
                 "--out", str(out), *SHORT]) == 2  # fmt: skip
    assert "no meter 'M9' (meters: ['M1'])" in _error(capsys)
    assert not out.exists()


@pytest.mark.parametrize("command", ["compare", "launch"])
def test_a_rejected_model_is_refused_without_allow_rejected(
    tmp_path: Path, capsys, models, command: str
) -> None:
    out = tmp_path / "out"
    flag = "--controllers" if command == "compare" else "--controller"
    assert main([command, "--scenario", "single", flag, f"dmd-mpc:{models['rejected']}",
                 "--out", str(out), *SHORT]) == 2  # fmt: skip
    err = _error(capsys)
    assert "rejected by its validation (made up for the test)" in err
    assert "--allow-rejected" in err and str(models["rejected"]) in err
    assert not out.exists()


def test_preflight_records_each_model_verdict(models) -> None:
    scenario = load_scenario("single")
    specs = [ControllerSpec.parse(f"dmd-mpc:{models[name]}") for name in ("accepted", "rejected")]
    with pytest.raises(ModelError, match="rejected by its validation"):
        preflight(scenario, specs)
    verdicts = preflight(scenario, specs, allow_rejected=True)
    assert verdicts[specs[0].label].to_dict() == {
        "model": str(models["accepted"]), "accepted": True, "reasons": [],
        "allowed_rejected": False,
    }  # fmt: skip
    assert verdicts[specs[1].label].to_dict() == {
        "model": str(models["rejected"]), "accepted": False,
        "reasons": ["made up for the test"], "allowed_rejected": True,
    }  # fmt: skip


def test_a_model_of_other_stations_is_named(tmp_path: Path, capsys, models) -> None:
    out = tmp_path / "out"
    assert main(["compare", "--scenario", "single", "--controllers",
                 f"alinea,sindyc-mpc:{models['three_stations']}", "--out", str(out),
                 *SHORT]) == 2  # fmt: skip
    err = _error(capsys)
    assert "field 'kind' is 'dmdc', expected 'sindyc'" in err
    assert main(["compare", "--scenario", "single", "--controllers",
                 f"alinea,dmd-mpc:{models['three_stations']}", "--out", str(out),
                 "--allow-rejected", *SHORT]) == 2  # fmt: skip
    err = _error(capsys)
    assert "field 'station_ids' is ['S1', 'S2', 'S3']" in err and "['S1']" in err
    assert not out.exists()


def test_launch_refuses_a_file_that_is_no_policy_before_any_start(tmp_path: Path, capsys) -> None:
    policy = tmp_path / "policy.zip"
    policy.write_bytes(b"not a zip")
    assert main(["launch", "--scenario", "single", "--controller", f"policy:{policy}",
                 "--out", str(tmp_path / "out"), *SHORT]) == 2  # fmt: skip
    assert f"{str(policy)!r} is not a Stable-Baselines3 PPO policy" in _error(capsys)
    assert not (tmp_path / "out" / "bridge").exists()


def test_identify_never_writes_a_rejected_model_to_out(tmp_path: Path, capsys) -> None:
    for traj in corridor_dataset(CorridorConfig(n=3, steps=6), range(3)):
        save_trajectory(traj, tmp_path / "data" / f"alinea_seed{traj.seed}.npz")
    out = tmp_path / "model.json"
    code = main(["identify", "--data", str(tmp_path / "data"), "--out", str(out),
                 "--threshold", "0"])  # fmt: skip
    assert code == 1 and not out.exists()
    rejected = tmp_path / "model.rejected.json"
    assert json.loads(rejected.read_text())["validation"]["accepted"] is False
    assert (tmp_path / "model.rejected.validation.json").is_file()
    text = capsys.readouterr().out
    assert f"model rejected by its validation: written to {rejected}" in text
    assert f"not to {out}" in text


def test_failed_runs_read_one_line_each() -> None:
    failures = {("alinea", 1): "SimulationError: SUMO stopped:\n  edge 'x' unknown",
                ("none", 2): "ConfigError: bad"}  # fmt: skip
    assert failure_lines(failures) == [
        "alinea seed 1: SimulationError: SUMO stopped: edge 'x' unknown",
        "none seed 2: ConfigError: bad",
    ]
    text = str(RunsFailedError("compare single", failures, 2))
    assert text.splitlines() == [
        "compare single: 2 of 2 runs failed:",
        "  alinea seed 1: SimulationError: SUMO stopped: edge 'x' unknown",
        "  none seed 2: ConfigError: bad",
    ]


def test_every_run_failing_prints_a_line_per_run_and_leaves_no_folder(
    tmp_path: Path, capsys
) -> None:
    out = tmp_path / "cmp"
    assert main(["compare", "--scenario", str(broken_demand_scenario(tmp_path)), "--controllers",
                 "none,alinea", "--seeds", "1,2", "--out", str(out), *SHORT]) == 2  # fmt: skip
    lines = _error(capsys).splitlines()
    assert lines[0] == "rampnet: error: compare single: 4 of 4 runs failed:"
    assert [line.split(":")[0] for line in lines[1:]] == [
        "  none seed 1", "  none seed 2", "  alinea seed 1", "  alinea seed 2"
    ]  # fmt: skip
    assert all("nowhere" in line for line in lines[1:]), lines
    assert "{(" not in "\n".join(lines)  # no dict repr
    assert not out.exists()


def test_launch_names_the_bridges_error(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert main(["launch", "--scenario", str(broken_demand_scenario(tmp_path)), "--out", str(out),
                 *SHORT]) == 2  # fmt: skip
    err = _error(capsys)
    assert "the bridge exited with code" in err and "nowhere" in err, err


def test_allow_rejected_runs_and_is_recorded(tmp_path: Path, capsys, models) -> None:
    out = tmp_path / "cmp"
    label = f"dmd-mpc:{models['rejected']}"
    # seed 7: the models' synthetic data has seeds 0-4, which compare refuses to evaluate on
    assert main(["compare", "--scenario", "single", "--controllers", f"alinea,{label}",
                 "--seeds", "7", "--out", str(out), "--allow-rejected", *SHORT]) == 0  # fmt: skip
    runs = json.loads((out / "runs.json").read_text())
    assert runs["allow_rejected"] is True
    assert runs["model_validation"] == {
        label: {"model": str(models["rejected"]), "accepted": False,
                "reasons": ["made up for the test"], "allowed_rejected": True}
    }  # fmt: skip
    text = capsys.readouterr().out
    assert "  alinea: insertion backlog at the end " in text and " s p95, " in text


def test_evaluating_a_model_on_its_own_fit_seed_exits_2_unless_allowed(
    tmp_path: Path, capsys, single_models
) -> None:
    _, fitted, _ = single_models
    model = Path(json.loads((fitted / "runs.json").read_text())["models"]["dmd-mpc"])
    label = f"dmd-mpc:{model}"
    out = tmp_path / "cmp"
    command = ["compare", "--scenario", "single", "--controllers", f"alinea,{label}",
               "--seeds", "101", "--out", str(out), *SHORT]  # fmt: skip
    assert main(command) == 2  # the model was fitted on seed 101
    err = _error(capsys)
    assert f"controller {label!r}: model file {str(model)!r}" in err
    assert "seed(s) [101]" in err and "--allow-seed-overlap" in err
    assert not out.exists()
    assert main([*command, "--allow-seed-overlap"]) == 0
    runs = json.loads((out / "runs.json").read_text())
    assert runs["allow_seed_overlap"] is True
    assert runs["seed_overlap"] == {label: {"model": str(model), "seeds": [101]}}
    assert {(r["controller"], r["seed"]) for r in runs["runs"]} == {("alinea", 101), (label, 101)}
