"""What ``rampnet compare`` prints of a short real comparison on `single` that fits its MPC's
model itself: the model's validation verdict."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest

from rampnet.cli.main import main


@pytest.fixture(scope="module")
def compared(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """The folder and the console output of a comparison of none and dmd-mpc (model fitted
    from three ALINEA training runs; rejected on so little data, run anyway)."""
    out = tmp_path_factory.mktemp("console")
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main([
            "compare", "--scenario", "single", "--controllers", "none,dmd-mpc", "--seeds", "1",
            "--train-seeds", "101,102,103", "--duration", "240", "--burn-in", "120",
            "--allow-rejected", "--out", str(out), "--no-progress",
        ])  # fmt: skip
    assert code == 0
    return out, printed.getvalue()


def _mean(record: dict, key: str, horizon: int) -> str:
    value = record[key][str(horizon)]
    return "–" if value is None else f"{value:.2f} %"


def test_one_line_per_fitted_model_from_its_validation_record(compared) -> None:
    out, printed = compared
    lines = [line for line in printed.splitlines() if line.startswith("identification: ")]
    records = sorted((out / "models").glob("*.validation.json"))
    assert len(lines) == len(records) == 1
    doc = json.loads(records[0].read_text())
    v = doc["validation"]
    n = v["config"]["reject_horizon"]
    verdict = "accepted" if v["accepted"] else f"rejected ({'; '.join(v['reasons'])})"
    assert lines[0] == (
        f"identification: dmdc model {doc['model']}: {verdict} by its validation; on "
        f"{len(v['trajectories'])} held-out trajectories 1-step RMSE "
        f"{_mean(v, 'mean_rmse_pct', 1)} vs persistence {_mean(v, 'mean_persistence_rmse_pct', 1)}"
        f", {n}-step RMSE {_mean(v, 'mean_rmse_pct', n)} vs persistence "
        f"{_mean(v, 'mean_persistence_rmse_pct', n)} (mean over stations)"
    )
    assert "1-step RMSE –" not in lines[0]  # a 1-step error there is


def test_an_unreadable_validation_record_is_named(tmp_path: Path) -> None:
    from rampnet.common.errors import ConfigError
    from rampnet.compare.model_lines import validation_line

    broken = tmp_path / "m.validation.json"
    broken.write_text(json.dumps({"kind": "dmdc", "validation": {}}))
    with pytest.raises(ConfigError, match=r"m\.validation\.json: not a readable validation"):
        validation_line(broken)
