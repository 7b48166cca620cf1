"""``rampnet recipe``: the training runs are the ones ``rampnet compare`` makes, identification
from them (or from ``--data``) gives the same models, and a model is shipped only when every one
was accepted; the example script runs the same program."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rampnet.cli.main import build_parser, main
from rampnet.networks import registry
from rampnet.train.recipe import DEFAULT_SEEDS, make_models

_SCRIPT = Path(__file__).resolve().parents[3] / "examples" / "make_glendale_model.py"


def _model_body(path: Path) -> dict:
    """What a model file says of the model: its coefficients, stations, meters and targets
    (not where it was written nor how long the fit took)."""
    doc = json.loads(path.read_text())
    keys = ("kind", "station_ids", "meter_ids", "interval_s", doc["kind"], "targets")
    return {key: doc[key] for key in keys}


@pytest.fixture(scope="module")
def recipe_run(single_models, tmp_path_factory):
    """The recipe on the conftest's `single` window, its training seeds and dither (what
    ``rampnet compare`` trained its MPC models on), not shipped."""
    scenario, _, _ = single_models
    out = tmp_path_factory.mktemp("recipe")
    made = make_models(scenario, out, seeds=(101, 102, 103), dither_veh_h=100.0, jobs=2,
                       ship=False, progress=False)  # fmt: skip
    return scenario, out, made


def test_training_runs_are_those_of_compare(single_models, recipe_run) -> None:
    _, compared, _ = single_models
    _, out, _ = recipe_run
    for seed in (101, 102, 103):
        name = f"alinea_seed{seed}.npz"
        ours = np.load(out / "training" / "trajectories" / name)
        theirs = np.load(compared / "training" / "trajectories" / name)
        for key in ("x", "u", "flow"):
            np.testing.assert_array_equal(ours[key], theirs[key])
        assert (out / "training" / "runs" / f"alinea_seed{seed}.json").is_file()
    assert (out / "training" / "summary.csv").is_file()


def test_models_are_made_and_data_reproduces_them(recipe_run, tmp_path, monkeypatch) -> None:
    scenario, out, made = recipe_run
    assert list(made.fitted) == ["sindyc", "dmdc"] and made.shipped == {}
    for kind, result in made.fitted.items():
        stem = f"single_{kind}" + ("" if result.accepted else ".rejected")
        assert result.model_path == out / f"{stem}.json" and result.model_path.is_file()
    # The same trajectories again (--data): the same models; shipped only if all were accepted.
    monkeypatch.setattr(registry, "MODELS_DIR", tmp_path / "models")
    again = make_models(scenario, tmp_path / "again", data=[out / "training" / "trajectories"],
                        ship=True, progress=False)  # fmt: skip
    assert not (tmp_path / "again" / "training").exists()  # nothing was run
    for kind, result in again.fitted.items():
        assert _model_body(result.model_path) == _model_body(made.fitted[kind].model_path)
    if again.rejected:
        assert again.shipped == {} and not (tmp_path / "models").exists()
    else:
        assert sorted(p.name for p in (tmp_path / "models").iterdir()) == [
            "single_dmdc.json", "single_sindyc.json"]  # fmt: skip
        for kind, path in again.shipped.items():
            assert path.read_bytes() == again.fitted[kind].model_path.read_bytes()


def test_models_are_shipped_only_when_every_one_was_accepted(tmp_path, monkeypatch) -> None:
    from types import SimpleNamespace

    from rampnet.coordinator.identification import identify as identification

    verdicts = {"sindyc": True, "dmdc": True}

    def fake_identify(data, out, *, kind, scenario, holdout_seeds):
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(f"{kind} from {data} holdout {holdout_seeds}")
        return SimpleNamespace(accepted=verdicts[kind], model_path=out)

    monkeypatch.setattr(identification, "identify", fake_identify)
    monkeypatch.setattr(registry, "MODELS_DIR", tmp_path / "models")
    scenario = SimpleNamespace(name="glendale")
    made = make_models(scenario, tmp_path / "w", data=[tmp_path / "t"], holdout=[109, 110])
    assert made.rejected == [] and set(made.shipped) == {"sindyc", "dmdc"}
    for kind in ("sindyc", "dmdc"):
        shipped = tmp_path / "models" / f"glendale_{kind}.json"
        assert made.shipped[kind] == shipped
        assert shipped.read_text() == f"{kind} from {[tmp_path / 't']} holdout [109, 110]"
    verdicts["dmdc"] = False
    (tmp_path / "models").rename(tmp_path / "before")
    made = make_models(scenario, tmp_path / "w", data=[tmp_path / "t"])
    assert made.rejected == ["dmdc"] and made.shipped == {} and not (tmp_path / "models").exists()
    made = make_models(scenario, tmp_path / "w", data=[tmp_path / "t"], ship=False)
    assert made.shipped == {}


def test_recipe_command_exit_code_says_whether_all_were_accepted(
    recipe_run, tmp_path, monkeypatch, capsys
) -> None:
    _, out, made = recipe_run
    monkeypatch.setattr(registry, "MODELS_DIR", tmp_path / "models")
    code = main(["recipe", "--scenario", "single", "--data", str(out / "training" / "trajectories"),
                 "--out", str(tmp_path / "m"), "--no-ship"])  # fmt: skip
    printed = capsys.readouterr().out
    if made.rejected:
        assert code == 1 and f"REJECTED: {made.rejected}; nothing shipped" in printed
    else:
        assert code == 0 and "sindyc: accepted: " in printed and "(not shipped)" in printed
    assert not (tmp_path / "models").exists()


def test_the_defaults_are_the_shipped_models_recipe() -> None:
    args = build_parser().parse_args(["recipe"])
    expected = ("glendale", list(range(101, 111)), 150.0, 2)
    assert (args.scenario, args.seeds, args.dither, args.jobs) == expected
    assert args.ship and args.out is None and args.holdout is None and args.data is None
    assert DEFAULT_SEEDS == tuple(range(101, 111))
    work = build_parser().parse_args(["recipe", "--work", "w", "--holdout", "109,110"])
    assert work.out == Path("w") and work.holdout == [109, 110]  # the example's old flag name
    with pytest.raises(SystemExit):
        build_parser().parse_args(["recipe", "--seeds", "1,1"])


def test_the_example_script_runs_the_same_program() -> None:
    done = subprocess.run([sys.executable, str(_SCRIPT), "--help"], capture_output=True,
                          text=True, timeout=120, check=True)  # fmt: skip
    assert done.stdout.startswith("usage: make_glendale_model.py")
    for option in ("--holdout", "--dither", "--jobs", "--data", "--ship, --no-ship"):
        assert option in done.stdout
