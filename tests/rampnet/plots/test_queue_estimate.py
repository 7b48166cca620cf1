"""The queue-estimate figure and the report's section, on time series with and without loops."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rampnet.plots.context import PlotContext
from rampnet.plots.queue_estimate import (
    estimated_meters,
    queue_estimate_errors,
    queue_estimate_plot,
)
from rampnet.report.blocks import Image, Table, Text
from rampnet.report.figures import EXACT_QUEUE_NOTE, _queue_estimate_blocks


def _series(estimate: bool) -> pd.DataFrame:
    rows = []
    for seed in (1, 2):
        for k in range(20):
            true = float(k % 10)
            for mid, off in (("M1", 1.0), ("M2", -2.0)):
                rows.append({"controller": "alinea", "seed": seed, "k": k, "element": "meter",
                             "id": mid, "queue_veh": true,
                             "queue_estimate_veh": true + off if estimate else np.nan,
                             "queue_between_loops_veh": true if estimate else np.nan})  # fmt: skip
    return pd.DataFrame(rows)


def test_errors_per_meter_against_the_storage_between_the_loops() -> None:
    ts = _series(True)
    errors = queue_estimate_errors(ts, PlotContext(loop_storage_veh={"M1": 20.0, "M2": 40.0}))
    assert list(errors["meter"]) == ["M1", "M2"]
    assert errors["p95_error_veh"].tolist() == pytest.approx([1.0, 2.0])
    assert errors["p95_error_pct_of_storage"].tolist() == pytest.approx([5.0, 5.0])
    assert errors["intervals"].tolist() == [40, 40]
    assert queue_estimate_plot(ts, PlotContext()) is not None


def test_the_report_says_exact_counts_without_loops(tmp_path: Path) -> None:
    ts = _series(False)
    assert (
        estimated_meters(ts) == []
        and estimated_meters(ts.drop(columns=["queue_estimate_veh"])) == []
    )
    assert queue_estimate_plot(ts, PlotContext()) is None
    blocks = _queue_estimate_blocks(ts, PlotContext(), tmp_path)
    assert any(isinstance(b, Text) and EXACT_QUEUE_NOTE in b.text for b in blocks)
    assert not any(isinstance(b, Image) for b in blocks)
    assert EXACT_QUEUE_NOTE == "exact queue count (no queue loops declared)"


def test_the_report_shows_the_estimate_where_loops_are_declared(tmp_path: Path) -> None:
    blocks = _queue_estimate_blocks(_series(True), PlotContext(), tmp_path)
    (image,) = [b for b in blocks if isinstance(b, Image)]
    assert image.path.is_file() and image.path.name == "queue_estimate.png"
    (table,) = [b for b in blocks if isinstance(b, Table)]
    assert list(table.frame.index) == ["M1", "M2"]
