"""Details of the report's views on a small hand-made time series (no SUMO run): the space-time
views against distance in km with speed in km/h and the burn-in marked, the occupancy–flow
figure's title inside the figure and its lines named, and every timeline's title inside a
one-panel figure."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from rampnet.networks import load_scenario
from rampnet.plots import CAPTIONS, CriticalOccupancy, plot_context
from rampnet.plots.scatter import occupancy_flow
from rampnet.plots.spacetime import ANALYSIS_START, space_time
from rampnet.plots.timelines import meter_queues, meter_rates, station_series
from rampnet.plots.tts import tts_per_step


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _series(stations: list[str]) -> pd.DataFrame:
    """Two controllers, one seed, two burn-in steps (k < 0) and four analysis steps of 60 s."""
    rows = []
    for c, controller in enumerate(("a", "b")):
        for i, station in enumerate(stations):
            for k in range(-2, 4):
                rows.append({"controller": controller, "seed": 1, "k": k, "element": "station",
                             "id": station, "t_end_s": 60.0 * (k + 3),
                             "occupancy_pct": 5.0 + i + k + c, "flow_veh_h": 3000.0 + 100 * k,
                             "speed_m_s": 20.0 + i - c})  # fmt: skip
    return pd.DataFrame(rows)


def _inside(fig) -> bool:
    fig.canvas.draw()
    box = fig._suptitle.get_window_extent(fig.canvas.get_renderer())
    return fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1


def test_space_time_against_distance_in_km_h_with_the_burn_in_marked() -> None:
    context = plot_context(load_scenario("corridor:3"))
    assert context.station_km["S1"] == 0.0 and 0 < context.station_km["S2"]
    ts = _series(["S1", "S2", "S3"])
    fig = space_time(ts, context.freeways, "speed_m_s", "speed (km/h)", "RdYlGn",
                     km=context.station_km, scale=3.6)  # fmt: skip
    first, second = (ax for ax in fig.axes if ax.get_title() in ("a", "b"))
    km = [context.station_km[s] for s in ("S1", "S2", "S3")]
    np.testing.assert_allclose(first.get_yticks(), km)
    assert [t.get_text() for t in first.get_yticklabels()] == [f"{v:.1f}" for v in km]
    assert first.get_ylabel() == "distance (km)"
    mesh = np.asarray(second.collections[0].get_array()).reshape(3, -1)
    np.testing.assert_allclose(mesh[:, 0], [3.6 * 19.0, 3.6 * 20.0, 3.6 * 21.0])  # km/h
    start = [line for line in first.get_lines() if line.get_label() == ANALYSIS_START]
    assert len(start) == 1 and start[0].get_xdata()[0] == pytest.approx(2.0)  # min: k = 0
    (right,) = second.child_axes  # the station names on the right of the last column
    right.figure.canvas.draw()
    assert [t.get_text() for t in right.get_yticklabels()] == ["S1", "S2", "S3"]
    assert "distance × time" in fig._suptitle.get_text() and _inside(fig)
    assert "km" in CAPTIONS["space_time_speed.png"] and "km/h" in CAPTIONS["space_time_speed.png"]


def test_space_time_without_positions_keeps_station_order_and_says_so() -> None:
    fig = space_time(_series(["S1", "S2"]), [("S1", "S2")], "occupancy_pct", "occupancy (%)",
                     "magma_r")  # fmt: skip
    ax = next(ax for ax in fig.axes if ax.get_title() == "a")
    assert [t.get_text() for t in ax.get_yticklabels()] == ["S1", "S2"]
    assert "not to scale" in ax.get_ylabel()
    assert "station × time" in fig._suptitle.get_text()


def test_occupancy_flow_title_fits_and_its_lines_are_named() -> None:
    context = plot_context(load_scenario("single"))
    ts = _series(["S1"])
    assert _inside(occupancy_flow(ts, context))  # one panel: the title was wider than it
    fd = {"critical_pct": 14.0, "free_slope": 480.0, "congested_slope": 50.0,
          "capacity_veh_h": 6720.0}  # fmt: skip
    marked = plot_context(
        load_scenario("single"),
        {"b": {"S1": CriticalOccupancy(14.0, fd)}, "a": {"S1": CriticalOccupancy(12.0)}},
    )
    fig = occupancy_flow(ts, marked)
    labels = [line.get_label() for line in fig.axes[0].get_lines()]
    assert "fundamental diagram (model of b)" in labels  # drawn where the file has one
    assert not any("model of a" in label and "fundamental" in label for label in labels)
    assert "fundamental diagram" not in fig._suptitle.get_text()  # no promise in the title
    assert "where the file has one" in CAPTIONS["station_occupancy_flow.png"]


def _with_a_meter(ts: pd.DataFrame) -> pd.DataFrame:
    """The series plus one meter's rows (rate, queue, backlog, ramp time) for every step."""
    steps = ts[ts.element == "station"].drop_duplicates(["controller", "seed", "k"])
    meter = steps.assign(element="meter", id="M1", rate_veh_h=900.0, source="local",
                         queue_veh=10.0, backlog_veh=2.0, ramp_time_veh_s=1200.0,
                         tts_veh_h=5.0)  # fmt: skip
    network = steps.assign(element="network", id="network", tts_veh_h=50.0)
    return pd.concat([ts, meter, network], ignore_index=True)


def test_every_timeline_title_fits_a_one_panel_figure() -> None:
    # a scenario of one station and one meter: one panel, narrower than the titles that name
    # the seeds (the metering-rate title was cut at both ends in such a report)
    context = plot_context(load_scenario("single"))
    one = _series(["S1"])
    ts = _with_a_meter(pd.concat([one.assign(seed=seed) for seed in (1, 2, 3)]))
    figures = {
        "rates": meter_rates(ts, context),
        "queues": meter_queues(ts, context),
        "occupancy": station_series(ts, "occupancy_pct", "occupancy (%)", 15.0),
        "tts": tts_per_step(ts),
    }
    for name, fig in figures.items():
        assert _inside(fig), name
    assert "metering rate per meter" in figures["rates"]._suptitle.get_text().replace("\n", " ")
