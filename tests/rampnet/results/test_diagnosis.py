"""The closed-loop diagnosis of an MPC's model, from a real short comparison on `single` (the
``single_models`` fixture: sindyc-mpc, dmd-mpc and sindyc-mpc@study on seed 1), checked against a
hand computation from the time series and the model files; never simulating."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rampnet.common.errors import ConfigError
from rampnet.coordinator.identification.model_io import load_model
from rampnet.results.diagnosis import (
    DEFAULT_HORIZON,
    ERROR_COLUMNS,
    diagnose_folder,
    mpc_controllers,
    mpc_horizon,
)


def _rmse(values: list[float]) -> float:
    return math.sqrt(sum(v * v for v in values) / len(values))


def _by_hand(out: Path, controller: str, station: str, n: int) -> dict[str, float]:
    """1-step and n-step RMSE of the model file and of persistence for one station, in loops:
    x̂(k) = F(x(k-1), rate(k)); the n-step rolls F from x(k-n) over rate(k-n+1) .. rate(k)."""
    runs = json.loads((out / "runs.json").read_text())
    model = load_model(runs["models"][controller])
    ts = pd.read_parquet(out / "timeseries.parquet")
    rows = ts[ts["controller"] == controller]
    i = list(model.station_ids).index(station)
    x: dict[int, np.ndarray] = {}
    u: dict[int, np.ndarray] = {}
    for k, step in rows.groupby("k"):
        st = step[step["element"] == "station"].set_index("id")
        me = step[step["element"] == "meter"].set_index("id")
        x[int(k)] = st.loc[list(model.station_ids), "occupancy_pct"].to_numpy()
        u[int(k)] = me.loc[list(model.meter_ids), "rate_veh_h"].to_numpy()
    errors: dict[str, list[float]] = {"m1": [], "p1": [], "mn": [], "pn": []}
    for k in sorted(x):
        if k < 0:
            continue
        if k - 1 in x:
            errors["m1"].append(model.predict(x[k - 1], u[k])[i] - x[k][i])
            errors["p1"].append(x[k - 1][i] - x[k][i])
        if k - n in x:
            state = x[k - n]
            for j in range(k - n + 1, k + 1):
                state = model.predict(state, u[j])
            errors["mn"].append(state[i] - x[k][i])
            errors["pn"].append(x[k - n][i] - x[k][i])
    return {"n1": len(errors["m1"]), "nn": len(errors["mn"]),
            **{key: _rmse(values) for key, values in errors.items()}}  # fmt: skip


@pytest.fixture(scope="module")
def diagnosis(single_models):
    _, out, _ = single_models
    return diagnose_folder(out)


def test_the_numbers_are_the_hand_computed_ones(single_models, diagnosis) -> None:
    scenario, out, runs = single_models
    station = scenario.station_ids[0]
    assert list(diagnosis.errors.columns) == ERROR_COLUMNS
    for controller in ("sindyc-mpc", "dmd-mpc", "sindyc-mpc@study"):
        horizon = len(runs[controller].solver[0]["x_pred"]) - 1  # the MPC's own horizon
        assert diagnosis.horizons[controller] == horizon
        errors = diagnosis.errors
        row = errors[(errors["controller"] == controller) & (errors["station"] == station)].iloc[0]
        expected = _by_hand(out, controller, station, horizon)
        assert row["model_version"] == "0" and row["predicted_by"] == "model file"
        assert (row["n_1step"], row["n_Nstep"]) == (expected["n1"], expected["nn"])
        assert row["n_1step"] == scenario.control.steps  # every step of the window
        assert row["rmse_model_1step_pct"] == pytest.approx(expected["m1"], rel=1e-9)
        assert row["rmse_persistence_1step_pct"] == pytest.approx(expected["p1"], rel=1e-9)
        assert row["rmse_model_Nstep_pct"] == pytest.approx(expected["mn"], rel=1e-9)
        assert row["rmse_persistence_Nstep_pct"] == pytest.approx(expected["pn"], rel=1e-9)
        for steps, (m, p) in (("1step", ("m1", "p1")), ("Nstep", ("mn", "pn"))):
            better = "model" if expected[m] < expected[p] else "persistence"
            assert row[f"better_{steps}"] == better


def test_under_the_study_preset_the_model_is_the_plans_one_step_prediction(diagnosis) -> None:
    """The study preset feeds its model the rates, so the model file's 1-step prediction is the
    plan's recorded one (mpc_pred1_pct), step by step."""
    p = diagnosis.predictions
    study = p[p["controller"] == "sindyc-mpc@study"]
    np.testing.assert_allclose(study["model_1step_pct"], study["plan_1step_pct"], atol=1e-6)
    assert study["k"].min() == 0  # the analysis window only


def test_model_versions_are_judged_apart(single_models, tmp_path: Path) -> None:
    """A time series with model_version (on the network rows, as the solver record lands):
    version 1's rows use the file runs.json names for it, or without one the plan's own
    predictions."""
    _, out, _ = single_models
    ts = pd.read_parquet(out / "timeseries.parquet")
    runs = json.loads((out / "runs.json").read_text())
    network = ts["element"] == "network"
    ts["model_version"] = np.where(network & (ts["k"] >= 0), (ts["k"] >= 4).astype(int), np.nan)
    runs["model_versions"] = {"sindyc-mpc": {"1": runs["models"]["dmd-mpc"]}}
    found = diagnose_folder(out, ts=ts, runs=runs)
    errors = found.errors.set_index(["controller", "model_version"])
    assert errors.loc[[("sindyc-mpc", "1")], "predicted_by"].item() == "model file"
    assert errors.loc[[("dmd-mpc", "1")], "predicted_by"].item() == "plan"
    assert errors.loc[[("dmd-mpc", "0")], "n_1step"].item() == 4  # k = 0 .. 3
    p = found.predictions
    later = p[(p["controller"] == "dmd-mpc") & (p["model_version"] == "1")]
    assert list(later["k"]) == [4, 5, 6, 7]
    np.testing.assert_array_equal(later["model_1step_pct"], later["plan_1step_pct"])
    swapped = p[(p["controller"] == "sindyc-mpc") & (p["model_version"] == "1")]
    dmd = p[(p["controller"] == "dmd-mpc") & (p["model_version"] == "0")]
    assert not swapped.empty and not dmd.empty  # another model, on another run's data
    assert any("dmd-mpc version 1: no model file recorded" in note for note in found.notes)
    # the whole run under one version gives the per-run figures
    one = diagnose_folder(out, ts=ts.assign(model_version=0.0), runs=runs)
    same = diagnose_folder(out)
    pd.testing.assert_frame_equal(one.errors, same.errors)


def test_a_served_flow_model_is_fed_the_served_flows(single_models, tmp_path: Path) -> None:
    _, out, _ = single_models
    runs = json.loads((out / "runs.json").read_text())
    doc = json.loads(Path(runs["models"]["dmd-mpc"]).read_text())
    doc["fit_info"]["input_kind"] = "served"
    served = tmp_path / "served.json"
    served.write_text(json.dumps(doc))
    runs["models"] = {"dmd-mpc": str(served)}
    ts = pd.read_parquet(out / "timeseries.parquet")
    p = diagnose_folder(out, runs=runs, ts=ts).predictions.set_index("k")
    run = ts[ts["controller"] == "dmd-mpc"]
    x = run[run["element"] == "station"].set_index("k")["occupancy_pct"]
    meter = run[run["element"] == "meter"].set_index("k")
    flow = meter["discharged_veh"] * 3600.0 / (meter["t_end_s"] - meter["t_start_s"])
    model = load_model(served)
    k = 3
    expected = model.predict(np.array([x[k - 1]]), np.array([flow[k]]))[0]
    assert p.loc[k, "model_1step_pct"] == pytest.approx(expected, rel=1e-12)
    assert flow[k] != meter.loc[k, "rate_veh_h"]  # the two inputs differ here


def test_horizon_and_controllers(single_models, diagnosis) -> None:
    _, out, _ = single_models
    ts = pd.read_parquet(out / "timeseries.parquet")
    runs = json.loads((out / "runs.json").read_text())
    assert mpc_controllers(runs, ts) == ["sindyc-mpc", "dmd-mpc", "sindyc-mpc@study"]
    assert mpc_controllers({"models": {}}, ts) == [] and mpc_controllers(None, ts) == []
    blank = ts.assign(mpc_pred1_pct=np.nan, mpc_predN_pct=np.nan)
    assert mpc_horizon(blank, "dmd-mpc") == DEFAULT_HORIZON  # nothing recorded: 4
    two = diagnose_folder(out, horizon=2, controllers=["dmd-mpc"])
    assert two.horizons == {"dmd-mpc": 2} and set(two.errors["controller"]) == {"dmd-mpc"}
    assert two.errors["n_Nstep"].iloc[0] == 7  # k = 1 .. 7: row k - 2 >= -1 is recorded
    with pytest.raises(ConfigError, match=r"\['alinea'\] are not among its MPC controllers"):
        diagnose_folder(out, controllers=["alinea"])
    with pytest.raises(ConfigError, match="horizon must be an integer >= 1, got 0"):
        diagnose_folder(out, horizon=0)


def test_a_missing_model_file_falls_back_to_the_plan(single_models) -> None:
    _, out, _ = single_models
    runs = json.loads((out / "runs.json").read_text())
    runs["models"]["dmd-mpc"] = "gone/dmdc.json"
    found = diagnose_folder(out, runs=runs, controllers=["dmd-mpc"])
    assert found.errors["predicted_by"].tolist() == ["plan"]
    assert "model file 'gone/dmdc.json' not found" in found.notes[0]


def test_the_diagnosis_never_simulates(single_models, monkeypatch) -> None:
    from rampnet.sim import world

    def refuse(*args, **kwargs):
        raise AssertionError("the diagnosis started a simulation")

    monkeypatch.setattr(world.World, "__init__", refuse)
    _, out, _ = single_models
    assert not diagnose_folder(out).errors.empty
