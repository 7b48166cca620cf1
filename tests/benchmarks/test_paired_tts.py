"""benchmarks/paired_tts.py: per-seed differences to the baseline, and its refusals."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pandas as pd
import pytest

from tests.markdown import markdown_rows

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "paired_tts.py"
_spec = importlib.util.spec_from_file_location("paired_tts", _PATH)
paired_tts = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(paired_tts)


def _summary(rows: list[tuple[str, int, float]]) -> pd.DataFrame:
    return pd.DataFrame(
        [
            {"controller": c, "seed": s, "tts_veh_h": t, "throughput_veh": 100.0,
             "ramp_wait_mean_s": 10.0, "mean_green_share_pct": 50.0}
            for c, s, t in rows
        ]
    )  # fmt: skip


def test_differences_are_paired_by_seed() -> None:
    # TTS spreads widely over seeds, the difference to the baseline does not.
    summary = _summary([("none", 1, 100.0), ("none", 2, 200.0), ("a", 2, 210.0), ("a", 1, 110.0)])
    table = paired_tts.paired_table(summary, "none")
    row = next(cells for cells in markdown_rows(table) if cells[0] == "a")
    assert row[1:4] == ["160.0 ± 70.7", "+10.0 ± 0.0", "+7.5 ± 3.5"]


def test_missing_baseline_or_seed_is_refused() -> None:
    with pytest.raises(ValueError, match="baseline 'none' is not among"):
        paired_tts.paired_table(_summary([("a", 1, 1.0)]), "none")
    with pytest.raises(ValueError, match=r"'a' ran on seeds \[1, 3\]"):
        paired_tts.paired_table(_summary([("none", 1, 1.0), ("a", 1, 1.0), ("a", 3, 1.0)]), "none")
