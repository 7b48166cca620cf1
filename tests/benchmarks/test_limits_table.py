"""The limits table: per seed, the worst ramp against its storage, the share over the wait limit."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pandas as pd
import pytest

from rampnet.common.errors import ConfigError

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "limits_table.py"
_spec = importlib.util.spec_from_file_location("limits_table", _PATH)
limits = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(limits)

STORAGE = {"M1": 20.0, "M2": 10.0}


def _meters() -> pd.DataFrame:
    rows = []
    for seed, (q1, q2) in {1: (18.0, 9.0), 2: (25.0, 4.0), 3: (10.0, 12.0)}.items():
        rows += [{"controller": "a", "seed": seed, "meter": "M1", "max_queue_incl_backlog_veh": q1},
                 {"controller": "a", "seed": seed, "meter": "M2", "max_queue_incl_backlog_veh": q2},
                 {"controller": "a", "seed": seed, "meter": "M3",
                  "max_queue_incl_backlog_veh": 999.0}]  # fmt: skip
    return pd.DataFrame(rows)


def test_worst_meter_per_seed_and_the_counts() -> None:
    summary = pd.DataFrame({"controller": ["a"] * 3, "seed": [1, 2, 3],
                            "ramp_wait_over_limit_pct": [0.5, 0.2, 3.0]})  # fmt: skip
    frame = limits.limits_frame(_meters(), summary, STORAGE)
    # M3 gives no storage: left out, so its 999 vehicles never count
    assert list(frame.worst_meter) == ["M1", "M1", "M2"]
    assert list(frame.worst_ratio) == pytest.approx([0.9, 1.25, 1.2])
    text, table = limits.limits_table(frame)
    row = table.iloc[0]
    assert row["storage held (≤ 1×)"] == "1 / 3"  # only seed 1
    assert row["> 99 % within the wait limit"] == "2 / 3"  # seeds 1 and 2
    assert row["both held"] == "1 / 3"
    assert row["worst max queue / storage"] == "1.25 (M1, seed 2)"
    assert "| a " in text


def test_no_storage_given_is_a_clear_error() -> None:
    summary = pd.DataFrame({"controller": ["a"], "seed": [1], "ramp_wait_over_limit_pct": [0.0]})
    with pytest.raises(ConfigError, match="queue_limit_veh"):
        limits.limits_frame(_meters(), summary, {"X": 1.0})


def test_per_seed_names_the_worst_meter_and_what_it_did() -> None:
    meters = _meters()
    meters["green_share_pct"] = [100.0, 50.0, 0.0] * 3
    meters["mean_rate_veh_h"] = [1800.0, 900.0, 200.0] * 3
    meters["backlog_end_veh"] = [5.0, 0.0, 0.0] * 3
    summary = pd.DataFrame({"controller": ["a"] * 3, "seed": [1, 2, 3],
                            "ramp_wait_over_limit_pct": [0.5, 0.2, 3.0]})  # fmt: skip
    text, table = limits.per_seed_table(limits.limits_frame(meters, summary, STORAGE), meters)
    assert list(table.worst_meter) == ["M1", "M1", "M2"]
    assert list(table.green_share_pct) == [100.0, 100.0, 50.0]
    assert list(table.mean_rate_veh_h) == [1800.0, 1800.0, 900.0]
    assert "| a " in text and "M2" in text
    with pytest.raises(ConfigError, match="backlog_end_veh"):
        limits.per_seed_table(limits.limits_frame(meters, summary, STORAGE),
                              meters.drop(columns="backlog_end_veh"))  # fmt: skip
