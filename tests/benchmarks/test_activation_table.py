"""The activation table: when each meter switched on, against when its station passed the target."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from rampnet.common.errors import ConfigError

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "activation_table.py"
_spec = importlib.util.spec_from_file_location("activation_table", _PATH)
activation = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(activation)


def _run(occupancy: list[list[float]], dark: list[list[bool]]) -> dict:
    measurements = [{"k": k - 1, "occupancy_pct": occ, "dark": d}
                    for k, (occ, d) in enumerate(zip(occupancy, dark, strict=True))]  # fmt: skip
    return {"controller": "alinea", "seed": 1, "measurements": measurements}


def test_switch_on_by_the_downstream_station_in_time_and_a_late_one() -> None:
    # stations S1, S2 (downstream of S1), S3; meter A's zone is S1 + S2, meter B's S3 alone
    occupancy = [[5, 5, 5], [6, 13, 6], [16, 20, 10], [20, 25, 18], [22, 25, 20]]
    dark = [[True, True], [True, True], [False, True], [False, True], [False, False]]
    frame = activation.activation_frame([_run(occupancy, dark)], ["A", "B"],
                                        ["S1", "S2", "S3"], [(0, 1), (2,)], 15.0)  # fmt: skip
    a, b = frame.iloc[0], frame.iloc[1]
    # A runs from k = 1, switched by S2's 13 % at k = 0; S1 passed 15 % at k = 1: in time
    assert (a.on_k, a.reading_pct, a.by_station, a.own_pct, a.target_k) == (1, 13, "S2", 6, 1)
    assert a.in_time and a.dark_share_pct == pytest.approx(25.0)
    # B runs from k = 3 on S3's 18 % of k = 2, the step S3 passed 15 %: late
    assert (b.on_k, b.by_station, b.target_k) == (3, "S3", 2) and not b.in_time
    text = activation.activation_table(frame)
    assert "**late**" in text and "S2" in text


def test_a_meter_that_never_runs_and_bad_zones() -> None:
    occupancy = [[5.0], [6.0], [7.0]]
    dark = [[True], [True], [True]]
    frame = activation.activation_frame([_run(occupancy, dark)], ["A"], ["S1"], [(0,)], 15.0)
    row = frame.iloc[0]
    assert row.on_k is None and row.target_k is None and row.in_time is None
    assert row.dark_share_pct == 100.0
    assert "—" in activation.activation_table(frame)
    with pytest.raises(ConfigError, match="2 zones for 1 meters"):
        activation.activation_frame([_run(occupancy, dark)], ["A"], ["S1"], [(0,), (0,)], 15.0)
