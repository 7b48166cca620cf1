"""What ``rampnet compare`` and ``rampnet launch`` print when a run ends: the summary table
rounded, each controller's ramp side (insertion backlog, waits), the warnings SUMO logged, and
a distributed run's figures in their units."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import pandas as pd

__all__ = ["distributed_line", "sumo_warnings_line", "summary_lines"]


def summary_lines(summary: pd.DataFrame) -> list[str]:
    """The summary table (``summary.csv``'s columns, 2 decimals), then one line per controller
    with its insertion backlog at the end of the analysis window (veh: vehicles still waiting to
    enter the network), the mean and p95 wait per vehicle at the meters (s) and the share of
    vehicles over their meter's wait limit (%), as means over its seeds.

    Parameters
    ----------
    summary : DataFrame
        :func:`rampnet.results.frames.summary_frame`'s rows, one per (controller, seed).
    """
    with pd.option_context("display.width", 160, "display.max_columns", 20):
        lines = summary.round(2).to_string(index=False).splitlines()
    lines.append("ramps (mean over seeds where there are several):")
    for controller, rows in summary.groupby("controller", sort=False):
        seeds = f" over {len(rows)} seeds" if len(rows) > 1 else ""
        lines.append(
            f"  {controller}: insertion backlog at the end "
            f"{_number(rows['backlog_end_veh'].mean(), 0)} veh, wait "
            f"{_number(rows['ramp_wait_mean_s'].mean(), 1)} s mean, "
            f"{_number(rows['ramp_wait_p95_s'].mean(), 1)} s p95, "
            f"{_number(rows['ramp_wait_over_limit_pct'].mean(), 2)} % over the limit{seeds}"
        )
    return lines


def _number(value: float | None, digits: int, scale: float = 1.0) -> str:
    """``value * scale`` with ``digits`` decimals, or – when there is none (no vehicle served,
    no answer)."""
    if value is None or not math.isfinite(value):
        return "–"
    return f"{scale * value:.{digits}f}"


def distributed_line(distributed: Mapping[str, Any]) -> str:
    """A distributed run's figures in one line, rounded and in units: sources per step (those
    that occurred), misses (per meter that missed), latency p50/p99 (ms) and wall time (s).

    Parameters
    ----------
    distributed : mapping
        ``distributed.json`` as :func:`rampnet.launch.distributed_results.assemble_run` makes it.
    """
    sources = ", ".join(f"{s} {n}" for s, n in distributed["sources"].items() if n) or "none"
    misses = distributed["misses"]  # per meter, only those that missed
    missed = f"{sum(misses.values())}" + (
        f" ({', '.join(f'{m} {n}' for m, n in misses.items())})" if misses else ""
    )
    latency = distributed["latency_s"]
    return (
        f"meter-steps by source: {sources}; misses {missed}; latency p50/p99 "
        f"{_number(latency['p50'], 1, 1000.0)}/{_number(latency['p99'], 1, 1000.0)} ms; "
        f"wall {distributed['wall_s']:.1f} s"
    )


def sumo_warnings_line(warnings: Mapping[str, int | None]) -> str:
    """One line on the warnings SUMO wrote over a comparison's runs, and in which logs.

    Parameters
    ----------
    warnings : mapping of str to int or None
        Per run, its ``sumo.log`` (relative to the results folder) and the warnings in it; None
        for a run without a log (:attr:`rampnet.compare.run.CompareOutput.sumo_warnings`).

    Returns
    -------
    str
        ``N SUMO warnings over K runs, in <log> (n), …`` (the logs that have any, most first), or
        ``no SUMO warnings over K runs (logs in sumo/<run>/sumo.log)``; runs without a log are
        counted apart.
    """
    counted = {path: n for path, n in warnings.items() if n is not None}
    total = sum(counted.values())
    runs = f"{len(counted)} run{'s' if len(counted) != 1 else ''}"
    if total:
        ranked = sorted(((n, p) for p, n in counted.items() if n), key=lambda x: (-x[0], x[1]))
        files = ", ".join(f"{p} ({n})" for n, p in ranked)
        line = f"{total} SUMO warning{'s' if total != 1 else ''} over {runs}, in {files}"
    else:
        line = f"no SUMO warnings over {runs} (logs in sumo/<run>/sumo.log)"
    missing = len(warnings) - len(counted)
    if missing:
        line += f"; {missing} run{'s' if missing != 1 else ''} without a SUMO log"
    return line
