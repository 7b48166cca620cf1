"""The plots of a real short comparison: what each view draws is the time series' numbers."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from rampnet.compare.run import run_comparison
from rampnet.control.specs import ControllerSpec
from rampnet.networks import load_scenario
from rampnet.networks.geometry import scenario_geometry
from rampnet.plots import (
    CAPTIONS,
    CriticalOccupancy,
    critical_from_model,
    plot_context,
    write_plots,
)
from rampnet.plots.freeways import station_freeways
from rampnet.plots.scatter import occupancy_flow
from rampnet.plots.spacetime import space_time
from rampnet.plots.timelines import meter_queues, meter_rates, station_series
from rampnet.plots.tts import tts_per_step

CONTROLLERS = ("none", "alinea+q")


@pytest.fixture(scope="module")
def comparison(tmp_path_factory: pytest.TempPathFactory) -> tuple[pd.DataFrame, object]:
    """A real comparison on corridor:3 (none, ALINEA with the queue override; seeds 1, 2)."""
    scenario = load_scenario("corridor:3").with_control(duration_s=720.0, burn_in_s=240.0)
    out = tmp_path_factory.mktemp("plots")
    run_comparison(scenario, [ControllerSpec.parse(c) for c in CONTROLLERS], [1, 2], out,
                   progress=False)  # fmt: skip
    return pd.read_parquet(out / "timeseries.parquet"), scenario


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _lines(ax) -> dict[str, object]:
    return {line.get_label(): line for line in ax.get_lines()}


def _mean(ts: pd.DataFrame, element: str, ident: str, controller: str, y: str) -> pd.Series:
    sub = ts[(ts["element"] == element) & (ts["id"] == ident) & (ts["controller"] == controller)]
    return sub.groupby("t_end_s")[y].mean()


def test_station_freeways_follow_the_road() -> None:
    assert station_freeways(load_scenario("glendale")) == (
        ("CA-134E #1", "CA-134E #2", "CA-134E #3"), ("I-5N #1", "I-5N #2"),
        ("CA-2S #1", "CA-2S #2", "CA-2S #3"))  # fmt: skip
    assert station_freeways(load_scenario("corridor:3")) == (("S1", "S2", "S3"),)
    assert station_freeways(load_scenario("single")) == (("S1",),)


def test_critical_occupancy_from_a_model_file() -> None:
    doc = {"targets": [
        {"station_id": "S1", "target_pct": 12.0, "fd": {"critical_pct": 13.5, "free_slope": 500.0,
                                                         "congested_slope": 60.0,
                                                         "capacity_veh_h": 6750.0}},
        {"station_id": "S2", "target_pct": 15.0, "fd": None},
    ]}  # fmt: skip
    found = critical_from_model(doc)
    assert found["S1"].critical_pct == 13.5 and found["S1"].fd["capacity_veh_h"] == 6750.0
    assert found["S2"] == CriticalOccupancy(15.0, None)  # no diagram: the target
    assert critical_from_model({"targets": None}) == {}


def test_rates_show_bounds_sources_and_no_offset(comparison) -> None:
    ts, scenario = comparison
    context = plot_context(scenario)
    fig = meter_rates(ts, context)
    fig.canvas.draw()
    ax = fig.axes[0]
    r_min, r_max = scenario.control.r_min_veh_h, scenario.control.r_max_veh_h
    assert ax.get_ylim() == pytest.approx((r_min - 80.0, r_max + 80.0))
    assert ax.yaxis.get_offset_text().get_text() == ""
    flat = {tuple(line.get_ydata()) for line in ax.get_lines() if len(line.get_ydata()) == 2}
    assert {(r_min, r_min), (r_max, r_max)} <= flat
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[:2] == list(CONTROLLERS)
    assert f"r_min / r_max ({r_min:g} / {r_max:g})" in labels
    assert "step from: local law" in labels
    # One marker per analysis step whose rate came from the local law (every step here).
    meter = ts[(ts["element"] == "meter") & (ts["id"] == "M1") & (ts["controller"] == "alinea+q")]
    local_steps = meter.groupby("t_end_s")["source"].agg(lambda s: s.mode().iloc[0])
    markers = [line for line in ax.get_lines() if line.get_marker() == "." and
               line.get_color() == _lines(ax)["alinea+q"].get_color()]  # fmt: skip
    assert len(markers[0].get_xdata()) == int((local_steps == "local").sum()) > 0
    np.testing.assert_allclose(_lines(ax)["alinea+q"].get_ydata(),
                               _mean(ts, "meter", "M1", "alinea+q", "rate_veh_h"))  # fmt: skip


def test_queue_and_backlog_with_storage_and_queue_limit(comparison) -> None:
    ts, scenario = comparison
    fig = meter_queues(ts, plot_context(scenario))
    ramp, backlog = fig.axes[0], fig.axes[1]
    storage = float(scenario_geometry(scenario).storage_veh[0])
    lines = _lines(ramp)
    assert lines[f"storage ({storage:.0f} veh)"].get_ydata()[0] == pytest.approx(storage)
    limit = scenario.meters[0].queue_limit_veh
    assert f"queue limit ({limit:.0f} veh)" in lines  # alinea+q uses it
    np.testing.assert_allclose(_lines(backlog)["none"].get_ydata(),
                               _mean(ts, "meter", "M1", "none", "backlog_veh"))  # fmt: skip
    np.testing.assert_allclose(lines["alinea+q"].get_ydata(),
                               _mean(ts, "meter", "M1", "alinea+q", "queue_veh"))  # fmt: skip
    # Without a queue-override controller there is no queue-limit line.
    plain = meter_queues(ts[ts["controller"] == "none"], plot_context(scenario))
    assert not any(k.startswith("queue limit") for k in _lines(plain.axes[0]))


def test_spread_over_seeds_is_a_band_only_for_several_seeds(comparison) -> None:
    ts, _ = comparison
    fig = station_series(ts, "occupancy_pct", "occupancy (%)")
    ax = fig.axes[0]
    assert len(ax.collections) == len(CONTROLLERS)  # one band per controller
    band = ax.collections[0].get_paths()[0].vertices[:, 1]
    sub = ts[(ts["element"] == "station") & (ts["id"] == "S1") & (ts["controller"] == "none")]
    by_time = sub.groupby("t_end_s")["occupancy_pct"]
    assert band.min() == pytest.approx(by_time.min().min())
    assert band.max() == pytest.approx(by_time.max().max())
    assert "mean over 2 seeds" in fig._suptitle.get_text()
    assert "target ô" in [t.get_text() for t in ax.get_legend().get_texts()]
    one = station_series(ts[ts["seed"] == 1], "occupancy_pct", "occupancy (%)")
    assert len(one.axes[0].collections) == 0
    assert "mean over" not in one._suptitle.get_text() and "seed 1" in one._suptitle.get_text()


def test_space_time_holds_the_mean_over_seeds(comparison) -> None:
    ts, scenario = comparison
    freeways = plot_context(scenario).freeways
    fig = space_time(ts, freeways, "occupancy_pct", "occupancy (%)", "magma_r")
    panels = [ax for ax in fig.axes if ax.get_title() in CONTROLLERS]
    assert [ax.get_title() for ax in panels] == list(CONTROLLERS)
    mesh = panels[1].collections[0].get_array().reshape(3, -1)
    stations = ts[(ts["element"] == "station") & (ts["controller"] == "alinea+q")]
    expected = stations.pivot_table(index="id", columns="t_end_s", values="occupancy_pct",
                                    aggfunc="mean").loc[list(freeways[0])]  # fmt: skip
    np.testing.assert_allclose(np.asarray(mesh), expected.to_numpy())
    assert [t.get_text() for t in panels[0].get_yticklabels()] == list(freeways[0])


def test_tts_per_step_network_and_ramps(comparison) -> None:
    ts, _ = comparison
    fig = tts_per_step(ts)
    network, ramps = fig.axes[:2]
    net = ts[(ts["element"] == "network") & (ts["controller"] == "none")]
    np.testing.assert_allclose(_lines(network)["none"].get_ydata(),
                               net.groupby("t_end_s")["tts_veh_h"].mean())  # fmt: skip
    meters = ts[(ts["element"] == "meter") & (ts["controller"] == "alinea+q")]
    per_seed = meters.groupby(["seed", "t_end_s"])["ramp_time_veh_s"].sum() / 3600.0
    np.testing.assert_allclose(_lines(ramps)["alinea+q"].get_ydata(),
                               per_seed.groupby("t_end_s").mean())  # fmt: skip
    assert per_seed.max() > 0


def test_scatter_marks_the_models_critical_occupancy(comparison) -> None:
    ts, scenario = comparison
    fd = {"critical_pct": 14.0, "free_slope": 480.0, "congested_slope": 50.0,
          "capacity_veh_h": 6720.0}  # fmt: skip
    context = plot_context(scenario, {"alinea+q": {"S2": CriticalOccupancy(14.0, fd)}})
    fig = occupancy_flow(ts, context)
    s1, s2 = fig.axes[0], fig.axes[1]
    marked = [k for k in _lines(s2) if k.startswith("critical occupancy 14.0 %")]
    assert marked == ["critical occupancy 14.0 % (model of alinea+q)"]
    assert not [k for k in _lines(s1) if k.startswith("critical occupancy")]
    diagram = [line for line in s2.get_lines() if len(line.get_xdata()) == 60][0]
    x, y = diagram.get_xdata(), diagram.get_ydata()
    assert np.interp(14.0, x, y) == pytest.approx(6720.0, rel=0.02)  # the peak at capacity
    window = ts[(ts["element"] == "station") & (ts["k"] >= 0) & (ts["id"] == "S1")]
    assert sum(len(c.get_offsets()) for c in s1.collections) == len(window)


def test_write_plots_writes_every_view(comparison, tmp_path: Path) -> None:
    ts, scenario = comparison
    written = write_plots(ts, tmp_path, scenario=scenario)
    assert [p.name for p in written] == list(CAPTIONS)
    assert all(p.stat().st_size > 10_000 for p in written)
    # Without a scenario (the old call) the plots are still written, without its lines.
    assert len(write_plots(ts, tmp_path / "bare", 15.0)) == len(CAPTIONS)
