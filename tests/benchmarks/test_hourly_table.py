"""The hourly table: TTS and solve time per hour of the window, paired by seed."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from rampnet.common.errors import ConfigError
from rampnet.results.tables import paired_ci

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "hourly_table.py"
_spec = importlib.util.spec_from_file_location("hourly_table", _PATH)
hourly = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(hourly)


def _run(folder: Path, name: str, seed: int, tts: list[float], solve: float | None) -> None:
    """A run of 2 burn-in steps and len(tts) window steps of 1200 s (3 a hour)."""
    ks = list(range(-2, len(tts)))
    measurements = [{"k": k, "tts_veh_h": 1000.0 if k < 0 else tts[k]} for k in ks]
    solver = [
        {} if solve is None else {"solve_time_s": solve * (1 + k), "model_version": max(k, 0)}
        for k in ks
    ]
    record = {"controller": name, "seed": seed, "control": {"interval_s": 1200},
              "measurements": measurements, "solver": solver}  # fmt: skip
    (folder / "runs").mkdir(parents=True, exist_ok=True)
    (folder / "runs" / f"{name}_seed{seed}.json").write_text(json.dumps(record))


def test_hours_sum_their_steps_and_pair_by_seed(tmp_path: Path) -> None:
    base = {1: [10.0, 11.0, 12.0, 20.0, 21.0, 22.0], 2: [12.0, 13.0, 14.0, 30.0, 31.0, 32.0]}
    for seed, tts in base.items():
        _run(tmp_path, "fixed", seed, tts, None)
        _run(tmp_path, "learn", seed, [t - seed for t in tts], 0.001)
    frame = hourly.hourly_frame(hourly.read_runs([tmp_path]))
    fixed = frame[(frame.controller == "fixed") & (frame.seed == 2)].set_index("hour")
    # the burn-in's steps (k < 0) count in no hour
    assert fixed["tts_veh_h"].to_dict() == {1: 39.0, 2: 93.0}
    text, out = hourly.hourly_table(frame, "fixed")
    row = out[(out.controller == "learn") & (out.hour == 2)].iloc[0]
    mean, lo, hi = paired_ci(np.array([-3.0, -6.0]))
    assert (row.d_tts, row.d_lo, row.d_hi) == pytest.approx((mean, lo, hi))
    # plans for the hour's intervals: those decided at k = 2, 3, 4 (applied at k + 1 = 3, 4, 5)
    assert row.solve_p50_ms == pytest.approx(4.0)
    assert row.model_versions == "2 3 4"
    assert "2–4" in text.splitlines()[-1]


def test_a_run_in_two_folders_or_a_missing_reference_is_refused(tmp_path: Path) -> None:
    for folder in (tmp_path / "a", tmp_path / "b"):
        _run(folder, "fixed", 1, [1.0, 2.0, 3.0], None)
    with pytest.raises(ConfigError, match="'fixed' seed 1 is in"):
        hourly.read_runs([tmp_path / "a", tmp_path / "b"])
    with pytest.raises(ConfigError, match="no run files"):
        hourly.read_runs([tmp_path / "empty"])
    frame = hourly.hourly_frame(hourly.read_runs([tmp_path / "a"]))
    with pytest.raises(ConfigError, match="'alinea' is not among"):
        hourly.hourly_table(frame, "alinea")
