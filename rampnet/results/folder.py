"""What every run command writes into its results folder: the tables, the time series, the plots
and each run's (x, u) trajectory for identification.

``rampnet compare`` and ``rampnet launch`` both end here, so a folder of either reads the same
(``rampnet report``, ``rampnet identify --data``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from rampnet.common.scenario import Scenario
from rampnet.control.episode import EpisodeResult
from rampnet.plots import write_plots
from rampnet.results.frames import meters_frame, stations_frame, summary_frame, timeseries_frame
from rampnet.results.run_records import run_stem
from rampnet.results.tables import comparison_tables

__all__ = ["save_run_trajectory", "write_results"]


def save_run_trajectory(
    result: EpisodeResult, out: Path, dither_veh_h: float, *, input_kind: str = "rate"
) -> Path:
    """Write a run's (x, u) trajectory for identification, from the last burn-in step on.

    Parameters
    ----------
    result : EpisodeResult
    out : Path
        Results folder: the file is ``out/trajectories/<label>_seed<k>.npz``.
    dither_veh_h : float
        The run's dither (veh/h), recorded in the trajectory's ``extra``.
    input_kind : {"rate", "served"}
        u from the commanded rates (default) or the served flows (veh/h; see
        :mod:`rampnet.coordinator.identification.dataset`).

    Returns
    -------
    Path
        The file written.
    """
    from rampnet.coordinator.identification.dataset import (
        save_trajectory,
        trajectory_from_measurements,
    )

    scenario = result.scenario
    path = out / "trajectories" / f"{run_stem(result.controller, result.seed)}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    trajectory = trajectory_from_measurements(
        [m for m in result.measurements if m.k >= -1],
        station_ids=scenario.station_ids,
        meter_ids=scenario.meter_ids,
        scenario=scenario.name,
        controller=result.controller,
        seed=result.seed,
        source=str(path),
        extra={"dither_veh_h": dither_veh_h, "scenario_file": str(scenario.path)},
        input_kind=input_kind,
    )
    return save_trajectory(trajectory, path)


def write_results(
    out: Path, scenario: Scenario, labels: Sequence[str], results: Sequence[EpisodeResult]
) -> pd.DataFrame:
    """Write the result files every run command shares and return the summary.

    ``summary.csv``, ``stations.csv``, ``meters.csv``, ``timeseries.parquet``, ``tables.md`` and
    the PNG plots, into ``out``.
    """
    results = list(results)
    summary = summary_frame(results)
    stations = stations_frame(results)
    meters = meters_frame(results)
    summary.to_csv(out / "summary.csv", index=False)
    stations.to_csv(out / "stations.csv", index=False)
    meters.to_csv(out / "meters.csv", index=False)
    timeseries = timeseries_frame(results)
    timeseries.to_parquet(out / "timeseries.parquet", index=False)
    title = f"{scenario.name}: {', '.join(labels)}"
    (out / "tables.md").write_text(comparison_tables(summary, stations, meters, title))
    write_plots(timeseries, out, scenario.control.target_occupancy_pct, scenario=scenario)
    return summary
