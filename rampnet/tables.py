"""The study's three tables as markdown, mean ± std over seeds, plus TTS and throughput."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

__all__ = ["BASELINE", "comparison_tables", "mean_std"]

BASELINE = "none"


def mean_std(values: pd.Series | np.ndarray, digits: int = 2) -> str:
    """``"mean ± std"`` over seeds (sample std; just the mean for a single seed)."""
    arr = np.asarray(values, dtype=float)
    arr = arr[~np.isnan(arr)]
    if arr.size == 0:
        return "–"
    if arr.size == 1:
        return f"{arr[0]:.{digits}f}"
    return f"{arr.mean():.{digits}f} ± {arr.std(ddof=1):.{digits}f}"


def _table(frame: pd.DataFrame, row: str, value: str, controllers: Sequence[str], digits: int,
           average_label: str = "Average") -> str:  # fmt: skip
    order = list(dict.fromkeys(frame[row]))
    lines = [
        "| " + " | ".join([row, *controllers]) + " |",
        "|" + "---|" * (len(controllers) + 1),
    ]
    for item in order:
        cells = [
            mean_std(frame[(frame[row] == item) & (frame["controller"] == c)][value], digits)
            for c in controllers
        ]
        lines.append("| " + " | ".join([str(item), *cells]) + " |")
    # The average over rows is taken per seed first, so its spread is the spread over seeds.
    per_seed = frame.groupby(["controller", "seed"])[value].mean().reset_index()
    cells = [mean_std(per_seed[per_seed["controller"] == c][value], digits) for c in controllers]
    lines.append("| " + " | ".join([f"**{average_label}**", *cells]) + " |")
    return "\n".join(lines)


def comparison_tables(
    summary: pd.DataFrame, stations: pd.DataFrame, meters: pd.DataFrame, title: str
) -> str:
    """Markdown with the study's tables for a ``rampnet compare`` results folder.

    Parameters
    ----------
    summary, stations, meters : DataFrame
        The frames of ``summary.csv``, ``stations.csv`` and ``meters.csv``.
    title : str
        Heading (e.g. the scenario's name and seeds).

    Returns
    -------
    str
    """
    controllers = list(dict.fromkeys(summary["controller"]))
    seeds = sorted(set(summary["seed"]))
    parts = [
        f"# {title}",
        "",
        f"Seeds: {', '.join(str(s) for s in seeds)}. Cells are mean ± std over seeds (sample std).",
        "",
        "## Average deviation from the desired occupancy |occ − ô| per station (%)",
        "",
        _table(stations, "station", "occ_dev_pct", controllers, 2),
        "",
    ]
    if BASELINE in controllers:
        base = stations[stations["controller"] == BASELINE][["seed", "station", "flow_veh_h"]]
        gains = stations.merge(base, on=["seed", "station"], suffixes=("", "_base"))
        gains["flow_gain_veh_h"] = gains["flow_veh_h"] - gains["flow_veh_h_base"]
        others = [c for c in controllers if c != BASELINE]
        parts += [
            "## Average flow gain over no control per station (veh/h)",
            "",
            "Gain of each seed over the no-control run of the same seed.",
            "",
            _table(gains, "station", "flow_gain_veh_h", others, 0)
            if others
            else "(no other controller)",
            "",
        ]
    else:
        parts += [
            "## Average flow gain over no control per station (veh/h)",
            "",
            f"(not computed: controller {BASELINE!r} was not run)",
            "",
        ]
    parts += [
        "## Average green share per meter (%)",
        "",
        _table(meters, "meter", "green_share_pct", controllers, 1),
        "",
        "## Network totals over the analysis window",
        "",
        "| controller | TTS (veh·h) | throughput (veh) | mean ramp delay (s) "
        "| max ramp queue (veh) |",
        "|---|---|---|---|---|",
    ]
    for c in controllers:
        rows = summary[summary["controller"] == c]
        parts.append(
            f"| {c} | {mean_std(rows['tts_veh_h'], 1)} | {mean_std(rows['throughput_veh'], 0)} "
            f"| {mean_std(rows['mean_ramp_delay_s'], 1)} "
            f"| {mean_std(rows['max_ramp_queue_veh'], 0)} |"
        )
    return "\n".join(parts) + "\n"
