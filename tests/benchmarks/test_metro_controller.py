"""The coordinator's figures on a large network (benchmarks/metro_controller.py)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "metro_controller.py"
_spec = importlib.util.spec_from_file_location("metro_controller", _PATH)
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


def test_modes_are_parsed_and_bad_ones_named() -> None:
    assert bench.parse_mode("central:rampnet") == ("central", 1, "rampnet")
    assert bench.parse_mode("district:8:study") == ("district", 8, "study")
    for bad in ("central", "district:0:rampnet", "district:x:rampnet", "local:rampnet"):
        with pytest.raises(ValueError, match=bad):
            bench.parse_mode(bad)


def test_the_table_leaves_out_the_first_state_and_reads_every_file(tmp_path: Path) -> None:
    rows = [
        {
            "mode": "central:rampnet",
            "k": k - 1,
            "step_ms": ms,
            "solve_ms": ms - 1,
            "latency_ms": ms,
            "status": "optimal",
        }
        for k, ms in enumerate([900.0, 10, 20, 30])
    ]
    rows += [{"mode": "district:4:rampnet", "k": k - 1, "step_ms": 40.0, "solve_ms": 35.0,
              "latency_ms": 12.0, "status": "max_iter"} for k in range(3)]  # fmt: skip
    pd.DataFrame(rows).to_csv(tmp_path / "steps.csv", index=False)
    memory = [{"mode": m, "rss_model_mib": 300.0, "rss_built_mib": 410.0, "peak_rss_mib": 512.0}
              for m in ("central:rampnet", "district:4:rampnet")]  # fmt: skip
    pd.DataFrame(memory).to_csv(tmp_path / "memory.csv", index=False)
    ident = {"wall_s": 123.4, "cpu_s": 200.0, "peak_rss_mib": 2048.0, "accepted": False,
             "n_candidate_terms": 9, "n_nonzero": 5, "mean_rmse_pct": {"1": 3.0, "7": 5.5},
             "mean_persistence_rmse_pct": {"1": 3.5, "7": None}}  # fmt: skip
    (tmp_path / "identify.json").write_text(json.dumps(ident))
    text = bench.table(tmp_path)
    assert "| local library | 123.4 | 200.0 | 2048 | no | 9 / 5 | 3.00 / 5.50 (3.50 / –) |" in text
    # the 900 ms first solve is not among the 3 timed steps
    central = "| central:rampnet | 3 | 20 / 30 / 30 | 19 | 20 / 30 | optimal: 3 | 300 / 410 / 512 |"
    assert central in text
    assert "| district:4:rampnet | 2 | 40 / 40 / 40 | 35 | 12 / 12 | max_iter: 2 |" in text


@pytest.mark.slow
def test_a_recorded_small_grid_is_identified_and_planned_centrally_and_in_districts(
    tmp_path: Path,
) -> None:
    folder = tmp_path / "rec"
    subprocess.run(
        [sys.executable, "-m", "rampnet.cli.main", "compare", "--scenario", "metro:small",
         "--controllers", "alinea", "--dither", "100", "--seeds", "101,102", "--jobs", "2",
         "--burn-in", "240", "--duration", "1200", "--no-progress", "--out", str(folder)],
        check=True, capture_output=True,
    )  # fmt: skip
    out = tmp_path / "bench"
    modes = "central:rampnet,district:2:rampnet"
    code = bench.main(["--folder", str(folder), "--holdout", "102", "--steps", "4",
                       "--modes", modes, "--out", str(out)])  # fmt: skip
    assert code == 0
    ident = json.loads((out / "identify.json").read_text())
    assert ident["returncode"] == 0 and ident["wall_s"] > 0 and ident["peak_rss_mib"] > 50
    steps = pd.read_csv(out / "steps.csv")
    assert steps.groupby("mode").size().to_dict() == {"central:rampnet": 4, "district:2:rampnet": 4}
    assert steps["step_ms"].gt(0).all() and steps["status"].notna().all()
    district = steps[steps["mode"] == "district:2:rampnet"]
    assert district["messages"].gt(0).all()  # the districts exchanged boundary predictions
    assert (out / "table.md").read_text() == bench.table(out)
