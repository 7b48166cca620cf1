"""Trajectories and datasets: validation, pairing, files."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from rampnet.common.errors import DatasetError, RampnetError
from rampnet.coordinator.identification.dataset import (
    Dataset,
    Trajectory,
    load_dataset,
    load_trajectory,
    save_trajectory,
    trajectory_from_measurements,
)
from rampnet.sim.measurement import IntervalMeasurement


def _traj(seed: int = 0, steps: int = 5, **changes) -> Trajectory:
    fields = dict(
        x=np.linspace(5, 20, steps * 2).reshape(steps, 2),
        u=np.full((steps - 1, 1), 600.0),
        flow=np.full((steps, 2), 3000.0),
        station_ids=("S1", "S2"),
        meter_ids=("M1",),
        interval_s=120.0,
        scenario="single",
        controller="alinea",
        seed=seed,
    )
    fields.update(changes)
    return Trajectory(**fields)


def test_valid_trajectory_is_read_only_copy() -> None:
    x = np.linspace(5, 20, 10).reshape(5, 2)
    traj = _traj(x=x)
    x[0, 0] = 99.0
    assert traj.x[0, 0] == 5.0
    assert traj.n_steps == 5 and traj.n_pairs == 4
    with pytest.raises(ValueError):
        traj.x[0, 0] = 1.0
    assert traj.label() == "single/alinea/seed0"


@pytest.mark.parametrize(
    ("changes", "needle"),
    [
        ({"u": np.full((5, 1), 600.0)}, "u has shape (5, 1), expected (4, 1)"),
        ({"flow": np.full((5, 3), 1.0)}, "flow has shape (5, 3), expected (5, 2)"),
        ({"x": np.full((1, 2), 5.0), "u": np.zeros((0, 1)), "flow": np.ones((1, 2))}, "T >= 2"),
        ({"station_ids": ("S1", "S1")}, "station_ids lists an id twice"),
        ({"seed": 1.5}, "seed must be an integer"),
        ({"interval_s": 0}, "interval_s must be > 0, got 0.0"),
        ({"interval_s": True}, "interval_s must be a real number, got True"),
    ],
)
def test_shape_and_metadata_errors(changes, needle) -> None:
    with pytest.raises(DatasetError, match=None) as info:
        _traj(**changes)
    assert needle in str(info.value)


@pytest.mark.parametrize(
    ("name", "row", "col", "value", "needle"),
    [
        ("x", 2, 1, np.nan, "x[2, 1] = nan is not finite"),
        ("x", 3, 0, -0.5, "x[3, 0] = -0.5 % is out of range"),
        ("x", 1, 1, 100.5, "x[1, 1] = 100.5 % is out of range"),
        ("u", 2, 0, 0.0, "u[2, 0] = 0 veh/h is out of range (must be > 0)"),
        ("u", 0, 0, np.inf, "u[0, 0] = inf is not finite"),
        ("flow", 4, 1, -3.0, "flow[4, 1] = -3 veh/h is out of range"),
    ],
)
def test_value_errors_name_field_and_value(name, row, col, value, needle) -> None:
    base = _traj()
    arr = np.array(getattr(base, name))
    arr[row, col] = value
    with pytest.raises(DatasetError) as info:
        _traj(**{name: arr})
    assert needle in str(info.value)
    assert isinstance(info.value, RampnetError) and isinstance(info.value, ValueError)


def test_dataset_rejects_mismatched_ids() -> None:
    with pytest.raises(DatasetError, match="station_ids"):
        Dataset((_traj(), _traj(station_ids=("S1", "S9"))))
    with pytest.raises(DatasetError, match="interval_s"):
        Dataset((_traj(), _traj(interval_s=60.0)))
    with pytest.raises(DatasetError, match="no trajectories"):
        Dataset(())


def test_split_by_seed_keeps_trajectories_separate() -> None:
    ds = Dataset((_traj(0), _traj(1, steps=7), _traj(2), _traj(2, steps=6)))
    assert ds.seeds == (0, 1, 2)
    fit, test = ds.split_by_seed([2])
    assert [t.seed for t in fit] == [0, 1]
    assert [t.n_steps for t in test] == [5, 6]
    assert ds.n_pairs == 4 + 6 + 4 + 5
    with pytest.raises(DatasetError, match="not in the data"):
        ds.split_by_seed([7])
    with pytest.raises(DatasetError, match="nothing to fit"):
        ds.split_by_seed([0, 1, 2])


def test_save_load_round_trip(tmp_path: Path) -> None:
    traj = _traj(3, extra={"dither_veh_h": 100})
    path = save_trajectory(traj, tmp_path / "run" / "t.npz")
    back = load_trajectory(path)
    for name in ("x", "u", "flow"):
        assert np.array_equal(getattr(back, name), getattr(traj, name))
    assert (back.station_ids, back.meter_ids, back.seed) == (("S1", "S2"), ("M1",), 3)
    assert back.extra == {"dither_veh_h": 100}
    assert back.source == str(path)


def test_load_dataset_from_results_folder(tmp_path: Path) -> None:
    for seed, steps in ((0, 5), (1, 8), (2, 6)):
        save_trajectory(_traj(seed, steps), tmp_path / "res" / "trajectories" / f"s{seed}.npz")
    (tmp_path / "res" / "summary.csv").write_text("not a trajectory\n")
    ds = load_dataset([tmp_path / "res", tmp_path / "res" / "trajectories" / "s1.npz"])
    assert len(ds) == 3  # the file reached twice is read once
    assert sorted(t.n_steps for t in ds) == [5, 6, 8]  # never concatenated
    with pytest.raises(DatasetError, match="contains no .npz"):
        load_dataset(_empty(tmp_path))
    with pytest.raises(DatasetError, match="does not exist"):
        load_dataset([tmp_path / "nope"])


def _empty(tmp_path: Path) -> Path:
    path = tmp_path / "empty"
    path.mkdir()
    return path


def test_bad_files_name_the_problem(tmp_path: Path) -> None:
    junk = tmp_path / "junk.npz"
    junk.write_text("hello")
    with pytest.raises(DatasetError, match="not a readable .npz"):
        load_trajectory(junk)
    traj = _traj()
    meta = {
        "schema": "rampnet.trajectory",
        "schema_version": 1,
        "station_ids": ["S1", "S2"],
        "meter_ids": ["M1"],
        "interval_s": 120.0,
        "scenario": "s",
        "controller": "c",
    }
    path = tmp_path / "noseed.npz"
    np.savez(path, x=traj.x, u=traj.u, flow=traj.flow, meta=np.array(json.dumps(meta)))
    with pytest.raises(DatasetError, match="meta is missing 'seed'"):
        load_trajectory(path)
    path = tmp_path / "noflow.npz"
    np.savez(path, x=traj.x, u=traj.u, meta=np.array(json.dumps(meta)))
    with pytest.raises(DatasetError, match="missing array 'flow'"):
        load_trajectory(path)
    meta.update(seed=1, schema="other")
    path = tmp_path / "other.npz"
    np.savez(path, x=traj.x, u=traj.u, flow=traj.flow, meta=np.array(json.dumps(meta)))
    with pytest.raises(DatasetError, match="meta.schema"):
        load_trajectory(path)
    meta.update(schema="rampnet.trajectory")
    bad_x = traj.x.copy()
    bad_x[1, 1] = np.nan
    path = tmp_path / "nan.npz"
    np.savez(path, x=bad_x, u=traj.u, flow=traj.flow, meta=np.array(json.dumps(meta)))
    with pytest.raises(DatasetError, match=r"nan.npz.*x\[1, 1\] = nan"):
        load_trajectory(path)


def _measurement(k: int, occ: float, rate: float) -> IntervalMeasurement:
    a = np.asarray
    return IntervalMeasurement(
        k=k,
        t_start_s=120.0 * k,
        t_end_s=120.0 * (k + 1),
        occupancy_pct=a([occ, occ + 1]),
        flow_veh_h=a([3000.0, 3100.0]),
        speed_m_s=a([20.0, 20.0]),
        rate_veh_h=a([rate]),
        dark=a([k < 0]),
        green_share_pct=a([rate * 2 / 36]),
        queue_veh=a([0.0]),
        max_queue_veh=a([0.0]),
        backlog_veh=a([0.0]),
        discharged_veh=a([10.0]),
        ramp_time_veh_s=a([0.0]),
        tts_veh_h=1.0,
        arrived_veh=1,
        running_veh=1,
        waiting_veh=0,
        teleports=0,
    )


def test_trajectory_from_measurements_pairs_rate_with_previous_state() -> None:
    ms = [
        _measurement(-1, 10.0, 1800.0),
        _measurement(0, 12.0, 700.0),
        _measurement(1, 14.0, 800.0),
    ]
    traj = trajectory_from_measurements(
        ms,
        station_ids=("S1", "S2"),
        meter_ids=("M1",),
        scenario="single",
        controller="alinea",
        seed=4,
    )
    assert traj.x[:, 0].tolist() == [10.0, 12.0, 14.0]
    # u[k] is the rate applied during interval k+1, chosen after seeing x[k]
    assert traj.u[:, 0].tolist() == [700.0, 800.0]
    assert traj.interval_s == 120.0
    with pytest.raises(DatasetError, match="not consecutive"):
        trajectory_from_measurements(
            [ms[0], ms[2]],
            station_ids=("S1", "S2"),
            meter_ids=("M1",),
            scenario="s",
            controller="c",
            seed=0,
        )


def _served_measurements() -> list[IntervalMeasurement]:
    """Three intervals whose served flow differs from the commanded rate: the queue cannot
    serve the 1800 and 900 veh/h (18 and 4 vehicles in 120 s: 540 and 120 veh/h), and the last
    interval serves nothing."""
    rates, discharged = (1800.0, 900.0, 700.0), (18.0, 4.0, 0.0)
    return [
        dataclasses.replace(_measurement(k, 10.0 + 2 * k, rate), discharged_veh=np.array([veh]))
        for k, rate, veh in zip((-1, 0, 1), rates, discharged, strict=True)
    ]


def _from(ms, **changes) -> Trajectory:
    kwargs = dict(
        station_ids=("S1", "S2"), meter_ids=("M1",), scenario="single", controller="alinea",
        seed=4,
    )  # fmt: skip
    kwargs.update(changes)
    return trajectory_from_measurements(ms, **kwargs)


def test_served_input_is_the_discharge_of_the_next_interval(tmp_path: Path) -> None:
    ms = _served_measurements()
    rate = _from(ms)
    served = _from(ms, input_kind="served")
    assert rate.input_kind == "rate" and rate.u[:, 0].tolist() == [900.0, 700.0]
    # u[k] = discharged_veh[k+1] * 3600 / 120 s: 4 veh -> 120 veh/h, 0 veh -> 0 veh/h
    assert served.input_kind == "served"
    assert served.u[:, 0].tolist() == [120.0, 0.0]
    assert np.array_equal(served.x, rate.x) and np.array_equal(served.flow, rate.flow)
    # the kind goes into the file, back out of it, and into the dataset's provenance
    path = save_trajectory(served, tmp_path / "served.npz")
    with np.load(path) as npz:
        assert json.loads(str(npz["meta"]))["input_kind"] == "served"
    back = load_trajectory(path)
    assert back.input_kind == "served" and back.u[:, 0].tolist() == [120.0, 0.0]
    data = Dataset((back,))
    assert data.input_kind == "served" and data.provenance()["input_kind"] == "served"


def test_a_zero_input_is_a_served_flow_not_a_rate() -> None:
    with pytest.raises(DatasetError, match=r"u\[1, 0\] = 0 veh/h is out of range"):
        _traj(u=np.array([[600.0], [0.0], [600.0], [600.0]]))
    assert _traj(u=np.array([[600.0], [0.0], [600.0], [600.0]]), input_kind="served").u[1, 0] == 0
    with pytest.raises(DatasetError, match=r"u\[0, 0\] = -1 veh/h is out of range"):
        _traj(u=np.array([[-1.0], [0.0], [600.0], [600.0]]), input_kind="served")


@pytest.mark.parametrize("bad", ["commanded", "Served", "", None, 1])
def test_an_unknown_input_kind_is_named(bad) -> None:
    with pytest.raises(DatasetError) as info:
        _from(_served_measurements(), input_kind=bad)
    assert f"input_kind must be one of 'rate', 'served', got {bad!r}" in str(info.value)
    assert "trajectory_from_measurements" in str(info.value)
    with pytest.raises(DatasetError, match="input_kind must be one of") as info:
        _traj(input_kind=bad)
    assert repr(bad) in str(info.value)


def test_rates_and_served_flows_do_not_mix() -> None:
    with pytest.raises(DatasetError, match="input_kind 'served'.*'rate'"):
        Dataset((_traj(0), _traj(1, input_kind="served")))
    assert Dataset((_traj(0),)).provenance()["input_kind"] == "rate"


def test_a_file_without_input_kind_holds_rates(tmp_path: Path) -> None:
    traj = _traj()
    meta = {
        "schema": "rampnet.trajectory", "schema_version": 1, "station_ids": ["S1", "S2"],
        "meter_ids": ["M1"], "interval_s": 120.0, "scenario": "s", "controller": "c", "seed": 1,
    }  # fmt: skip
    path = tmp_path / "old.npz"
    np.savez(path, x=traj.x, u=traj.u, flow=traj.flow, meta=np.array(json.dumps(meta)))
    assert load_trajectory(path).input_kind == "rate"
    meta["input_kind"] = "commanded"
    np.savez(path, x=traj.x, u=traj.u, flow=traj.flow, meta=np.array(json.dumps(meta)))
    with pytest.raises(DatasetError, match=r"old.npz.*got 'commanded'"):
        load_trajectory(path)
