"""``rampnet compare``: every controller on every seed, written into a results folder."""

from __future__ import annotations

import json
import multiprocessing
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from rampnet.controllers import ControllerSpec
from rampnet.errors import SimulationError
from rampnet.plots import write_plots
from rampnet.results import meters_frame, stations_frame, summary_frame, timeseries_frame
from rampnet.runner import EpisodeResult, run_episode
from rampnet.tables import comparison_tables
from sim.scenario import Scenario

__all__ = ["CompareOutput", "run_comparison"]


@dataclass(frozen=True)
class CompareOutput:
    """A finished comparison: its folder, summary, runs and the runs that failed."""

    out: Path
    summary: pd.DataFrame
    results: list[EpisodeResult]
    failures: dict[tuple[str, int], str]
    wall_s: float


def _run_one(
    scenario: Scenario, controller: ControllerSpec, seed: int, dither_veh_h: float
) -> EpisodeResult:
    return run_episode(scenario, controller, seed, dither_veh_h=dither_veh_h)


def _save_trajectory(result: EpisodeResult, out: Path, dither_veh_h: float) -> Path:
    """Write a run's (x, u) trajectory for identification, from the last burn-in step on."""
    from coordinator.dataset import save_trajectory, trajectory_from_measurements

    scenario = result.scenario
    path = out / "trajectories" / f"{result.controller}_seed{result.seed}.npz"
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
    )
    return save_trajectory(trajectory, path)


def run_comparison(
    scenario: Scenario,
    controllers: Sequence[ControllerSpec],
    seeds: Sequence[int],
    out: Path,
    *,
    jobs: int = 1,
    dither_veh_h: float = 0.0,
    progress: bool = True,
) -> CompareOutput:
    """Run each controller on each seed and write the result files into ``out``.

    Runs go to worker processes (libsumo holds one simulation per process); ``jobs`` of them at
    once. Files written: ``summary.csv``, ``stations.csv``, ``meters.csv``,
    ``timeseries.parquet``, ``tables.md``, ``runs.json``, PNG plots, and each run's (x, u)
    trajectory as ``trajectories/<controller>_seed<seed>.npz`` (written as soon as the run ends).

    Parameters
    ----------
    scenario : Scenario
    controllers : sequence of ControllerSpec
    seeds : sequence of int
        SUMO seeds; every controller sees the same seeds.
    out : Path
        Results folder (created).
    jobs : int
        Parallel worker processes (>= 1).
    dither_veh_h : float
        Excitation added to every law's rate (veh/h, see :func:`rampnet.runner.run_episode`).
    progress : bool
        Show a progress bar over the runs.
    """
    from tqdm import tqdm

    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    tasks = [(c, s) for c in controllers for s in seeds]
    results: dict[tuple[str, int], EpisodeResult] = {}
    failures: dict[tuple[str, int], str] = {}
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=max(1, jobs), mp_context=context) as pool:
        futures = {
            pool.submit(_run_one, scenario, c, s, dither_veh_h): (c.label, s) for c, s in tasks
        }
        bar = tqdm(total=len(tasks), desc=f"compare {scenario.name}", unit="run",
                   disable=not progress)  # fmt: skip
        for future in as_completed(futures):
            key = futures[future]
            try:
                results[key] = future.result()
                _save_trajectory(results[key], out, dither_veh_h)
            except Exception as exc:  # noqa: BLE001 - one failed run must not lose the others
                failures[key] = f"{type(exc).__name__}: {exc}"
            bar.set_postfix_str(f"{key[0]} seed {key[1]}")
            bar.update()
        bar.close()
    ordered = [results[(c.label, s)] for c, s in tasks if (c.label, s) in results]
    if not ordered:
        raise SimulationError(f"every run failed: {failures}")
    summary = summary_frame(ordered)
    stations = stations_frame(ordered)
    meters = meters_frame(ordered)
    summary.to_csv(out / "summary.csv", index=False)
    stations.to_csv(out / "stations.csv", index=False)
    meters.to_csv(out / "meters.csv", index=False)
    timeseries = timeseries_frame(ordered)
    timeseries.to_parquet(out / "timeseries.parquet", index=False)
    title = f"{scenario.name}: {', '.join(c.label for c in controllers)}"
    (out / "tables.md").write_text(comparison_tables(summary, stations, meters, title))
    write_plots(timeseries, out, scenario.control.target_occupancy_pct)
    wall_s = time.perf_counter() - started
    runs = {
        "scenario": scenario.name,
        "scenario_file": str(scenario.path),
        "control": {k: getattr(scenario.control, k) for k in scenario.control.__dataclass_fields__},
        "controllers": [c.label for c in controllers],
        "seeds": list(seeds),
        "jobs": jobs,
        "dither_veh_h": dither_veh_h,
        "wall_s": wall_s,
        "failures": [{"controller": c, "seed": s, "error": e} for (c, s), e in failures.items()],
        "runs": [
            {
                "controller": r.controller,
                "seed": r.seed,
                "wall_s": r.wall_s,
                "teleports": int(sum(m.teleports for m in r.measurements)),
                "law_notes": [list(n) for n in r.notes],
            }
            for r in ordered
        ],
    }
    (out / "runs.json").write_text(json.dumps(runs, indent=2))
    return CompareOutput(out, summary, ordered, failures, wall_s)
