"""The coordination table: paired differences and their confidence intervals."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from rampnet.common.errors import ConfigError
from tests.markdown import markdown_rows

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "coordination_table.py"
_spec = importlib.util.spec_from_file_location("coordination_table", _PATH)
table = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(table)


def test_paired_ci_is_the_t_interval_of_the_differences() -> None:
    diff = np.array([-30.0, -10.0, -25.0, -5.0, -20.0])
    mean, lo, hi = table.paired_ci(diff)
    half = stats.t.ppf(0.975, 4) * diff.std(ddof=1) / np.sqrt(5)
    assert mean == pytest.approx(-18.0)
    assert (lo, hi) == pytest.approx((-18.0 - half, -18.0 + half))
    with pytest.raises(ValueError, match="two seeds"):
        table.paired_ci(np.array([1.0]))


def _summary(name: str, tts: list[float], flow: float) -> list[dict]:
    return [
        {"controller": name, "seed": s, "tts_veh_h": t, "throughput_veh": 1000.0 - t,
         "mean_occ_dev_pct": 5.0, "mean_flow_veh_h": flow, "ramp_wait_mean_s": 60.0,
         "ramp_wait_p95_s": 90.0}
        for s, t in zip((1, 2, 3), tts, strict=True)
    ]  # fmt: skip


def _meters(name: str, queues: list[float]) -> list[dict]:
    rows = []
    for seed in (1, 2, 3):
        for k, q in enumerate(queues):
            rows.append({"controller": name, "seed": seed, "k": k, "element": "meter",
                         "id": "M1", "queue_veh": q, "backlog_veh": 2.0 * k})  # fmt: skip
    return rows


def test_table_pairs_by_seed_and_reads_the_ramp_side() -> None:
    summary = pd.DataFrame(
        _summary("none", [110.0, 120.0, 130.0], 5000.0)
        + _summary("alinea", [100.0, 110.0, 120.0], 5100.0)
        + _summary("mpc", [98.0, 107.0, 118.0], 5150.0)
    )
    series = pd.DataFrame(_meters("none", [0, 0, 0]) + _meters("alinea", [10, 20, 30])
                          + _meters("mpc", [5, 40, 20]))  # fmt: skip
    ramps = table.ramp_figures(series, {"M1": 40.0})
    mpc = ramps[(ramps.controller == "mpc") & (ramps.seed == 1)].iloc[0]
    assert mpc.max_total_queue_veh == 42.0  # 40 on the ramp + 2 waiting at k = 1
    assert mpc.max_queue_over_storage == pytest.approx(1.05)
    assert mpc.final_backlog_veh == 4.0
    assert mpc.mean_total_queue_veh == pytest.approx((5 + 42 + 24) / 3)
    text, frame = table.coordination_table(summary, ramps, "alinea", "none")
    row = frame[(frame.controller == "mpc") & (frame.seed == 2)].iloc[0]
    assert row.d_tts_vs_reference_veh_h == pytest.approx(-3.0)
    assert row.flow_gain_vs_none_veh_h == pytest.approx(150.0)
    mpc_row = next(cells for cells in markdown_rows(text) if cells[0] == "mpc")
    assert mpc_row[1] == "3" and mpc_row[3].startswith("-2.3 [")
    assert markdown_rows(text)[0][10] == "mean \\|occ − ô\\| (%)"  # the pipes escaped
    with pytest.raises(ValueError, match="reference"):
        partial = summary[(summary.controller != "alinea") | (summary.seed < 3)]
        table.coordination_table(partial, ramps, "alinea", "none")


def _folder(path: Path, rows: list[dict]) -> Path:
    """A results folder with just what :func:`read_folders` reads: summary and time series."""
    path.mkdir(parents=True)
    summary = pd.DataFrame(rows)
    summary.to_csv(path / "summary.csv", index=False)
    series = pd.DataFrame(
        [{"controller": r["controller"], "seed": r["seed"], "k": 0, "element": "meter",
          "id": "M1", "queue_veh": 1.0, "backlog_veh": 0.0} for r in rows]
    )  # fmt: skip
    series.to_parquet(path / "timeseries.parquet", index=False)
    return path


def test_a_controller_split_over_folders_is_read_whole(tmp_path: Path) -> None:
    first = _folder(tmp_path / "a", _summary("alinea", [100.0, 110.0, 120.0], 5100.0)[:2])
    second = _folder(tmp_path / "b", _summary("alinea", [100.0, 110.0, 120.0], 5100.0)[2:]
                     + _summary("mpc", [98.0, 107.0, 118.0], 5150.0))  # fmt: skip
    summary, series, spec = table.read_folders([first, second])
    assert sorted(summary.loc[summary.controller == "alinea", "seed"]) == [1, 2, 3]
    assert len(series) == 6 and spec is None


def test_a_run_in_two_folders_is_refused_naming_it(tmp_path: Path) -> None:
    first = _folder(tmp_path / "first", _summary("alinea", [100.0, 110.0, 120.0], 5100.0))
    second = _folder(tmp_path / "second", _summary("mpc", [98.0, 107.0, 118.0], 5150.0)
                     + _summary("alinea", [1.0, 2.0, 3.0], 5100.0)[1:2])  # fmt: skip
    with pytest.raises(ConfigError) as caught:
        table.read_folders([first, second])
    message = str(caught.value)
    assert "controller 'alinea' seed 2" in message
    assert str(first) in message and str(second) in message


def test_the_script_exits_with_code_2_on_a_duplicate_run(tmp_path: Path) -> None:
    first = _folder(tmp_path / "first", _summary("alinea", [100.0, 110.0, 120.0], 5100.0))
    second = _folder(tmp_path / "second", _summary("alinea", [100.0, 110.0, 120.0], 5100.0))
    run = subprocess.run(
        [sys.executable, str(_PATH), str(first), str(second), "--scenario", "single"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert run.returncode == 2, run.stderr
    assert "controller 'alinea' seed 1" in run.stderr
    assert str(first) in run.stderr and str(second) in run.stderr


def test_table_and_verdict_give_the_same_percentage() -> None:
    """Both give the mean of the per-seed percentage differences with its t interval."""
    from rampnet.report.verdict import verdict

    summary = pd.DataFrame(_summary("alinea", [100.0, 200.0, 100.0], 5100.0)
                           + _summary("mpc", [50.0, 190.0, 95.0], 5150.0))  # fmt: skip
    series = pd.DataFrame(_meters("alinea", [1, 2]) + _meters("mpc", [1, 2]))
    text, _ = table.coordination_table(summary, table.ramp_figures(series, {"M1": 40.0}),
                                       "alinea", None)  # fmt: skip
    cell = next(cells for cells in markdown_rows(text) if cells[0] == "mpc")[3]
    pct, low, high = table.paired_ci(np.array([-50.0, -5.0, -5.0]))  # not -16.7 %, the ratio
    assert cell.endswith(f"({pct:+.2f} % [{low:+.2f}, {high:+.2f}])")
    assert f"{pct:+.1f} % (95 % CI [{low:+.1f}, {high:+.1f}] %)" in verdict(summary)[0]


def test_no_storage_given_instead_of_nan() -> None:
    summary = pd.DataFrame(_summary("alinea", [100.0, 110.0, 120.0], 5100.0))
    series = pd.DataFrame(_meters("alinea", [1, 2]))
    for storage in ({}, {"M1": float("nan")}):  # no queue_limit_veh in the scenario
        text, _ = table.coordination_table(summary, table.ramp_figures(series, storage),
                                           "alinea", None)  # fmt: skip
        header, row = markdown_rows(text)[0], markdown_rows(text)[1]
        assert row[header.index("max queue / storage")] == "no storage given"
        assert "nan" not in text


def test_a_kept_folder_without_its_parquet_gives_the_meters_from_its_run_files(
    tmp_path: Path,
) -> None:
    (tmp_path / "runs").mkdir()
    record = {"controller": "alinea", "seed": 3, "measurements": [
        {"k": -1, "queue_veh": [1.0, 2.0], "backlog_veh": [0.0, 0.0]},
        {"k": 0, "queue_veh": [4.0, 5.0], "backlog_veh": [1.0, 7.0]},
    ]}  # fmt: skip
    (tmp_path / "runs" / "alinea_seed3.json").write_text(json.dumps(record))
    series = table.name_meters(table.meter_series_from_runs(tmp_path), ["M1", "M2"])
    last = series[series.k == 0].set_index("id")
    assert last.loc["M2", "queue_veh"] == 5.0 and last.loc["M2", "backlog_veh"] == 7.0
    ramps = table.ramp_figures(series, {"M1": 10.0, "M2": 6.0})
    assert ramps.iloc[0]["max_queue_over_storage"] == pytest.approx(2.0)  # (5 + 7) / 6
    with pytest.raises(ConfigError, match="neither timeseries.parquet nor run files"):
        table.meter_series_from_runs(tmp_path / "empty")
