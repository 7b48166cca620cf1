"""The district MPC's per-step costs table (benchmarks/district_messages.py)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pandas as pd
import pytest

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "district_messages.py"
_spec = importlib.util.spec_from_file_location("district_messages", _PATH)
messages = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(messages)


def _run(folder: Path, controller: str, seed: int, solver: list[dict], sources: list) -> None:
    runs = folder / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    record = {"controller": controller, "seed": seed, "solver": solver, "sources": sources,
              "measurements": [{"k": -1}] + [{"k": k} for k in range(len(solver))]}  # fmt: skip
    (runs / f"{controller.replace(':', '_')}_{seed}.json").write_text(json.dumps(record))


def test_messages_and_latency_per_step(tmp_path: Path) -> None:
    district = [
        {"solve_time_s": 0.3, "latency_s": 0.2, "messages": 4, "deliveries": 4,
         "message_bytes": 2000, "district_iterations": 2, "converged": True},
        {"solve_time_s": 0.5, "latency_s": 0.4, "messages": 6, "deliveries": 6,
         "message_bytes": 3000, "district_iterations": 3, "converged": False},
    ]  # fmt: skip
    central = [{"solve_time_s": 0.1}, {"solve_time_s": 0.3}]
    # the first record is the dark burn-in's last interval (k = -1): not a controlled step
    _run(tmp_path, "district-mpc:m.json:2", 1, [{}, *district], [["dark"] * 2, ["mpc"] * 2,
                                                                  ["mpc", "local"]])  # fmt: skip
    _run(tmp_path, "sindyc-mpc:m.json", 1, [{}, *central], [["dark"] * 2, ["mpc"] * 2,
                                                            ["mpc"] * 2])  # fmt: skip
    _run(tmp_path, "alinea", 1, [{}, {}, {}], [["dark"] * 2, ["local"] * 2, ["local"] * 2])
    rows = messages.message_rows([tmp_path]).set_index("controller")
    assert list(rows.index) == ["district-mpc:m.json:2", "sindyc-mpc:m.json"]
    d, c = rows.loc["district-mpc:m.json:2"], rows.loc["sindyc-mpc:m.json"]
    assert d["steps"] == 2 and d["messages_per_step"] == 5.0 and d["kilobytes_per_step"] == 2.5
    assert d["iterations_per_step"] == 2.5 and d["converged_share"] == 0.5
    assert d["latency_ms_median"] == pytest.approx(300.0) and d["solve_ms_median"] == 400.0
    assert d["fallback_share"] == 0.25
    assert c["messages_per_step"] == 0.0 and c["latency_ms_max"] == pytest.approx(300.0)
    text = messages.message_table(rows.reset_index())
    assert "| district-mpc:m.json:2 | 1 | 2 | 5.00 | 5.00 | 2.5 | 2.50 | 50 % |" in text
    out = tmp_path / "t.md"
    rows.reset_index().to_csv(out.with_suffix(".csv"), index=False)
    again = messages.message_table(pd.read_csv(out.with_suffix(".csv")))
    assert again == text
    with pytest.raises(ValueError, match="no run files"):
        messages.message_rows([tmp_path / "empty"])
