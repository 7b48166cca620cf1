"""Per-station and per-meter quantities over time: occupancy, flow, rates, queues and backlog."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from rampnet.plots.context import PlotContext
from rampnet.plots.style import (
    controller_colors,
    fitted_title,
    grid,
    new_figure,
    over_seeds,
    plain_axis,
    seed_band,
)

__all__ = ["SOURCE_MARKERS", "meter_queues", "meter_rates", "station_series"]

#: Marker of each rate source on the rate plot (``dark``: the burn-in, not marked).
SOURCE_MARKERS = {
    "mpc": ("o", "MPC plan"),
    "local": (".", "local law"),
    "hold": ("x", "hold (agent missed its deadline)"),
    "hero": ("d", "HERO (no role)"),
    "hero-master": ("^", "HERO master"),
    "hero-slave": ("v", "HERO slave"),
    "metaline": ("s", "METALINE"),
    "policy": ("D", "policy"),
}


def _ids(data: pd.DataFrame) -> list[str]:
    return list(dict.fromkeys(data["id"]))


def _finish(fig: Any, axes: np.ndarray, n: int, title: str) -> Any:
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    for ax in axes.flat[:n]:
        ax.set_xlabel("simulation time (min)", fontsize=8)
    fitted_title(fig, title)
    return fig


def station_series(ts: pd.DataFrame, y: str, ylabel: str,
                   fallback_target_pct: float | None = None) -> Any:  # fmt: skip
    """One panel per station: ``y`` over time per controller; for occupancy the targets tracked.

    Parameters
    ----------
    ts : DataFrame
        The comparison's time series (``timeseries.parquet``).
    y : str
        ``occupancy_pct`` or ``flow_veh_h``; the occupancy plot gets a dashed target line per
        distinct ``target_pct`` (``fallback_target_pct`` for a time series without it).
    ylabel : str
    """
    data = ts[ts["element"] == "station"]
    ids = _ids(data)
    controllers = list(dict.fromkeys(data["controller"]))
    colors = controller_colors(controllers)
    rows, cols = grid(len(ids))
    fig, axes = new_figure(rows, cols)
    for ax, ident in zip(axes.flat, ids, strict=False):
        sub = data[data["id"] == ident]
        for controller, g in sub.groupby("controller", sort=False):
            seed_band(ax, g, y, colors[controller], str(controller))
        if y == "occupancy_pct":
            _targets(ax, sub, colors, fallback_target_pct)
        ax.set_title(str(ident), fontsize=10)
        ax.set_ylabel(ylabel, fontsize=9)
        ax.set_ylim(bottom=0)
        plain_axis(ax)
    axes.flat[0].legend(fontsize=7, loc="best")
    return _finish(fig, axes, len(ids), f"{ylabel} per station ({over_seeds(data)})")


def _targets(ax: Any, sub: pd.DataFrame, colors: dict[str, Any], fallback: float | None) -> None:
    """Dashed target lines: one black line when every controller tracked the same target."""
    if "target_pct" in sub and sub["target_pct"].notna().any():
        per = sub.dropna(subset=["target_pct"]).groupby("controller", sort=False)["target_pct"]
        levels = {c: float(v.iloc[0]) for c, v in per}
    elif fallback is not None:
        levels = {"": float(fallback)}
    else:
        return
    if len(set(levels.values())) == 1:
        ax.axhline(next(iter(levels.values())), color="k", ls="--", lw=0.9, label="target ô")
        return
    for controller, level in levels.items():
        ax.axhline(level, color=colors[controller], ls="--", lw=0.9,
                   label=f"target of {controller}")  # fmt: skip


def meter_rates(ts: pd.DataFrame, context: PlotContext) -> Any:
    """One panel per meter: the rate over time per controller, r_min / r_max, each step's source.

    The marker of a step is the source most seeds had there (:data:`SOURCE_MARKERS`); the burn-in
    (``dark``) is left unmarked. The y axis spans the rate bounds, without an offset.
    """
    data = ts[ts["element"] == "meter"]
    ids = _ids(data)
    controllers = list(dict.fromkeys(data["controller"]))
    colors = controller_colors(controllers)
    rows, cols = grid(len(ids))
    fig, axes = new_figure(rows, cols)
    used: set[str] = set()
    for ax, ident in zip(axes.flat, ids, strict=False):
        sub = data[data["id"] == ident]
        for controller, g in sub.groupby("controller", sort=False):
            seed_band(ax, g, "rate_veh_h", colors[controller], str(controller), lw=1.0)
            if "source" not in g:
                continue
            mean = g.groupby("t_end_s")["rate_veh_h"].mean()
            source = g.groupby("t_end_s")["source"].agg(lambda s: s.mode().iloc[0])
            for name, (marker, _) in SOURCE_MARKERS.items():
                at = source.index[source == name]
                if len(at):
                    used.add(name)
                    ax.plot(at / 60.0, mean.loc[at], ls="none", marker=marker, ms=4,
                            color=colors[controller], mfc="none")  # fmt: skip
        low, high = context.r_min_veh_h, context.r_max_veh_h
        if low is not None and high is not None:
            for level in (low, high):
                ax.axhline(level, color="0.4", ls=":", lw=0.9)
            span = high - low
            ax.set_ylim(low - 0.05 * span, high + 0.05 * span)
        ax.set_title(str(ident), fontsize=10)
        ax.set_ylabel("metering rate (veh/h)", fontsize=9)
        plain_axis(ax)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    from matplotlib.lines import Line2D

    if context.r_min_veh_h is not None:
        handles.append(Line2D([], [], color="0.4", ls=":", lw=0.9))
        labels.append(f"r_min / r_max ({context.r_min_veh_h:g} / {context.r_max_veh_h:g})")
    for name in (n for n in SOURCE_MARKERS if n in used):
        marker, text = SOURCE_MARKERS[name]
        handles.append(Line2D([], [], ls="none", marker=marker, color="k", mfc="none"))
        labels.append(f"step from: {text}")
    axes.flat[0].legend(handles, labels, fontsize=7, loc="best")
    return _finish(fig, axes, len(ids), f"metering rate per meter ({over_seeds(data)})")


def meter_queues(ts: pd.DataFrame, context: PlotContext) -> Any:
    """Per meter, a row of two panels: the vehicles on the ramp with its storage (and the queue
    limit where a controller used one: a ``+q`` label or a network law), and the insertion
    backlog (vehicles waiting to enter the network at the ramp's entry)."""
    data = ts[ts["element"] == "meter"]
    ids = _ids(data)
    controllers = list(dict.fromkeys(data["controller"]))
    colors = controller_colors(controllers)
    limited = any(c.endswith("+q") or c.split(":")[0] in ("hero", "metaline") for c in controllers)
    fig, axes = new_figure(len(ids), 2, height=2.8)
    for row, ident in zip(axes, ids, strict=True):
        sub = data[data["id"] == ident]
        for controller, g in sub.groupby("controller", sort=False):
            seed_band(row[0], g, "queue_veh", colors[controller], str(controller))
            seed_band(row[1], g, "backlog_veh", colors[controller], str(controller))
        if ident in context.storage_veh:
            storage = context.storage_veh[ident]
            row[0].axhline(
                storage, color="k", ls="--", lw=0.9, label=f"storage ({storage:.0f} veh)"
            )
        if limited and ident in context.queue_limit_veh:
            limit = context.queue_limit_veh[ident]
            row[0].axhline(limit, color="tab:red", ls=":", lw=1.0,
                           label=f"queue limit ({limit:.0f} veh)")  # fmt: skip
        row[0].set_title(f"{ident}: vehicles on the ramp", fontsize=10)
        row[1].set_title(f"{ident}: insertion backlog (waiting to enter)", fontsize=10)
        for ax in row:
            ax.set_ylabel("vehicles", fontsize=9)
            ax.set_ylim(bottom=0)
            plain_axis(ax)
        row[0].legend(fontsize=7, loc="best")
    return _finish(fig, axes, 2 * len(ids), f"ramp queue and backlog per meter "
                   f"({over_seeds(data)})")  # fmt: skip
