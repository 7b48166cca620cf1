"""The identify pipeline end to end on synthetic corridor runs saved as trajectory files."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from rampnet.common.errors import ConfigError, DatasetError
from rampnet.coordinator.identification.dataset import save_trajectory
from rampnet.coordinator.identification.identify import choose_holdout, identify
from rampnet.coordinator.identification.model_io import read_model_file
from rampnet.coordinator.identification.synthetic import (
    CorridorConfig,
    corridor_dataset,
    corridor_topology,
)
from tests.coordinator.helpers import known_dataset


@pytest.fixture(scope="module")
def results_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("compare")
    data = corridor_dataset(CorridorConfig(n=5, steps=30), range(14))
    for traj in data:
        save_trajectory(traj, root / "trajectories" / f"alinea_seed{traj.seed}.npz")
    return root


@pytest.mark.parametrize(
    ("kind", "library", "parameter"),
    [("sindyc", "full", "threshold"), ("sindyc", "local", "threshold"), ("dmdc", "full", "rank")],
)
def test_identify_writes_model_report_and_figure(
    results_dir: Path, tmp_path: Path, kind: str, library: str, parameter: str
) -> None:
    out = tmp_path / "out" / "model.json"
    result = identify(
        [results_dir],
        out,
        kind=kind,
        library=library,
        topology=corridor_topology(5),
        holdout_seeds=[12, 13],
    )
    assert result.model_path == out and out.is_file()
    assert result.report_path == tmp_path / "out" / "model.validation.json"
    assert result.figure_path.read_bytes()[:4] == b"\x89PNG"
    assert result.holdout_seeds == (12, 13)
    assert set(result.fit_seeds).isdisjoint(result.holdout_seeds)
    saved = read_model_file(out, expect_stations=("S1", "S2", "S3", "S4", "S5"))
    assert saved.model.kind == kind
    assert saved.provenance["fit"]["seeds"] == list(range(12))
    assert saved.provenance["holdout_seeds"] == [12, 13]
    assert len(saved.targets) == 5
    assert saved.validation["accepted"] == result.accepted
    report = json.loads(result.report_path.read_text())
    assert report["validation"]["horizons"] == [1, 4, 7]
    assert report["holdout_seeds"] == [12, 13]
    assert result.accepted, result.validation.reasons  # default (tuned) settings, every kind
    # the sparsity was cross-validated over the fitting seeds only (10 groups of the 12)
    selection = saved.model.fit_info["selection"]
    assert selection == report["fit_info"]["selection"] == result.selection.to_dict()
    assert selection["method"] == "cv" and selection["parameter"] == parameter
    assert sorted(s for fold in selection["folds"] for s in fold) == list(range(12))
    assert len(selection["table"]) == (9 if kind == "sindyc" else 11)  # ranks 1 .. 5 + 5 + 1
    value = saved.model.config.threshold if kind == "sindyc" else saved.model.config.rank
    assert selection["chosen"] == value
    assert result.selection.table() in result.summary()


def test_local_library_needs_a_network(results_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="needs the network"):
        identify([results_dir], tmp_path / "m.json", library="local")


def test_given_threshold_rank_and_default_holdout(results_dir: Path, tmp_path: Path) -> None:
    result = identify([results_dir], tmp_path / "m.json", threshold=1e-3)
    assert result.model.config.threshold == 1e-3 and result.selection is None
    assert "selection" not in result.model.fit_info
    assert result.holdout_seeds == (12, 13)
    assert identify([results_dir], tmp_path / "d.json", kind="dmdc", rank=3).model.config.rank == 3
    full = identify([results_dir], tmp_path / "f.json", kind="dmdc", rank="full")
    assert full.model.config.rank is None and full.model.fit_info["rank"] == 11
    with pytest.raises(ConfigError, match="threshold must be"):
        identify([results_dir], tmp_path / "m.json", threshold="auto")
    with pytest.raises(ConfigError, match="rank must be"):
        identify([results_dir], tmp_path / "m.json", kind="dmdc", rank=2.5)


def test_a_model_the_data_cannot_carry_is_rejected(tmp_path: Path) -> None:
    """Two fitting runs of 4 transitions: 8 samples for 18 terms per station at threshold 0."""
    for traj in known_dataset(seeds=[1, 2], steps=5, noise_pct=0.05):
        save_trajectory(traj, tmp_path / "data" / f"fit{traj.seed}.npz")
    for traj in known_dataset(seeds=[8, 9], steps=30, noise_pct=0.05):
        save_trajectory(traj, tmp_path / "data" / f"test{traj.seed}.npz")
    result = identify([tmp_path / "data"], tmp_path / "m.json", threshold=0.0)
    assert result.holdout_seeds == (8, 9) and not result.accepted
    reason = "54 nonzero coefficients from 24 data values (8 fitting samples x 3 stations)"
    assert reason in result.validation.reasons[0]
    # Never at the --out path: beside it, named so, with its report and figure.
    assert not (tmp_path / "m.json").exists()
    assert result.model_path == tmp_path / "m.rejected.json"
    assert result.report_path == tmp_path / "m.rejected.validation.json"
    assert result.figure_path == tmp_path / "m.rejected.derivative_fit.png"
    assert reason in read_model_file(result.model_path).validation["reasons"][0]
    report = json.loads(result.report_path.read_text())
    assert report["model"] == str(result.model_path) and not report["validation"]["accepted"]
    assert result.figure_path.is_file()


def test_choose_holdout() -> None:
    assert choose_holdout([3, 1, 2], None) == (2, 3)
    assert choose_holdout(range(10), 0.2) == (8, 9)
    assert choose_holdout([1, 2], 0.9) == (2,)
    assert choose_holdout([1, 2, 3], [1]) == (1,)
    with pytest.raises(DatasetError, match="at least two seeds"):
        choose_holdout([4], None)
    with pytest.raises(DatasetError, match="at least three seeds"):
        choose_holdout([4, 5], None)
    with pytest.raises(DatasetError, match="not in the data"):
        choose_holdout([1, 2], [5])
    with pytest.raises(DatasetError, match="nothing left"):
        choose_holdout([1, 2], [1, 2])
    with pytest.raises(ConfigError, match="fraction"):
        choose_holdout([1, 2], 1.5)


@pytest.mark.parametrize("kind", ["sindyc", "dmdc"])
def test_the_model_file_says_which_input_it_was_fitted_on(tmp_path: Path, kind: str) -> None:
    """The same runs saved once as rates and once as served flows: each model records its
    input kind in ``fit_info`` (kept by the file) and its data's in the provenance."""
    for traj in corridor_dataset(CorridorConfig(n=3, steps=25), range(5)):
        save_trajectory(traj, tmp_path / "rate" / f"alinea_seed{traj.seed}.npz")
        served = dataclasses.replace(traj, input_kind="served")
        save_trajectory(served, tmp_path / "served" / f"alinea_seed{traj.seed}.npz")
    for input_kind in ("rate", "served"):
        result = identify([tmp_path / input_kind], tmp_path / f"{input_kind}.json", kind=kind,
                          threshold=0.1, rank=2)  # fmt: skip
        assert result.model.fit_info["input_kind"] == input_kind
        saved = read_model_file(result.model_path)
        assert saved.model.fit_info["input_kind"] == input_kind
        assert saved.provenance["fit"]["input_kind"] == input_kind
        assert saved.provenance["holdout"]["input_kind"] == input_kind
        report = json.loads(result.report_path.read_text())
        assert report["fit_info"]["input_kind"] == input_kind
    with pytest.raises(DatasetError, match="must all carry rates or all served flows"):
        identify([tmp_path / "rate", tmp_path / "served"], tmp_path / "mixed.json", kind=kind)
