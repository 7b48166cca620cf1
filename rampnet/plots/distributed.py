"""Figures of a distributed run (``rampnet launch``): message latency and the coordinator's
solves."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from rampnet.plots.style import new_figure, plain_axis

__all__ = ["latency_histogram", "solve_log_plot"]


def latency_histogram(latency_s: np.ndarray) -> Any:
    """Histogram of the bridge's publish → applied-rate latency over every meter and step (ms),
    with its 50th and 99th percentiles.

    Parameters
    ----------
    latency_s : ndarray, shape (k,)
        The answered steps' latencies (s), misses left out.
    """
    ms = 1e3 * np.asarray(latency_s, dtype=float)
    fig, axes = new_figure(1, 1, width=7.0, height=3.4)
    ax = axes[0, 0]
    ax.hist(ms, bins=min(60, max(10, ms.size // 4)), color="tab:blue", alpha=0.8)
    for q, style in ((50, "--"), (99, ":")):
        value = float(np.percentile(ms, q))
        ax.axvline(value, color="k", ls=style, lw=1.0, label=f"p{q} {value:.1f} ms")
    ax.set_xlabel("measurement published → applied rate received at the bridge (ms)", fontsize=8)
    ax.set_ylabel("meter-steps", fontsize=9)
    plain_axis(ax)
    ax.legend(fontsize=8)
    fig.suptitle(f"latency of the {ms.size} answered meter-steps", fontsize=11)
    return fig


def solve_log_plot(log: pd.DataFrame) -> Any:
    """The coordinator's solve time per step (ms), one marker colour per solver status.

    Parameters
    ----------
    log : DataFrame
        ``coordinator/solve_log.csv``: columns ``k``, ``status``, ``solve_time_s``, ``phase``.
    """
    fig, axes = new_figure(1, 1, width=7.0, height=3.4)
    ax = axes[0, 0]
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    for i, (status, g) in enumerate(log.groupby(log["status"].fillna("none"), sort=False)):
        ax.plot(g["k"], 1e3 * g["solve_time_s"].astype(float), ls="none", marker="o", ms=4,
                color=cmap(i % 10), label=f"{status} ({len(g)} steps)")  # fmt: skip
    phases = list(dict.fromkeys(log["phase"].fillna("")))
    ax.set_xlabel("control step k", fontsize=8)
    ax.set_ylabel("solve time (ms)", fontsize=9)
    ax.set_ylim(bottom=0)
    plain_axis(ax)
    ax.legend(fontsize=8, title="solver status", title_fontsize=8)
    fig.suptitle(f"coordinator solves per step (phases: {', '.join(phases)})", fontsize=11)
    return fig
