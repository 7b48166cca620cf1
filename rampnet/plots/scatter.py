"""The occupancy–flow scatter per station, with the critical occupancy a model estimated."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from rampnet.plots.context import PlotContext
from rampnet.plots.style import controller_colors, grid, new_figure, plain_axis

__all__ = ["occupancy_flow"]

_FD = ("critical_pct", "free_slope", "congested_slope", "capacity_veh_h")


def occupancy_flow(ts: pd.DataFrame, context: PlotContext) -> Any:
    """One panel per station: occupancy against flow over the analysis window (every seed), and
    for each controller with a model file that estimated the station's critical occupancy a
    vertical line there, with the fitted triangular fundamental diagram where the file has one.
    """
    data = ts[(ts["element"] == "station") & (ts["k"] >= 0)]
    ids = list(dict.fromkeys(data["id"]))
    controllers = list(dict.fromkeys(data["controller"]))
    colors = controller_colors(controllers)
    rows, cols = grid(len(ids))
    fig, axes = new_figure(rows, cols, sharex=False)
    for ax, ident in zip(axes.flat, ids, strict=False):
        sub = data[data["id"] == ident]
        for controller, g in sub.groupby("controller", sort=False):
            ax.scatter(g["occupancy_pct"], g["flow_veh_h"], s=7, alpha=0.6,
                       color=colors[controller], label=str(controller))  # fmt: skip
        top = float(np.nanmax(sub["occupancy_pct"])) if len(sub) else 1.0
        shared: dict[float, list[str]] = {}  # one line for controllers sharing a model file
        for controller, stations in context.critical.items():
            if ident in stations:
                shared.setdefault(stations[ident].critical_pct, []).append(controller)
        for names in shared.values():
            found = context.critical[names[0]][ident]
            color = colors.get(names[0], "k") if len(names) == 1 else "k"
            ax.axvline(found.critical_pct, color=color, ls="--", lw=1.0,
                       label=f"critical occupancy {found.critical_pct:.1f} % "
                             f"(model of {', '.join(names)})")  # fmt: skip
            fd = found.fd or {}
            if all(isinstance(fd.get(k), int | float) for k in _FD):
                occ = np.linspace(0.0, max(top, fd["critical_pct"]) * 1.05, 60)
                flow = np.where(occ <= fd["critical_pct"], fd["free_slope"] * occ,
                                fd["capacity_veh_h"]
                                - fd["congested_slope"] * (occ - fd["critical_pct"]))  # fmt: skip
                ax.plot(occ, np.maximum(flow, 0.0), color=color, lw=0.9, alpha=0.8,
                        label=f"fundamental diagram (model of {', '.join(names)})")  # fmt: skip
        ax.set_title(str(ident), fontsize=10)
        ax.set_xlabel("occupancy (%)", fontsize=8)
        ax.set_ylabel("flow (veh/h)", fontsize=9)
        ax.set_xlim(left=0)
        ax.set_ylim(bottom=0)
        plain_axis(ax)
        ax.legend(fontsize=6, loc="lower right")
    for ax in list(axes.flat)[len(ids) :]:
        ax.set_visible(False)
    # one line per clause: with one or two panels a single line is wider than the figure
    fig.suptitle("occupancy against flow per station\n(analysis window, every seed)",
                 fontsize=11)  # fmt: skip
    return fig
