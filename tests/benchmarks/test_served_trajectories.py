"""Served-flow trajectories rebuilt from a kept folder's run records."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from rampnet.common.errors import RampnetError
from rampnet.coordinator.identification.dataset import load_trajectory

_ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location(
    "served_trajectories", _ROOT / "benchmarks" / "served_trajectories.py"
)
served = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(served)

#: ALINEA runs with dither on the bottleneck, kept in the repository (issue 24's round 0).
FOLDER = _ROOT / "benchmarks" / "results" / "learn_bottleneck_round0"


def test_u_is_what_each_meter_served_and_x_what_the_stations_read(tmp_path: Path) -> None:
    written = served.served_trajectories(FOLDER, tmp_path)
    assert len(written) == len(list((FOLDER / "runs").glob("*.json"))) == 7
    record = json.loads((FOLDER / "runs" / "alinea_seed101.json").read_text())
    window = [m for m in record["measurements"] if m["k"] >= -1]
    trajectory = load_trajectory(tmp_path / "trajectories" / "alinea_seed101.npz")
    assert trajectory.input_kind == "served" and trajectory.seed == 101
    interval = record["control"]["interval_s"]
    np.testing.assert_allclose(
        trajectory.u, [np.asarray(m["discharged_veh"]) * 3600 / interval for m in window[1:]]
    )
    np.testing.assert_allclose(trajectory.x, [m["occupancy_pct"] for m in window])
    rates = np.array([m["rate_veh_h"] for m in window[1:]])
    assert not np.allclose(trajectory.u, rates)  # queues ran dry or backed up: not the rates


def test_a_folder_without_runs_is_named(tmp_path: Path) -> None:
    with pytest.raises(RampnetError, match="no run records"):
        served.served_trajectories(tmp_path, tmp_path / "out")
