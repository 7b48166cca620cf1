"""``rampnet learn``: identification rounds on the controller's own plans.

A real two-round learn on a short `single` window (DMDc: 3 fitted + 1 held-out seed per round):
round 1 runs the MPC on round 0's model, the final model's lineage lists both rounds, the pooled
fit used the round weights, the stopping rule ends the loop, ``--round0`` reuses a folder, and
bad input is a clear error (exit code 2 from the command line)."""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from rampnet.cli.main import build_parser, main
from rampnet.common.errors import ConfigError, DatasetError
from rampnet.coordinator.identification.identify import identify
from rampnet.coordinator.identification.model_io import read_model_file
from rampnet.networks import load_scenario
from rampnet.report.page import write_report
from rampnet.train import learn as learning
from rampnet.train.learn import (
    HeldOutErrors,
    LearnConfig,
    RoundWeights,
    choose_round,
    run_learning,
    stop_reason,
)
from tests.markdown import markdown_tables

_WINDOW = {"duration_s": 960.0, "burn_in_s": 360.0}
_SMALL = {"kind": "dmdc", "n_fit": 3, "n_holdout": 1, "round0_fit_seeds": (101, 102, 103),
          "round0_holdout_seeds": (104,), "jobs": 2}  # fmt: skip
_CLI_WINDOW = ["--scenario", "single", "--duration", "960", "--burn-in", "360", "--kind", "dmdc",
               "--no-progress"]  # fmt: skip


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("single").with_control(**_WINDOW)


@pytest.fixture(scope="module")
def learned(scenario, tmp_path_factory):
    """Rounds 0 (ALINEA) and 1 (DMD-MPC on round 0's model), round weights decay:0.5."""
    out = tmp_path_factory.mktemp("learn")
    config = LearnConfig(rounds=2, round_weights="decay:0.5", **_SMALL)
    return config, run_learning(scenario, out, config, progress=False)


def test_round_1_runs_the_mpc_on_round_0s_model(learned) -> None:
    _, output = learned
    out = output.out
    first = json.loads((out / "round_0" / "runs.json").read_text())
    assert first["controllers"] == ["alinea"] and first["seeds"] == [101, 102, 103, 104]
    assert first["dither_veh_h"] == 150.0
    second = json.loads((out / "round_1" / "runs.json").read_text())
    model0 = str((out / "models" / "round_0.json").resolve())
    assert second["controllers"] == [f"dmd-mpc:{model0}@rampnet"]
    assert list(second["models"].values()) == [model0]
    assert second["seeds"] == [301, 302, 303, 304] and second["dither_veh_h"] == 100.0
    assert [r.round for r in output.rounds] == [0, 1]
    assert output.rounds[1].controller == second["controllers"][0]
    # round 1's runs are the MPC's: its steps came from the plans
    runs = list((out / "round_1" / "runs").glob("*.json"))
    assert len(runs) == 4
    sources = json.loads(runs[0].read_text())["sources"]
    assert any("mpc" in step for step in sources)


def test_the_final_model_records_its_lineage(learned) -> None:
    _, output = learned
    out = output.out
    # round 1 is the last of the budget; whether it also stopped improving depends on the data
    assert output.stop_reason == "the round budget (--rounds 2) was reached" or (
        output.stop_reason.startswith("after round 1, the held-out N-step error stopped improving")
    )
    saved = read_model_file(output.model_path)
    lineage = saved.provenance["lineage"]
    assert [e["round"] for e in lineage] == list(range(output.chosen + 1))
    chosen_file = read_model_file(output.rounds[output.chosen].model)
    assert chosen_file.provenance == saved.provenance  # model.json is the chosen round's file
    last = read_model_file(output.rounds[1].model).provenance["lineage"]
    assert [(e["fit_seeds"], e["holdout_seeds"]) for e in last] == [
        ([101, 102, 103], [104]), ([301, 302, 303], [304])]  # fmt: skip
    assert [e["seeds"] for e in last] == [[101, 102, 103, 104], [301, 302, 303, 304]]
    assert [e["controller"] for e in last] == ["alinea", output.rounds[1].controller]
    assert [e["weight"] for e in last] == [0.5, 1.0]  # decay:0.5 in round 1's fit
    assert [e["dither_veh_h"] for e in last] == [150.0, 100.0]
    assert {e["input_kind"] for e in last} == {"rate"}
    assert [Path(e["results_folder"]) for e in last] == [
        (out / "round_0").resolve(), (out / "round_1").resolve()]  # fmt: skip
    for entry in last:
        for part in ("holdout", "alinea_holdout"):
            figures = entry[part]
            assert figures["horizon"] == 7
            for key in ("one_step_pct", "n_step_pct", "persistence_one_step_pct",
                        "persistence_n_step_pct"):  # fmt: skip
                assert figures[key] > 0
    assert last[0]["previous_model_holdout"] is None
    assert last[1]["previous_model_holdout"]["seeds"] == [304]
    # round 0's own file has only round 0
    assert len(read_model_file(output.rounds[0].model).provenance["lineage"]) == 1
    # learn.json: every round's figures, where it stopped, the chosen round and why
    doc = json.loads((out / "learn.json").read_text())
    assert [r["round"] for r in doc["rounds"]] == [0, 1]
    assert doc["chosen"]["round"] == output.chosen and "lowest held-out" in doc["chosen"]["why"]
    assert doc["stopped"] == {"after_round": 1, "reason": output.stop_reason}
    assert set(doc["n_step_on_latest_holdout_pct"]) == {"0", "1"}
    assert doc["settings"]["round_weights"] == "decay:0.5"
    errors = output.latest_errors
    best = min((k for k in errors if output.rounds[k].accepted), key=errors.get)
    assert output.chosen == best
    md = (out / "learn.md").read_text()
    (table,) = markdown_tables(md)
    assert [row[0] for row in table[1:]] == [
        f"{k}{' **chosen**' if k == output.chosen else ''}" for k in (0, 1)]  # fmt: skip
    assert [row[2] for row in table[1:]] == ["101,102,103", "301,302,303"]
    assert "Stopped: the round budget" in md or "Stopped: after round 1" in md


def test_the_pooled_fit_used_the_round_weights(learned, tmp_path) -> None:
    """Round 1's model is the decay-weighted fit of the pooled data: refitted with the same
    weights it comes out the same, with equal weights it does not."""
    _, output = learned
    zero, one = output.rounds
    files = [*zero.fit_files, *one.fit_files]
    paths = [*files, *zero.holdout_files, *one.holdout_files]
    decay = {**dict.fromkeys(map(str, zero.fit_files), 0.5),
             **dict.fromkeys(map(str, one.fit_files), 1.0)}  # fmt: skip
    again = identify(paths, tmp_path / "again.json", kind="dmdc", holdout_seeds=[104, 304],
                     weights=decay)  # fmt: skip
    equal = identify(paths, tmp_path / "equal.json", kind="dmdc", holdout_seeds=[104, 304],
                     weights=dict.fromkeys(map(str, files), 1.0))  # fmt: skip
    model = read_model_file(one.model).model
    np.testing.assert_array_equal(again.model.a, model.a)
    np.testing.assert_array_equal(again.model.b, model.b)
    assert not np.allclose(equal.model.a, model.a, atol=1e-9)
    weights = read_model_file(one.model).provenance["weights"]
    assert sorted(weights.values()) == [0.5] * 3 + [1.0] * 3


def test_the_report_shows_the_lineage_of_the_runs_model(learned, tmp_path) -> None:
    _, output = learned
    _, md = write_report(output.out / "round_1", tmp_path / "report")
    text = md.read_text()
    assert "## Model lineage (rampnet learn)" in text
    assert "### Lineage of " in text and "round_0.json" in text
    lineage = next(t for t in markdown_tables(text) if t[0][0] == "round")
    assert [(row[0], row[2], row[3]) for row in lineage[1:]] == [("0", "101,102,103", "104")]


def test_identify_prints_a_models_lineage(learned, capsys) -> None:
    _, output = learned
    assert main(["identify", "--lineage", str(output.rounds[1].model)]) == 0
    printed = capsys.readouterr().out
    (table,) = markdown_tables(printed)
    assert [(row[0], row[2], row[3]) for row in table[1:]] == [
        ("0", "101,102,103", "104"), ("1", "301,302,303", "304")]  # fmt: skip
    assert main(["identify", "--lineage", str(output.out / "round_0" / "trajectories")]) == 2
    assert main(["identify", "--out", "x.json"]) == 2
    assert "identify needs --data and --out" in capsys.readouterr().err


# --------------------------------------------------------------------------- the round-0 folder
def test_round0_folder_is_reused(learned, scenario, tmp_path, capsys) -> None:
    """A folder of ALINEA runs is round 0: nothing runs, and its model is round 0's again."""
    _, output = learned
    folder = output.out / "round_0"
    config = LearnConfig(rounds=1, **_SMALL)
    again = run_learning(scenario, tmp_path / "l", config, round0=folder, progress=False)
    assert not (tmp_path / "l" / "round_0").exists()
    (entry,) = read_model_file(again.model_path).provenance["lineage"]
    assert Path(entry["results_folder"]) == folder.resolve()
    assert (entry["fit_seeds"], entry["holdout_seeds"]) == ([101, 102, 103], [104])
    assert entry["dither_veh_h"] == 150.0
    mine, theirs = read_model_file(again.model_path).model, read_model_file(output.rounds[0].model)
    np.testing.assert_array_equal(mine.a, theirs.model.a)
    # the command line does the same (exit code 0: the model was accepted)
    code = main(["learn", *_CLI_WINDOW, "--rounds", "1", "--round0", str(folder),
                 "--round0-seeds", "101,102,103", "--round0-holdout", "104",
                 "--out", str(tmp_path / "cli")])  # fmt: skip
    printed = capsys.readouterr().out
    assert code == (0 if again.accepted else 1)
    assert [row[0] for row in markdown_tables(printed)[0][1:]] == ["0"]
    assert "stopped: the round budget (--rounds 1)" in printed
    assert (
        tmp_path / "cli" / ("model.json" if again.accepted else "model.rejected.json")
    ).is_file()


def test_resume_reuses_finished_rounds_and_names_a_missing_file(learned, scenario, tmp_path):
    _, output = learned
    folder = tmp_path / "alinea"
    shutil.copytree(output.out / "round_0" / "trajectories", folder / "trajectories")
    config = LearnConfig(rounds=1, **_SMALL)
    first = run_learning(scenario, tmp_path / "l", config, round0=folder, progress=False)
    with pytest.raises(ConfigError, match="holds learning rounds already: pass --resume"):
        run_learning(scenario, tmp_path / "l", config, round0=folder, progress=False)
    stamp = first.rounds[0].model.stat().st_mtime_ns
    again = run_learning(scenario, tmp_path / "l", config, round0=folder, resume=True,
                         progress=False)  # fmt: skip
    assert again.rounds == first.rounds and first.rounds[0].model.stat().st_mtime_ns == stamp
    other = dataclasses.replace(config, round_weights="decay:0.5")
    with pytest.raises(ConfigError, match=r"other settings \(round_weights\)"):
        run_learning(scenario, tmp_path / "l", other, round0=folder, resume=True, progress=False)
    gone = folder / "trajectories" / "alinea_seed102.npz"
    gone.unlink()
    with pytest.raises(
        DatasetError, match=re.escape(f"round 0: trajectory file '{gone.resolve()}'")
    ):
        run_learning(scenario, tmp_path / "l", config, round0=folder, resume=True, progress=False)


def test_served_input_reaches_the_trajectories_and_the_model(scenario, tmp_path) -> None:
    config = LearnConfig(rounds=1, input_kind="served", **_SMALL)
    output = run_learning(scenario, tmp_path / "s", config, progress=False)
    saved = read_model_file(output.rounds[0].model)
    assert saved.model.fit_info["input_kind"] == "served"
    assert saved.provenance["lineage"][0]["input_kind"] == "served"
    runs = json.loads((tmp_path / "s" / "round_0" / "runs.json").read_text())
    assert runs["controllers"] == ["alinea"]
    # a folder of served-flow runs is not round 0 of a learn on rates
    with pytest.raises(DatasetError, match=r"input kind\(s\) \['served'\], not 'rate'"):
        run_learning(scenario, tmp_path / "r", dataclasses.replace(config, input_kind="rate"),
                     round0=tmp_path / "s" / "round_0", progress=False)  # fmt: skip


# ------------------------------------------------------------------------------ stopping rule
def test_stop_reason_on_figures() -> None:
    assert stop_reason(2.0, 2.9) is None
    assert "stopped improving: 3 % for the new model vs 2.9 %" in stop_reason(3.0, 2.9)
    assert stop_reason(2.9, 2.9) is not None  # no better is no improvement
    assert "not finite" in stop_reason(float("inf"), 2.9)
    assert "not finite" in stop_reason(float("nan"), 2.9)
    assert stop_reason(2.9, float("inf")) is None
    assert stop_reason(2.7, 2.9, min_improvement=0.05) is None
    assert "by 10 %" in stop_reason(2.7, 2.9, min_improvement=0.1)


def test_choose_round_takes_the_lowest_accepted() -> None:
    errors = {0: 3.0, 1: 2.0, 2: 1.5, 3: 2.0}
    assert choose_round(errors, {0: True, 1: True, 2: False, 3: True})[0] == 1  # tie: earlier
    chosen, why = choose_round(errors, dict.fromkeys(errors, False))
    assert chosen == 2 and "none was accepted" in why
    assert choose_round({0: float("inf"), 1: 9.0}, {0: True, 1: True})[0] == 1
    with pytest.raises(ConfigError):
        choose_round({}, {})


def test_a_round_that_is_not_better_stops_the_loop(learned, scenario, tmp_path, monkeypatch):
    """Rounds 1 and 2 scripted (no SUMO): round 1 improves on round 0, round 2 does not, so a
    budget of 5 rounds ends after round 2 and round 1's model is chosen."""
    _, output = learned
    zero, one = output.rounds
    ran: list[int] = []
    scripted = {1: (2.0, 3.0), 2: (2.5, 2.4)}  # round: (new model's error, previous model's)

    def run_round(scenario, config, k, text, dither, out, *, resume, progress):
        ran.append(k)
        assert text.startswith("dmd-mpc:") and text.endswith("@rampnet")
        files = {
            s: p
            for s, p in zip(
                (*one.fit_seeds, *one.holdout_seeds),
                (*one.fit_files, *one.holdout_files),
                strict=True,
            )
        }
        return text, {s + 10 * (k - 1): p for s, p in files.items()}

    real_fit = learning._fit_round

    def fit_round(scenario, config, k, previous, run, out):
        if k == 0:
            return real_fit(scenario, config, k, previous, run, out)
        new, old = scripted[k]
        errors = dataclasses.replace(one.holdout, n_step_pct=new)
        return dataclasses.replace(one, round=k, holdout=errors, previous_holdout=dataclasses
                                   .replace(one.holdout, n_step_pct=old))  # fmt: skip

    monkeypatch.setattr(learning, "_run_round", run_round)
    monkeypatch.setattr(learning, "_fit_round", fit_round)
    config = LearnConfig(rounds=5, **_SMALL)
    result = run_learning(scenario, tmp_path / "l", config, round0=output.out / "round_0",
                          progress=False)  # fmt: skip
    assert ran == [1, 2] and [r.round for r in result.rounds] == [0, 1, 2]
    assert result.stop_reason.startswith("after round 2, the held-out N-step error stopped")
    assert result.latest_errors[1] == 2.4 and result.latest_errors[2] == 2.5
    assert result.chosen == 1


# ---------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"rounds": 0}, "--rounds must be an integer >= 1"),
        ({"rounds": -2}, "--rounds must be an integer >= 1"),
        ({"kind": "arx"}, "unknown model kind 'arx'"),
        ({"input_kind": "flow"}, "unknown input kind 'flow'"),
        ({"preset": "fast"}, "unknown MPC preset 'fast'"),
        ({"round_weights": "decay:0"}, "--round-weights must be equal, decay:G"),
        ({"round_weights": "decay:x"}, "--round-weights must be equal, decay:G"),
        ({"round_weights": "1,0.5"}, "lists 2 weights for 3 rounds"),
        ({"n_fit": 9, "n_holdout": 2}, "n_fit \\+ n_holdout must be <= 10"),
        ({"seed_base": 100}, "round 0's seeds \\[101, 102, 103, 104, 105, 106, 107\\] are also"),
        ({"dither_veh_h": -1.0}, "dither_veh_h must be >= 0"),
        ({"min_improvement": 1.0}, "min_improvement must be in \\[0, 1\\)"),
    ],
)
def test_bad_settings_are_config_errors(changes, message) -> None:
    with pytest.raises(ConfigError, match=message):
        LearnConfig(**changes)


def test_round_weights() -> None:
    assert RoundWeights.parse("equal").weight(0, 3) == 1.0
    decay = RoundWeights.parse("decay:0.5")
    assert [decay.weight(j, 2) for j in range(3)] == [0.25, 0.5, 1.0] and decay.label == "decay:0.5"
    listed = RoundWeights.parse("1,2,4")
    assert [listed.weight(j, 2) for j in range(3)] == [1.0, 2.0, 4.0] and listed.label == "1,2,4"
    assert LearnConfig(round_weights="1,2,4").weights == listed


def test_bad_round0_folders_are_named(scenario, learned, tmp_path) -> None:
    _, output = learned
    config = LearnConfig(rounds=1, **_SMALL)
    with pytest.raises(
        ConfigError, match=re.escape(f"--round0 folder '{tmp_path / 'nowhere'}' do")
    ):
        run_learning(scenario, tmp_path / "a", config, round0=tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(
        DatasetError, match=re.escape(f"--round0 folder '{tmp_path / 'empty'}' hol")
    ):
        run_learning(scenario, tmp_path / "a", config, round0=tmp_path / "empty")
    # NaN in a recorded trajectory: the loader refuses it, naming the file and the field
    bad = tmp_path / "nan" / "trajectories"
    shutil.copytree(output.out / "round_0" / "trajectories", bad)
    path = bad / "alinea_seed103.npz"
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays["x"][2, 0] = np.nan
    with path.open("wb") as fh:
        np.savez(fh, **arrays)
    with pytest.raises(DatasetError, match=r"alinea_seed103\.npz.*x\[2, 0\] = nan is not finite"):
        run_learning(scenario, tmp_path / "a", config, round0=tmp_path / "nan")
    assert not (tmp_path / "a").exists()


def test_the_command_line_exits_2_on_bad_input(tmp_path, capsys) -> None:
    out = ["--out", str(tmp_path / "o")]
    assert main(["learn", *_CLI_WINDOW, "--rounds", "0", *out]) == 2
    assert "--rounds must be an integer >= 1" in capsys.readouterr().err
    assert main(["learn", *_CLI_WINDOW, "--round0", str(tmp_path / "none"), *out]) == 2
    assert f"--round0 folder '{tmp_path / 'none'}' does not exist" in capsys.readouterr().err
    assert main(["learn", *_CLI_WINDOW, "--round-weights", "decay:-1", *out]) == 2
    for flag, value in (("--kind", "arx"), ("--input", "flow")):
        with pytest.raises(SystemExit) as exit_:
            main(["learn", "--scenario", "single", flag, value])
        assert exit_.value.code == 2
        assert "invalid choice" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_the_defaults() -> None:
    args = build_parser().parse_args(["learn", "--scenario", "single"])
    assert (args.kind, args.input_kind, args.rounds, args.preset) == (
        "sindyc",
        "rate",
        3,
        "rampnet",
    )
    assert (args.seed_base, args.n_fit, args.n_holdout) == (300, 5, 2)
    assert (args.round0_seeds, args.round0_holdout) == ([101, 102, 103, 104, 105], [106, 107])
    assert args.round_weights == "equal" and args.round0 is None and not args.resume
    config = LearnConfig()
    assert config.round_seeds(0) == ((101, 102, 103, 104, 105), (106, 107))
    assert config.round_seeds(1) == ((301, 302, 303, 304, 305), (306, 307))
    assert config.round_seeds(2) == ((311, 312, 313, 314, 315), (316, 317))
    assert HeldOutErrors.from_dict(
        HeldOutErrors(7, 1.0, float("inf"), 1.0, 2.0, False, (1,)).to_dict()
    ).n_step_pct == float("inf")
