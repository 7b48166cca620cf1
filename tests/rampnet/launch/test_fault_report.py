"""The fault report's markdown: the run's facts, the steps per meter and source, the rejects."""

from __future__ import annotations

from rampnet.launch.fault_report import format_fault_report
from tests.markdown import markdown_tables


def test_the_markdown_holds_the_steps_per_meter_and_source() -> None:
    report = {
        "controller": "dmd-mpc", "scenario": "single", "seed": 3,
        "faults": ["kill-coordinator@4"], "steps_run": 15, "steps_planned": 15,
        "completed": True, "data_lost": 0, "late_plans": 1,
        "tts_veh_h": 101.0, "tts_fault_free_veh_h": 100.0, "tts_change_pct": 1.0,
        "sources_per_meter": {"M1": {"mpc": 4, "local": 10, "hold": 1},
                              "M2": {"metaline": 2, "local": 13}},
        "rejected": {"agent:M1": {"stale": 2}, "bridge": {}},
    }  # fmt: skip
    text = format_fault_report(report)
    assert text.startswith("# Fault report: dmd-mpc on single, seed 3\n")
    assert "- TTS 101.00 veh·h vs fault-free 100.00 veh·h (+1.00 %)" in text
    assert markdown_tables(text) == [
        [["meter", "plan", "local fallback", "hold (miss)"],
         ["M1", "4", "10", "1"],
         ["M2", "2", "13", "0"]],
    ]  # fmt: skip
    assert text.endswith("Rejected messages by reason:\n- agent:M1: stale 2\n- bridge: none")
