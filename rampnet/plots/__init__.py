"""PNG plots of a results folder: time lines, space-time views, TTS, the occupancy–flow scatter,
and the figures of a distributed run; one module per kind of view.

Each view function returns its matplotlib ``Figure`` (drawn on the headless Agg backend);
:func:`save` writes and closes it, :func:`write_plots` writes all of a comparison's views.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from rampnet.common.scenario import Scenario
from rampnet.plots.context import CriticalOccupancy, PlotContext, critical_from_model, plot_context
from rampnet.plots.distributed import latency_histogram, solve_log_plot
from rampnet.plots.scatter import occupancy_flow
from rampnet.plots.spacetime import space_time
from rampnet.plots.style import save
from rampnet.plots.timelines import meter_queues, meter_rates, station_series
from rampnet.plots.tts import tts_per_step

__all__ = [
    "CAPTIONS",
    "CriticalOccupancy",
    "PlotContext",
    "critical_from_model",
    "latency_histogram",
    "plot_context",
    "save",
    "solve_log_plot",
    "write_plots",
]

#: The plots :func:`write_plots` writes, in reading order, with captions.
CAPTIONS = {
    "meter_queue.png": "Ramp queue (vehicles on the ramp, dashed: its storage) and insertion "
    "backlog (vehicles waiting to enter) per meter over time",
    "meter_rate.png": "Metering rate per meter over time, with r_min / r_max (dotted) and the "
    "source of each step (markers)",
    "tts_per_step.png": "Total time spent per control step, network and metered ramps",
    "space_time_occupancy.png": "Occupancy, distance along the freeway (km, from its first "
    "station; station order where the network gives no positions) × time per freeway, one "
    "column per controller; dashed: the analysis window's start (end of the burn-in)",
    "space_time_speed.png": "Speed (km/h), distance along the freeway (km, from its first "
    "station; station order where the network gives no positions) × time per freeway, one "
    "column per controller; dashed: the analysis window's start (end of the burn-in)",
    "station_occupancy.png": "Occupancy per station over time (dashed: the target tracked)",
    "station_flow.png": "Flow per station over time",
    "station_occupancy_flow.png": "Occupancy against flow per station over the analysis window, "
    "every seed; where a run's model file estimated a station's critical occupancy, a dashed "
    "line there, and its fitted triangular fundamental diagram (solid) where the file has one",
}


def write_plots(
    ts: pd.DataFrame,
    out: Path,
    target_occupancy_pct: float | None = None,
    *,
    scenario: Scenario | None = None,
    context: PlotContext | None = None,
) -> list[Path]:
    """Write a comparison's PNG plots (:data:`CAPTIONS`) into ``out``; returns their paths.

    Parameters
    ----------
    ts : DataFrame
        The time series (``timeseries.parquet``).
    out : Path
        Folder (created).
    target_occupancy_pct : float, optional
        Target line of the occupancy plot for a time series without ``target_pct``.
    scenario : Scenario, optional
        For the rate bounds, storage and queue-limit lines and the freeways of the space-time
        views (:func:`plot_context`); without it (and without ``context``) they are left out
        and the space-time views show the stations as one road.
    context : PlotContext, optional
        Instead of ``scenario``: a context made already (with the models' critical occupancy).
    """
    if context is None:
        context = plot_context(scenario) if scenario is not None else PlotContext()
    if target_occupancy_pct is None and scenario is not None:
        target_occupancy_pct = scenario.control.target_occupancy_pct
    out = Path(out)
    figures = {
        "meter_queue.png": meter_queues(ts, context),
        "meter_rate.png": meter_rates(ts, context),
        "tts_per_step.png": tts_per_step(ts),
        "space_time_occupancy.png": space_time(ts, context.freeways, "occupancy_pct",
                                               "occupancy (%)", "magma_r",
                                               km=context.station_km),
        "space_time_speed.png": space_time(ts, context.freeways, "speed_m_s", "speed (km/h)",
                                           "RdYlGn", km=context.station_km, scale=3.6),
        "station_occupancy.png": station_series(ts, "occupancy_pct", "occupancy (%)",
                                                target_occupancy_pct),
        "station_flow.png": station_series(ts, "flow_veh_h", "flow (veh/h)"),
        "station_occupancy_flow.png": occupancy_flow(ts, context),
    }  # fmt: skip
    return [save(figure, out / name) for name, figure in figures.items()]
