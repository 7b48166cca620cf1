"""The report's list of an online learner's verdicts, from run files and the coordinator's log."""

from __future__ import annotations

import json

import pytest

from rampnet.common.errors import ConfigError
from rampnet.report.blocks import Table
from rampnet.report.learning import model_event_blocks, model_events

EVENT = {"k": 7, "version": 1, "accepted": True, "reason": "1-step 1.0 < 2.0 %",
         "candidate_rmse_1_pct": 1.0, "current_rmse_1_pct": 2.0, "persistence_rmse_1_pct": 3.0,
         "candidate_rmse_n_pct": 1.5, "current_rmse_n_pct": 2.5, "persistence_rmse_n_pct": 3.5,
         "fit_steps": 12}  # fmt: skip


def test_events_of_run_files_and_of_the_coordinator(tmp_path) -> None:
    (tmp_path / "runs").mkdir()
    rejected = {**EVENT, "k": 12, "accepted": False, "reason": "N-step not below"}
    solver = [{}, {"model_version": 0}, {"model_event": EVENT}, {"model_event": rejected}]
    record = {"controller": "dmd-mpc:m.json+learn", "seed": 3, "solver": solver}
    (tmp_path / "runs" / "a.json").write_text(json.dumps(record))
    (tmp_path / "runs" / "b.json").write_text(json.dumps({"controller": "alinea", "seed": 3,
                                                         "solver": [{}]}))  # fmt: skip
    (tmp_path / "coordinator").mkdir()
    (tmp_path / "coordinator" / "model_events.jsonl").write_text(json.dumps(EVENT) + "\n")
    runs = model_events(tmp_path)
    assert list(runs) == ["dmd-mpc:m.json+learn seed 3", "coordinator"]
    assert [e["k"] for e in runs["dmd-mpc:m.json+learn seed 3"]] == [7, 12]
    blocks = model_event_blocks(tmp_path)
    assert "3 candidates judged over 2 runs, 2 swapped in" in blocks[1].text
    table = blocks[2]
    assert isinstance(table, Table)
    assert list(table.frame["verdict"]) == ["swapped in", "rejected", "swapped in"]
    assert table.frame.iloc[0]["1-step RMSE cand. / current / persistence (%)"] == (
        "1.000 / 2.000 / 3.000"
    )


def test_no_learner_no_section_and_a_broken_file_is_named(tmp_path) -> None:
    assert model_event_blocks(tmp_path) == []
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "x.json").write_text("{not json")
    with pytest.raises(ConfigError, match="x.json"):
        model_events(tmp_path)
