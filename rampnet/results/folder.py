"""What every run command writes into its results folder: the tables, the time series, the plots
and each run's (x, u) trajectory for identification.

``rampnet compare`` and ``rampnet launch`` both end here, so a folder of either reads the same
(``rampnet report``, ``rampnet identify --data``).
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from rampnet.common.scenario import Scenario, load_scenario
from rampnet.control.episode import EpisodeResult
from rampnet.plots import write_plots
from rampnet.results.frames import meters_frame, stations_frame, summary_frame, timeseries_frame
from rampnet.results.run_records import run_stem
from rampnet.results.tables import comparison_tables

if TYPE_CHECKING:
    from rampnet.coordinator.identification.dataset import Trajectory

__all__ = [
    "BATCH_PARTS",
    "clear_batch",
    "earlier_batch",
    "recorded_trajectory",
    "save_run_trajectory",
    "write_results",
]

#: The folders a batch writes run by run into its results folder (beside ``runs.json``).
BATCH_PARTS = ("runs", "sumo", "trajectories", "training")
#: At most this many run files are read to say what a folder without ``runs.json`` holds.
_MAX_DESCRIBED = 200


def _listing(values: Sequence[object]) -> str:
    return ", ".join(str(v) for v in values) or "none"


def _from_run_files(files: Sequence[Path]) -> str:
    """What the run files hold: scenario, controllers and seeds (their first few hundred)."""
    scenarios: dict[str, None] = {}
    controllers: dict[str, None] = {}
    seeds: set[int] = set()
    for path in files[:_MAX_DESCRIBED]:
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
            scenarios[str(record["scenario"])] = None
            controllers[str(record["controller"])] = None
            seeds.add(int(record["seed"]))
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return (f"scenario {_listing(list(scenarios))}: controllers {_listing(list(controllers))} "
            f"on seeds {_listing(sorted(seeds))}")  # fmt: skip


def earlier_batch(out: Path) -> str | None:
    """What an earlier batch left in results folder ``out``, or None if it left nothing.

    Parameters
    ----------
    out : Path
        A results folder (it need not exist).

    Returns
    -------
    str or None
        For messages: the scenario, controllers and seeds of its ``runs.json`` (or, of a batch
        that never finished, of its run files) and how many run files ``runs/`` holds; None
        for a missing or empty folder or one without ``runs.json`` and :data:`BATCH_PARTS`.
    """
    runs_json = out / "runs.json"
    parts = [name for name in BATCH_PARTS if (out / name).is_dir() and any((out / name).iterdir())]
    if not runs_json.is_file() and not parts:
        return None
    files = sorted((out / "runs").glob("*.json"))
    try:
        record = json.loads(runs_json.read_text(encoding="utf-8"))
        what = (
            f"runs.json of scenario {record['scenario']!r}: controllers "
            f"{_listing(record['controllers'])} on seeds {_listing(record['seeds'])}"
        )
    except (OSError, ValueError, KeyError, TypeError):
        if files:
            what = f"an unfinished batch (no runs.json) of {_from_run_files(files)}"
        else:
            what = f"no finished run, but files in {', '.join(f'{p}/' for p in parts)}"
    return f"{what}; {len(files)} run file{'s' if len(files) != 1 else ''} in runs/"


def clear_batch(out: Path) -> None:
    """Remove what a batch wrote run by run into ``out`` (:data:`BATCH_PARTS` and
    ``runs.json``); the tables and plots it wrote at the end are written over by the next."""
    for name in BATCH_PARTS:
        shutil.rmtree(out / name, ignore_errors=True)
    (out / "runs.json").unlink(missing_ok=True)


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


def recorded_trajectory(record_path: Path, input_kind: str = "rate") -> Trajectory:
    """The identification trajectory of a kept run file, with either input.

    The run files (``runs/*.json``) keep every interval's rates and discharged vehicles, so a
    folder whose trajectories were written with one input (or not kept) gives either one again:
    the same intervals as :func:`save_run_trajectory` (from the last burn-in step on).

    Parameters
    ----------
    record_path : Path
        A run file written by :func:`rampnet.results.run_records.write_run`.
    input_kind : {"rate", "served"}
        u from the commanded rates or the served flows (veh/h).

    Raises
    ------
    ConfigError
        If the record's scenario file is gone and its scenario is not a bundled one.
    DatasetError
        If its measurements do not make a trajectory (see ``trajectory_from_measurements``).
    """
    from rampnet.coordinator.identification.dataset import trajectory_from_measurements
    from rampnet.networks.registry import resolve
    from rampnet.sim.measurement import IntervalMeasurement

    record = json.loads(Path(record_path).read_text(encoding="utf-8"))
    scenario_file = Path(record.get("scenario_file") or "")
    if not scenario_file.is_file():  # a folder from another machine: the bundled scenario
        scenario_file = resolve(str(record["scenario"]))
    scenario = load_scenario(scenario_file)
    measurements = [IntervalMeasurement.from_record(m) for m in record["measurements"]]
    return trajectory_from_measurements(
        [m for m in measurements if m.k >= -1],
        station_ids=scenario.station_ids,
        meter_ids=scenario.meter_ids,
        scenario=scenario.name,
        controller=str(record["controller"]),
        seed=int(record["seed"]),
        source=str(record_path),
        extra={
            "dither_veh_h": float(record["dither_veh_h"]),
            "scenario_file": str(scenario.path),
        },  # fmt: skip
        input_kind=input_kind,
    )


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
