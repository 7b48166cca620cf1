"""``rampnet identify`` options: cross-validated by default, numbers selectable (no SUMO)."""

from __future__ import annotations

from pathlib import Path

import pytest

from coordinator.identification.dataset import save_trajectory
from coordinator.identification.model_io import read_model_file
from coordinator.identification.synthetic import CorridorConfig, corridor_dataset
from rampnet.cli import main


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("runs")
    for traj in corridor_dataset(CorridorConfig(n=3, steps=25), range(5)):
        save_trajectory(traj, root / f"alinea_seed{traj.seed}.npz")
    return root


def test_identify_cross_validates_by_default(data: Path, tmp_path: Path, capsys) -> None:
    code = main(["identify", "--data", str(data), "--out", str(tmp_path / "m.json"),
                 "--kind", "dmdc"])  # fmt: skip
    saved = read_model_file(tmp_path / "m.json")
    assert code == (0 if saved.accepted else 1)
    selection = saved.model.fit_info["selection"]
    assert selection["method"] == "cv" and selection["folds"] == [[0], [1], [2]]
    assert saved.provenance["holdout_seeds"] == [3, 4]
    out = capsys.readouterr().out
    assert f"rank {selection['chosen']} chosen by leave-one-seed-out cross-validation" in out
    assert "| rank | score 1/4/7 (%) |" in out


def test_identify_takes_numbers(data: Path, tmp_path: Path) -> None:
    main(["identify", "--data", str(data), "--out", str(tmp_path / "d.json"), "--kind", "dmdc",
          "--rank", "2"])  # fmt: skip
    assert read_model_file(tmp_path / "d.json").model.config.rank == 2
    main(["identify", "--data", str(data), "--out", str(tmp_path / "s.json"),
          "--threshold", "0.5"])  # fmt: skip
    saved = read_model_file(tmp_path / "s.json")
    assert saved.model.config.threshold == 0.5 and "selection" not in saved.model.fit_info
    with pytest.raises(SystemExit):
        main(["identify", "--data", str(data), "--out", str(tmp_path / "x.json"),
              "--threshold", "lots"])  # fmt: skip
