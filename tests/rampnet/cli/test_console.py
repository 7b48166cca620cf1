"""What ``compare`` and ``launch`` print: the summary rounded, the ramps' side, the distributed
figures in their units (no SUMO)."""

from __future__ import annotations

import pandas as pd

from rampnet.cli.console import distributed_line, summary_lines
from rampnet.results.frames import SUMMARY_COLUMNS


def _summary() -> pd.DataFrame:
    rows = [
        ("none", 1, 1234.5678, 9000.0, 20.123, 5000.0, 100.0, 36.0, 10.04, 0.0, 11012.4),
        ("none", 2, 1300.0, 9100.0, 21.0, 5100.0, 100.0, 36.0, 12.06, 1.0, 10987.6),
        ("alinea", 1, 1100.0, 9200.0, 8.3, 5200.0, 33.7, 36.0, 312.449, 0.0, 4000.2),
        ("fixed:200", 1, 1100.0, 9200.0, 8.3, 5200.0, 11.1, 0.0, float("nan"), 0.0, 0.0),
    ]
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS)


def test_summary_is_rounded_and_shows_the_ramps_side() -> None:
    lines = summary_lines(_summary())
    table = "\n".join(lines[:5])
    assert "1234.57" in table and "1234.5678" not in table and "20.12" in table
    assert lines[5] == "ramps (mean over seeds where there are several):"
    assert lines[6] == (
        "  none: insertion backlog at the end 11000 veh, mean ramp delay 11.1 s over 2 seeds"
    )
    assert lines[7] == "  alinea: insertion backlog at the end 4000 veh, mean ramp delay 312.4 s"
    assert lines[8] == "  fixed:200: insertion backlog at the end 0 veh, mean ramp delay – s"


def test_distributed_line_in_units() -> None:
    d = {
        "sources": {"mpc": 58, "local": 2, "hold": 0},
        "misses": {},
        "latency_s": {"p50": 0.01072, "p99": 0.02514, "max": 0.1},
        "wall_s": 123.456,
    }
    assert distributed_line(d) == (
        "meter-steps by source: mpc 58, local 2; misses 0; latency p50/p99 10.7/25.1 ms; "
        "wall 123.5 s"
    )
    d = {**d, "misses": {"M1": 2, "M2": 1}, "latency_s": {"p50": None, "p99": None}}
    assert "misses 3 (M1 2, M2 1); latency p50/p99 –/– ms" in distributed_line(d)
