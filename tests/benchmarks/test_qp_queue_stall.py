"""The diagnosis of OSQP on the ramp-aware QPs (benchmarks/qp_queue_stall.py)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pandas as pd

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "qp_queue_stall.py"
_spec = importlib.util.spec_from_file_location("qp_queue_stall", _PATH)
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


def test_removing_the_queues_leaves_the_tracking_qp_of_the_study(tmp_path: Path) -> None:
    assert bench.main(["--states", "1", "--max-iter", "4000", "--out", str(tmp_path)]) == 0
    qps = pd.read_csv(tmp_path / "qps.csv").set_index("qp")
    assert list(qps.index) == ["rampnet", "decoupled", "decoupled, queues removed", "study"]
    # corridor:100, horizon 4: the study's QP has x (400), v (400) and slacks (400) and the
    # queue-free decoupled QP is the same size, rows and all
    removed, study = qps.loc["decoupled, queues removed"], qps.loc["study"]
    assert (
        (removed["variables"], removed["rows"])
        == (study["variables"], study["rows"])
        == (
            1200,
            2000,
        )
    )
    assert qps.loc["decoupled", "variables"] == 2000  # + 400 queue states and 400 slacks
    assert removed["status"] == "solved" and removed["max_rate_diff_veh_h"] >= 0
    assert (tmp_path / "table.md").read_text() == bench.table(tmp_path)
