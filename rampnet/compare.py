"""``rampnet compare``: every controller on every seed, written into a results folder."""

from __future__ import annotations

import json
import multiprocessing
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import pandas as pd

from rampnet.controllers import ControllerSpec
from rampnet.plots import write_plots
from rampnet.results import meters_frame, stations_frame, summary_frame, timeseries_frame
from rampnet.runner import EpisodeResult, run_episode
from rampnet.tables import comparison_tables
from sim.scenario import Scenario

__all__ = ["CompareOutput", "run_comparison"]


class CompareOutput:
    """Paths and frames of a finished comparison."""

    def __init__(self, out: Path, summary: pd.DataFrame, results: list[EpisodeResult],
                 wall_s: float) -> None:  # fmt: skip
        self.out = out
        self.summary = summary
        self.results = results
        self.wall_s = wall_s


def _run_one(scenario: Scenario, controller: ControllerSpec, seed: int) -> EpisodeResult:
    return run_episode(scenario, controller, seed)


def run_comparison(
    scenario: Scenario,
    controllers: Sequence[ControllerSpec],
    seeds: Sequence[int],
    out: Path,
    *,
    jobs: int = 1,
    progress: bool = True,
) -> CompareOutput:
    """Run each controller on each seed and write the result files into ``out``.

    Runs go to worker processes (libsumo holds one simulation per process); ``jobs`` of them at
    once. Files written: ``summary.csv``, ``stations.csv``, ``meters.csv``,
    ``timeseries.parquet``, ``tables.md``, ``runs.json`` and PNG plots.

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
    progress : bool
        Show a progress bar over the runs.
    """
    from tqdm import tqdm

    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    tasks = [(c, s) for c in controllers for s in seeds]
    results: dict[tuple[str, int], EpisodeResult] = {}
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=max(1, jobs), mp_context=context) as pool:
        futures = {pool.submit(_run_one, scenario, c, s): (c.label, s) for c, s in tasks}
        bar = tqdm(total=len(tasks), desc=f"compare {scenario.name}", unit="run",
                   disable=not progress)  # fmt: skip
        for future in as_completed(futures):
            results[futures[future]] = future.result()
            bar.set_postfix_str(f"{futures[future][0]} seed {futures[future][1]}")
            bar.update()
        bar.close()
    ordered = [results[(c.label, s)] for c, s in tasks]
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
        "wall_s": wall_s,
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
    return CompareOutput(out, summary, ordered, wall_s)
