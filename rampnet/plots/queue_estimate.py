"""The queue the meters' loops estimated against the true vehicles between them, per ramp."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from rampnet.plots.context import PlotContext
from rampnet.plots.style import controller_colors, grid, new_figure, plain_axis

__all__ = ["estimated_meters", "queue_estimate_errors", "queue_estimate_plot"]

_ESTIMATE, _TRUE = "queue_estimate_veh", "queue_between_loops_veh"


def estimated_meters(ts: pd.DataFrame) -> list[str]:
    """The meters whose queue the loops estimated in ``ts`` (in order); [] when none did (no
    meter declared queue loops, or an older time series without the columns)."""
    if _ESTIMATE not in ts.columns:
        return []
    data = ts[(ts["element"] == "meter") & ts[_ESTIMATE].notna()]
    return list(dict.fromkeys(data["id"]))


def queue_estimate_errors(ts: pd.DataFrame, context: PlotContext) -> pd.DataFrame:
    """Per estimated meter: intervals, p95 and largest absolute error (veh) and the p95 as a
    share of the storage between its loops (%, NaN without the context's storage)."""
    rows = []
    meters = ts[ts["element"] == "meter"]
    for ident in estimated_meters(ts):
        sub = meters[(meters["id"] == ident) & meters[_ESTIMATE].notna()]
        error = np.abs(sub[_ESTIMATE].to_numpy(float) - sub[_TRUE].to_numpy(float))
        storage = context.loop_storage_veh.get(ident, np.nan)
        p95 = float(np.percentile(error, 95))
        rows.append({"meter": ident, "intervals": len(error), "p95_error_veh": p95,
                     "max_error_veh": float(error.max()), "storage_veh": storage,
                     "p95_error_pct_of_storage": 100.0 * p95 / storage})  # fmt: skip
    return pd.DataFrame(rows)


def queue_estimate_plot(ts: pd.DataFrame, context: PlotContext) -> Any:
    """One panel per estimated meter: the estimate against the true vehicles between its loops
    at the end of every interval of every run, the diagonal, ±10 % of the storage between the
    loops (dotted) and the p95 error in the title. None when no meter was estimated."""
    meters = estimated_meters(ts)
    if not meters:
        return None
    data = ts[(ts["element"] == "meter") & ts["id"].isin(meters)]
    colors = controller_colors(list(dict.fromkeys(data["controller"])))
    errors = queue_estimate_errors(ts, context).set_index("meter")
    fig, axes = new_figure(*grid(len(meters), 4), sharex=False, height=3.2)
    for ax, ident in zip(axes.flat, meters, strict=False):
        sub = data[data["id"] == ident]
        for controller, g in sub.groupby("controller", sort=False):
            ax.plot(g[_TRUE], g[_ESTIMATE], ls="none", marker=".", ms=3, alpha=0.6,
                    color=colors[controller], label=str(controller))  # fmt: skip
        top = float(np.nanmax([sub[_TRUE].max(), sub[_ESTIMATE].max(), 1.0]))
        storage = context.loop_storage_veh.get(ident)
        if storage is not None:
            top = max(top, storage)
            for side in (-1, 1):
                ax.plot([0, top], [side * 0.1 * storage, top + side * 0.1 * storage],
                        color="0.5", ls=":", lw=0.9)  # fmt: skip
        ax.plot([0, top], [0, top], color="k", lw=0.8)
        ax.set_xlim(0, top * 1.02)
        ax.set_ylim(0, top * 1.02)
        row = errors.loc[ident]
        share = row["p95_error_pct_of_storage"]
        extra = f" = {share:.1f} % of {row['storage_veh']:.0f}" if np.isfinite(share) else ""
        ax.set_title(f"{ident}: p95 error {row['p95_error_veh']:.1f} veh{extra}", fontsize=9)
        ax.set_xlabel("true vehicles between the loops", fontsize=8)
        ax.set_ylabel("estimate (veh)", fontsize=8)
        plain_axis(ax)
    for ax in list(axes.flat)[len(meters) :]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=7, loc="upper left")
    runs = data[["controller", "seed"]].drop_duplicates().shape[0]
    fig.suptitle(f"queue from the loops against the true count (every interval of {runs} runs)",
                 fontsize=11)  # fmt: skip
    return fig
