"""``rampnet compare`` end to end on a short scenario: files, columns, consistent values."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rampnet.agents.hero import hero_readings
from rampnet.cli.main import main
from rampnet.common.errors import ConfigError
from rampnet.control.network_laws import HERO_SOURCES
from rampnet.control.specs import ControllerSpec, parse_controllers
from rampnet.networks import load_scenario
from rampnet.results.frames import METER_COLUMNS, STATION_COLUMNS, SUMMARY_COLUMNS
from tests.markdown import has_row


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cmp")
    code = main([
        "compare", "--scenario", "corridor:2", "--controllers", "none,fixed:600,alinea",
        "--seeds", "1,2", "--duration", "600", "--burn-in", "240", "--jobs", "2",
        "--out", str(out), "--no-progress",
    ])  # fmt: skip
    assert code == 0
    return out


def test_files_and_columns(results: Path) -> None:
    for name in ["summary.csv", "stations.csv", "meters.csv", "timeseries.parquet", "tables.md",
                 "runs.json", "station_occupancy.png", "station_flow.png", "meter_rate.png",
                 "meter_queue.png", "station_occupancy_flow.png"]:  # fmt: skip
        assert (results / name).stat().st_size > 0, name
    summary = pd.read_csv(results / "summary.csv")
    assert list(summary.columns) == SUMMARY_COLUMNS
    assert len(summary) == 6 and set(summary["controller"]) == {"none", "fixed:600", "alinea"}
    assert list(pd.read_csv(results / "stations.csv").columns) == STATION_COLUMNS
    assert list(pd.read_csv(results / "meters.csv").columns) == METER_COLUMNS
    versions = json.loads((results / "runs.json").read_text())["versions"]
    assert versions["python"].startswith("3.") and versions["rampnet"]


def test_values_agree_across_files(results: Path) -> None:
    summary = pd.read_csv(results / "summary.csv").set_index(["controller", "seed"])
    stations = pd.read_csv(results / "stations.csv")
    meters = pd.read_csv(results / "meters.csv")
    ts = pd.read_parquet(results / "timeseries.parquet")
    # green share = rate * M_G / 3600 (within the rounding of onsets to whole seconds)
    np.testing.assert_allclose(meters["green_share_pct"], meters["mean_rate_veh_h"] * 2 / 36,
                               atol=1.0)  # fmt: skip
    fixed = meters[meters["controller"] == "fixed:600"]
    assert (fixed["mean_rate_veh_h"] == 600).all()
    none = meters[meters["controller"] == "none"]
    assert (none["green_share_pct"] == 100).all()
    by_run = stations.groupby(["controller", "seed"])
    np.testing.assert_allclose(by_run["occ_dev_pct"].mean(), summary["mean_occ_dev_pct"]
                               .loc[by_run["occ_dev_pct"].mean().index])  # fmt: skip
    window = ts[ts["k"] >= 0]
    net = window[window["element"] == "network"].groupby(["controller", "seed"])
    np.testing.assert_allclose(net["tts_veh_h"].sum(), summary["tts_veh_h"]
                               .loc[net["tts_veh_h"].sum().index])  # fmt: skip
    np.testing.assert_allclose(net["arrived_veh"].sum(), summary["throughput_veh"]
                               .loc[net["arrived_veh"].sum().index])  # fmt: skip
    meter_rows = window[window["element"] == "meter"]
    assert set(meter_rows["source"]) == {"local"}
    assert set(ts[(ts["k"] < 0) & (ts["element"] == "meter")]["source"]) == {"dark"}
    assert meter_rows.groupby(["controller", "seed"]).size().eq(5 * 2).all()  # 5 steps x 2 meters
    st = window[window["element"] == "station"]
    dev = (st["occupancy_pct"] - 15).abs().groupby([st["controller"], st["seed"], st["id"]]).mean()
    np.testing.assert_allclose(
        dev.sort_index().values,
        stations.set_index(["controller", "seed", "station"])["occ_dev_pct"].sort_index().values,
    )


def test_tables_markdown(results: Path) -> None:
    text = (results / "tables.md").read_text()
    assert "## Average deviation from the desired occupancy" in text
    assert "## Average flow gain over no control per station" in text
    assert "## Average green share per meter" in text
    assert has_row(text, "fixed:600") and "±" in text


def test_controller_specs() -> None:
    assert ControllerSpec.parse("fixed:450").fixed_rate_veh_h == 450.0
    assert ControllerSpec.parse("alinea+q").queue_override
    assert [c.label for c in parse_controllers("none, pi-alinea")] == ["none", "pi-alinea"]
    for bad, message in [("mpc", "unknown controller 'mpc'"), ("fixed:fast", "not a rate"),
                         ("alinea:3", "takes no ':' parameter"), ("none,none", "listed twice"),
                         ("", "no controller")]:  # fmt: skip
        with pytest.raises(ConfigError, match=message):
            parse_controllers(bad)


def test_cli_reports_errors_without_a_traceback(tmp_path: Path, capsys) -> None:
    code = main(["compare", "--scenario", "corridor:0", "--out", str(tmp_path)])
    assert code == 2
    assert "corridor:0" in capsys.readouterr().err


def test_cli_lists_scenarios(capsys) -> None:
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert "glendale" in out and "CA-134E OR #1" in out and "CA-2S #3" in out


def test_mpc_predictions_in_the_time_series_are_the_models_for_that_interval(single_models):
    """mpc_pred1_pct of interval k is F(x(k-1), u(k)): the plan made from interval k - 1.

    With the study's formulation F is the identified model itself (the ramp-aware default
    feeds it the served flows of its queue states instead of the rates)."""
    from rampnet.coordinator.identification.model_io import load_model
    from rampnet.results.frames import timeseries_frame

    scenario, out, runs = single_models
    run = runs["sindyc-mpc@study"]
    model = load_model(json.loads((out / "runs.json").read_text())["models"]["sindyc-mpc@study"])
    frame = timeseries_frame([run])
    stations = frame[frame["element"] == "station"].set_index("k")
    checked = 0
    for prev, cur in zip(run.measurements[:-1], run.measurements[1:], strict=True):
        if cur.k < 0 or run.sources[cur.k][0] != "mpc":
            continue
        expected = model.predict(prev.occupancy_pct, cur.rate_veh_h)
        assert stations.loc[cur.k, "mpc_pred1_pct"] == pytest.approx(expected[0], abs=1e-6)
        checked += 1
    assert checked >= 3
    horizon = len(run.solver[0]["x_pred"]) - 1
    assert np.isnan(stations.loc[horizon - 2, "mpc_predN_pct"])
    assert np.isfinite(stations.loc[horizon - 1, "mpc_predN_pct"])
    laws = runs["dmd-mpc"]  # a second MPC: its own predictions, not the other's
    assert not np.allclose(
        timeseries_frame([laws]).query("element == 'station'")["mpc_pred1_pct"].iloc[2:],
        stations["mpc_pred1_pct"].iloc[2:],
    )


@pytest.fixture(scope="module")
def network_laws(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cmp_network_laws")
    code = main([
        "compare", "--scenario", "corridor:3", "--controllers", "hero,metaline", "--seeds", "1",
        "--duration", "1200", "--burn-in", "600", "--jobs", "2", "--out", str(out),
        "--no-progress",
    ])  # fmt: skip
    assert code == 0
    return out


def test_hero_and_metaline_run_in_compare(network_laws: Path) -> None:
    """Each step's rates and sources are what the law computes from the recorded interval."""
    scenario = load_scenario("corridor:3").with_control(duration_s=1200.0, burn_in_s=600.0)
    ts = pd.read_parquet(network_laws / "timeseries.parquet")
    summary = pd.read_csv(network_laws / "summary.csv")
    assert set(summary["controller"]) == {"hero", "metaline"}
    for label in ("hero", "metaline"):
        controller = ControllerSpec.parse(label).build(scenario)
        run = ts[ts["controller"] == label]
        meters = run[run["element"] == "meter"].pivot(index="k", columns="id")
        occupancy = run[run["element"] == "station"].pivot(index="k", columns="id")
        occupancy = occupancy["occupancy_pct"][list(scenario.station_ids)]
        ids = list(scenario.meter_ids)
        replayed_sources = []
        for k in range(-1, scenario.control.steps - 1):
            rates = meters["rate_veh_h"][ids].loc[k].to_numpy()
            if label == "hero":
                stations = [scenario.station_index(m.station) for m in scenario.meters]
                readings = hero_readings(
                    occupancy.loc[k].to_numpy(), meters["queue_veh"][ids].loc[k].to_numpy(),
                    meters["backlog_veh"][ids].loc[k].to_numpy(),
                    meters["discharged_veh"][ids].loc[k].to_numpy(), stations, 120.0,
                )  # fmt: skip
                decision = controller.hero.decide(readings, rates.tolist())
                sources = tuple(HERO_SOURCES[role] for role in decision.roles)
            else:
                decision = controller.metaline.decide(occupancy.loc[k].tolist(), rates.tolist())
                sources = decision.sources
            np.testing.assert_array_equal(
                meters["rate_veh_h"][ids].loc[k + 1].to_numpy(), decision.rates_veh_h
            )
            assert tuple(meters["source"][ids].loc[k + 1]) == sources
            replayed_sources += sources
        if label == "hero":
            # seed 1 congests S1 from the start: a master and its slave appear in the window
            assert {"hero-master", "hero-slave"} <= set(replayed_sources)
        else:
            assert set(replayed_sources) == {"metaline"}
