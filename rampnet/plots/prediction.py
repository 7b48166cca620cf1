"""The closed-loop prediction errors of an MPC's model against persistence, per station."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from rampnet.plots.style import controller_colors, new_figure, plain_axis

__all__ = ["prediction_errors_plot"]


def prediction_errors_plot(errors: pd.DataFrame) -> Any:
    """Bars of the 1-step and the N-step RMSE per station: the model's (solid) and
    persistence's (hatched, lighter) for each controller and model version.

    Parameters
    ----------
    errors : DataFrame
        One row per (controller, model version, station): columns ``controller``,
        ``model_version``, ``station``, ``horizon`` and ``rmse_model_1step_pct``,
        ``rmse_persistence_1step_pct``, ``rmse_model_Nstep_pct``,
        ``rmse_persistence_Nstep_pct`` (%), as
        :func:`rampnet.results.diagnosis.prediction_errors` gives them.

    Returns
    -------
    matplotlib.figure.Figure
        Two panels, 1-step above N-step; stations along x in their order in ``errors``.
    """
    stations = list(dict.fromkeys(errors["station"]))
    series = list(dict.fromkeys(zip(errors["controller"], errors["model_version"], strict=True)))
    colors = controller_colors([f"{c} v{v}" for c, v in series])
    width = max(7.0, 0.22 * len(stations) * 2 * len(series) + 2.0)
    fig, axes = new_figure(2, 1, sharex=False, width=min(width, 18.0), height=3.0)
    bar = 0.8 / (2 * len(series))
    x = np.arange(len(stations))
    horizons = sorted({int(h) for h in errors["horizon"]})
    n_text = "/".join(map(str, horizons))
    for ax, steps, title in (
        (axes[0, 0], "1step", "1 step ahead"),
        (axes[1, 0], "Nstep", f"N = {n_text} steps ahead"),
    ):
        for s, (controller, version) in enumerate(series):
            rows = errors[
                (errors["controller"] == controller) & (errors["model_version"] == version)
            ]
            rows = rows.set_index("station").reindex(stations)
            color = colors[f"{controller} v{version}"]
            offset = (2 * s - len(series) + 0.5) * bar
            ax.bar(x + offset, rows[f"rmse_model_{steps}_pct"].to_numpy(dtype=float), bar,
                   color=color, label=f"{controller} v{version}: model")  # fmt: skip
            ax.bar(x + offset + bar, rows[f"rmse_persistence_{steps}_pct"].to_numpy(dtype=float),
                   bar, color=color, alpha=0.35, hatch="//", edgecolor=color,
                   label=f"{controller} v{version}: persistence")  # fmt: skip
        ax.set_xticks(x, stations, rotation=30 if len(stations) > 6 else 0, ha="right"
                      if len(stations) > 6 else "center", fontsize=8)  # fmt: skip
        ax.set_ylabel("RMSE (occupancy %)", fontsize=9)
        ax.set_title(title, fontsize=10)
        plain_axis(ax)
    axes[0, 0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle("prediction error of the model along the MPC's own run, against persistence",
                 fontsize=11)  # fmt: skip
    return fig
