"""What ``rampnet compare`` prints of a short real comparison on `single` that fits its MPC's
model itself: the model's validation verdict, and the warnings SUMO logged per run."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest

from rampnet.cli.main import main


@pytest.fixture(scope="module")
def compared(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """The folder and the console output of a comparison of none, fixed:200 and dmd-mpc (model
    fitted from three ALINEA training runs; rejected on so little data, run anyway). On seed 2
    the fixed rate makes a vehicle brake hard at the meter: SUMO warns."""
    out = tmp_path_factory.mktemp("console")
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main([
            "compare", "--scenario", "single", "--controllers", "none,dmd-mpc,fixed:200",
            "--seeds", "2",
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


def _warnings(log: Path) -> int:
    return sum(line.startswith("Warning: ") for line in log.read_text().splitlines())


def test_sumo_warnings_are_logged_counted_and_shown(compared) -> None:
    from rampnet.cli.console import sumo_warnings_line

    out, printed = compared
    counts = {}
    for run in sorted((out / "runs").glob("*.json")) + sorted((out / "training/runs").glob("*")):
        record = json.loads(run.read_text())
        folder = run.parent.parent / "sumo" / run.stem.replace(":", "_")
        log = folder / "sumo.log"
        assert "Simulation version" in log.read_text()  # SUMO's own messages
        assert record["sumo_warnings"] == _warnings(log)
        counts[log.relative_to(out).as_posix()] = record["sumo_warnings"]
    assert len(counts) == 6  # three runs and three training runs
    assert counts["sumo/fixed-200_seed2/sumo.log"] >= 1  # logged though the console is quiet
    total = sum(counts.values())
    line = next(line for line in printed.splitlines() if "SUMO warning" in line)
    assert line == sumo_warnings_line(counts)
    assert line.startswith(f"{total} SUMO warnings over 6 runs, in ")
    assert "sumo/fixed-200_seed2/sumo.log (" in line and "none_seed2" not in line
    runs = json.loads((out / "runs.json").read_text())["runs"]
    assert {r["controller"]: r["sumo_warnings"] for r in runs}["fixed:200"] == counts[
        "sumo/fixed-200_seed2/sumo.log"
    ]


def test_the_warnings_line_without_warnings_or_logs() -> None:
    from rampnet.cli.console import sumo_warnings_line

    assert sumo_warnings_line({"sumo/a_seed1/sumo.log": 0}) == (
        "no SUMO warnings over 1 run (logs in sumo/<run>/sumo.log)"
    )
    assert sumo_warnings_line({"sumo/a_seed1/sumo.log": 2, "sumo/b_seed1/sumo.log": None}) == (
        "2 SUMO warnings over 1 run, in sumo/a_seed1/sumo.log (2); 1 run without a SUMO log"
    )


def test_a_run_without_an_output_folder_keeps_no_log(tmp_path: Path) -> None:
    from rampnet.sim.sumo_log import count_warnings, log_options

    assert log_options(None) == ()  # no --message-log / --error-log: warnings stay off
    assert log_options(tmp_path) == (("message-log", str(tmp_path / "sumo.log")),
                                     ("error-log", str(tmp_path / "sumo.log")))  # fmt: skip
    assert count_warnings(tmp_path / "sumo.log") is None


def test_the_report_lists_the_warnings_per_run(compared, tmp_path: Path) -> None:
    from rampnet.report.page import write_report
    from tests.markdown import has_row

    out, _ = compared
    _, md = write_report(out, tmp_path / "rep")
    record = json.loads((out / "runs" / "fixed-200_seed2.json").read_text())
    text = md.read_text(encoding="utf-8")
    assert "SUMO warnings" in text
    row = next(r for r in text.splitlines() if r.startswith("| fixed:200 ") and "| 2 " in r)
    assert row.rstrip(" |").endswith(str(record["sumo_warnings"])), row
    assert has_row(text, "fixed:200", "2")
