"""What ``compare`` and ``launch`` print: the summary rounded, the ramps' side, the distributed
figures in their units (no SUMO)."""

from __future__ import annotations

import pandas as pd

from rampnet.cli.console import distributed_line, summary_lines
from rampnet.results.frames import SUMMARY_COLUMNS


def _summary() -> pd.DataFrame:
    nan = float("nan")
    rows = [  # controller, seed, TTS, throughput, wait mean, wait p95, over limit, backlog end
        ("none", 1, 1234.5678, 9000.0, 10.04, 30.0, 0.0, 11012.4),
        ("none", 2, 1300.0, 9100.0, 12.06, 40.0, 1.0, 10987.6),
        ("alinea", 1, 1100.0, 9200.0, 312.449, 600.0, 55.556, 4000.2),
        ("fixed:200", 1, 1100.0, 9200.0, nan, nan, nan, 0.0),
    ]
    names = ["controller", "seed", "tts_veh_h", "throughput_veh", "ramp_wait_mean_s",
             "ramp_wait_p95_s", "ramp_wait_over_limit_pct", "backlog_end_veh"]  # fmt: skip
    frame = pd.DataFrame(rows, columns=names)
    for column in SUMMARY_COLUMNS:
        if column not in frame:
            frame[column] = 20.123
    return frame[SUMMARY_COLUMNS]


def test_summary_is_rounded_and_shows_the_ramps_side() -> None:
    lines = summary_lines(_summary())
    table = "\n".join(lines[:5])
    assert "1234.57" in table and "1234.5678" not in table and "20.12" in table
    assert lines[5] == "ramps (mean over seeds where there are several):"
    assert lines[6] == (
        "  none: insertion backlog at the end 11000 veh, wait 11.1 s mean, 35.0 s p95, "
        "0.50 % over the limit over 2 seeds"
    )
    assert lines[7] == (
        "  alinea: insertion backlog at the end 4000 veh, wait 312.4 s mean, 600.0 s p95, "
        "55.56 % over the limit"
    )
    assert lines[8] == (
        "  fixed:200: insertion backlog at the end 0 veh, wait – s mean, – s p95, "
        "– % over the limit"
    )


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
