"""Space-time views: distance (or station) × time heatmaps per freeway, one column per
controller, the analysis window's start marked."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from rampnet.plots.style import new_figure, over_seeds

__all__ = ["ANALYSIS_START", "space_time"]

#: Label of the vertical line at the analysis window's start (the end of the burn-in).
ANALYSIS_START = "analysis window starts (end of burn-in)"


def _row_edges(km: Sequence[float]) -> np.ndarray:
    """Cell edges (km) around stations at ``km`` (increasing): midway between neighbours, and
    as far past the first and last as half their gap to the next."""
    points = np.asarray(km, dtype=float)
    middle = (points[1:] + points[:-1]) / 2.0
    return np.concatenate(([points[0] - (middle[0] - points[0])], middle,
                           [points[-1] + (points[-1] - middle[-1])]))  # fmt: skip


def _analysis_start_min(data: pd.DataFrame, step_s: float) -> float | None:
    """Simulation time (min) at which the analysis window (k >= 0) starts, if the series says."""
    if "k" not in data.columns or not (data["k"] == 0).any():
        return None
    return float((data.loc[data["k"] == 0, "t_end_s"].min() - step_s) / 60.0)


def space_time(ts: pd.DataFrame, freeways: Sequence[Sequence[str]], y: str, label: str,
               cmap: str, *, km: Mapping[str, float] | None = None,
               scale: float = 1.0) -> Any:  # fmt: skip
    """Heatmaps of ``y`` (mean over seeds) with time across and each freeway's stations down in
    driving order (upstream at the top); rows are freeways, columns controllers, one colour
    scale for all. A dashed vertical line marks the analysis window's start (the end of the
    burn-in).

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
        Colour bar label (in the unit after ``scale``).
    cmap : str
        Matplotlib colour map.
    km : mapping of str to float, optional
        Station id -> distance along its freeway (km; :func:`rampnet.plots.freeways.
        station_distances_km`). A freeway of two or more stations that all have one, in
        increasing order, is drawn to scale against distance (km), its station names on the
        right; otherwise its stations are drawn in driving order, not to scale, and the axis
        says so.
    scale : float
        Factor applied to ``y`` (3.6 shows a speed in m/s as km/h).
    """
    data = ts[ts["element"] == "station"]
    if not freeways:
        freeways = [list(dict.fromkeys(data["id"]))]
    controllers = list(dict.fromkeys(data["controller"]))
    grid = data.assign(value=data[y].where(data[y] >= 0) * scale).pivot_table(
        index=["controller", "id"], columns="t_end_s", values="value", aggfunc="mean"
    )
    times = grid.columns.to_numpy(dtype=float)
    step = float(np.median(np.diff(times))) if times.size > 1 else 60.0
    edges = np.append(times - step, times[-1]) / 60.0
    start = _analysis_start_min(data, step)
    finite = grid.to_numpy()[np.isfinite(grid.to_numpy())]
    vmax = float(finite.max()) if finite.size else 1.0
    tall = max(len(f) for f in freeways)
    fig, axes = new_figure(len(freeways), len(controllers), sharex=True, width=4.4,
                           height=0.55 * tall + 1.6, constrained=True)  # fmt: skip
    image = None
    to_scale = False
    for r, stations in enumerate(freeways):
        places = [km.get(s) if km else None for s in stations]
        scaled = (len(stations) >= 2 and all(p is not None for p in places)
                  and bool(np.all(np.diff(np.asarray(places, dtype=float)) > 0)))  # fmt: skip
        to_scale |= scaled
        rows_at = (_row_edges([float(p) for p in places if p is not None]) if scaled
                   else np.arange(len(stations) + 1, dtype=float))  # fmt: skip
        centres = (np.asarray(places, dtype=float) if scaled
                   else np.arange(len(stations)) + 0.5)  # fmt: skip
        for c, controller in enumerate(controllers):
            ax = axes[r, c]
            rows = [grid.loc[(controller, s)].to_numpy() if (controller, s) in grid.index
                    else np.full(times.size, np.nan) for s in stations]  # fmt: skip
            image = ax.pcolormesh(edges, rows_at, np.array(rows), cmap=cmap, vmin=0.0,
                                  vmax=vmax, shading="flat")  # fmt: skip
            ax.set_ylim(rows_at[-1], rows_at[0])
            if start is not None:
                ax.axvline(start, color="k", ls="--", lw=1.0, label=ANALYSIS_START)
            ax.set_yticks(centres)
            if scaled:
                ax.set_yticklabels([f"{p:.1f}" for p in centres] if c == 0 else [], fontsize=8)
                if c == 0:
                    ax.set_ylabel("distance (km)", fontsize=8)
                if c == len(controllers) - 1:
                    right = ax.secondary_yaxis("right")
                    right.set_yticks(centres)
                    right.set_yticklabels(list(stations), fontsize=7)
            else:
                ax.set_yticklabels(list(stations) if c == 0 else [], fontsize=8)
                if c == 0:
                    ax.set_ylabel("station (driving order,\nnot to scale)", fontsize=8)
            ax.tick_params(labelsize=8)
            if r == 0:
                ax.set_title(str(controller), fontsize=10)
            if r == len(freeways) - 1:
                ax.set_xlabel("simulation time (min)", fontsize=8)
    if image is not None:
        fig.colorbar(image, ax=axes, label=label, shrink=0.9)
    seeds = over_seeds(data, band=False)
    axis = "distance" if to_scale else "station"
    marked = "; dashed: the analysis window starts" if start is not None else ""
    # one line per clause: with a single controller column the title is wider than the figure
    fig.suptitle(f"{label}, {axis} × time per freeway\n(downstream below{marked};\n{seeds})",
                 fontsize=10)  # fmt: skip
    return fig
