"""Space-time views: station × time heatmaps per freeway, one column per controller."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from rampnet.plots.style import new_figure, over_seeds

__all__ = ["space_time"]


def space_time(ts: pd.DataFrame, freeways: Sequence[Sequence[str]], y: str, label: str,
               cmap: str) -> Any:  # fmt: skip
    """Heatmaps of ``y`` (mean over seeds) with time across and the stations of each freeway
    down in driving order (upstream at the top); rows are freeways, columns controllers, one
    colour scale for all.

    Parameters
    ----------
    ts : DataFrame
        The time series.
    freeways : sequence of sequence of str
        Station ids per freeway in driving order (:func:`rampnet.plots.freeways.station_freeways`);
        empty: the stations in the time series' order as one freeway.
    y : str
        ``occupancy_pct`` or ``speed_m_s``; negative values (SUMO's "no vehicle") are blank.
    label : str
        Colour bar label.
    cmap : str
        Matplotlib colour map.
    """
    data = ts[ts["element"] == "station"]
    if not freeways:
        freeways = [list(dict.fromkeys(data["id"]))]
    controllers = list(dict.fromkeys(data["controller"]))
    grid = data.assign(value=data[y].where(data[y] >= 0)).pivot_table(
        index=["controller", "id"], columns="t_end_s", values="value", aggfunc="mean"
    )
    times = grid.columns.to_numpy(dtype=float)
    step = float(np.median(np.diff(times))) if times.size > 1 else 60.0
    edges = np.append(times - step, times[-1]) / 60.0
    finite = grid.to_numpy()[np.isfinite(grid.to_numpy())]
    vmax = float(finite.max()) if finite.size else 1.0
    tall = max(len(f) for f in freeways)
    fig, axes = new_figure(len(freeways), len(controllers), sharex=True, width=4.4,
                           height=0.55 * tall + 1.4, constrained=True)  # fmt: skip
    image = None
    for r, stations in enumerate(freeways):
        for c, controller in enumerate(controllers):
            ax = axes[r, c]
            rows = [grid.loc[(controller, s)].to_numpy() if (controller, s) in grid.index
                    else np.full(times.size, np.nan) for s in stations]  # fmt: skip
            image = ax.pcolormesh(edges, np.arange(len(stations) + 1), np.array(rows),
                                  cmap=cmap, vmin=0.0, vmax=vmax, shading="flat")  # fmt: skip
            ax.set_ylim(len(stations), 0)
            ax.set_yticks(np.arange(len(stations)) + 0.5)
            ax.set_yticklabels(stations if c == 0 else [], fontsize=8)
            ax.tick_params(labelsize=8)
            if r == 0:
                ax.set_title(str(controller), fontsize=10)
            if r == len(freeways) - 1:
                ax.set_xlabel("simulation time (min)", fontsize=8)
    if image is not None:
        fig.colorbar(image, ax=axes, label=label, shrink=0.9)
    seeds = over_seeds(data, band=False)
    # one line per clause: with a single controller column the title is wider than the figure
    fig.suptitle(f"{label}, station × time per freeway\n(downstream below; {seeds})", fontsize=10)
    return fig
