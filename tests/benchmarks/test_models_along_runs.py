"""Models judged along kept runs: the same figures as a model file's own validation."""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from rampnet.common.errors import RampnetError

_ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location(
    "models_along_runs", _ROOT / "benchmarks" / "models_along_runs.py"
)
along = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(along)

FOLDER = _ROOT / "benchmarks" / "results" / "learn_bottleneck_round0"
MODEL = FOLDER / "models" / "sindyc.json"


def test_on_its_held_out_runs_a_model_scores_what_its_validation_recorded(tmp_path: Path) -> None:
    saved = json.loads(MODEL.read_text())
    held_out = saved["provenance"]["holdout_seeds"]
    (tmp_path / "runs").mkdir()
    for seed in held_out:
        shutil.copy(FOLDER / "runs" / f"alinea_seed{seed}.json", tmp_path / "runs")
    errors = along.errors_along_runs([tmp_path], {"round 0": MODEL, "again": MODEL})
    validation = saved["validation"]
    for h in (1, 4, 7):
        at = errors[(errors.model == "round 0") & (errors.horizon == h)]
        assert at.rmse_pct.mean() == pytest.approx(validation["mean_rmse_pct"][str(h)], rel=1e-9)
        assert at.persistence_rmse_pct.mean() == pytest.approx(
            validation["mean_persistence_rmse_pct"][str(h)], rel=1e-9
        )
    same = errors.groupby("model").rmse_pct.apply(np.array)
    np.testing.assert_array_equal(same["round 0"], same["again"])
    text = along.table(errors)
    assert text.splitlines()[2].startswith("| round 0 | rate | 2 | 1.71 (2.05) |")


def test_the_table_is_rebuilt_from_the_csv(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert along.main(["--runs", str(FOLDER), "--models", f"m={MODEL}", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert along.main(["--table", str(out / "along_runs.csv")]) == 0
    assert capsys.readouterr().out == printed == (out / "along_runs.md").read_text()


def test_a_folder_without_runs_is_named(tmp_path: Path) -> None:
    with pytest.raises(RampnetError, match="no run files"):
        along.errors_along_runs([tmp_path], {"m": MODEL})


def test_only_the_seeds_asked_for(tmp_path: Path) -> None:
    errors = along.errors_along_runs([FOLDER], {"m": MODEL}, seeds={106, 107})
    assert set(errors.runs) == {2}
    with pytest.raises(RampnetError, match=r"no run of seeds \[9\]"):
        along.errors_along_runs([FOLDER], {"m": MODEL}, seeds={9})
