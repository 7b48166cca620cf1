"""What every plot shares: a headless figure, readable panels, the spread over seeds, saving."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

__all__ = [
    "controller_colors",
    "grid",
    "new_figure",
    "over_seeds",
    "plain_axis",
    "save",
    "seed_band",
    "seeds",
]

#: Size of one panel (inches) and the resolution (dots per inch) of every PNG.
PANEL_W, PANEL_H, DPI = 5.2, 3.2, 100


def grid(n: int, max_cols: int = 3) -> tuple[int, int]:
    """Rows and columns of a grid of ``n`` panels, at most ``max_cols`` wide."""
    cols = max(1, min(max_cols, n))
    return max(1, math.ceil(n / cols)), cols


def new_figure(
    rows: int,
    cols: int,
    *,
    sharex: bool = True,
    width: float = PANEL_W,
    height: float = PANEL_H,
    constrained: bool = False,
) -> tuple[Any, np.ndarray]:
    """A figure of ``rows`` × ``cols`` panels of ``width`` × ``height`` inches on the headless
    Agg backend; axes always 2-D. ``constrained``: matplotlib's constrained layout (for a colour
    bar beside several panels) instead of a tight layout on saving."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    layout = "constrained" if constrained else None
    fig, axes = plt.subplots(rows, cols, figsize=(width * cols, height * rows), squeeze=False,
                             sharex=sharex, layout=layout)  # fmt: skip
    return fig, axes


def fitted_title(fig: Any, title: str, fontsize: float = 11) -> None:
    """The figure's title, wrapped at spaces so that it fits the figure's width (a one-panel
    figure is narrower than a title that names the seeds)."""
    import textwrap

    # the average glyph of DejaVu Sans at ``fontsize`` points is about 0.55 of it wide
    per_line = max(20, int(fig.get_figwidth() * 72 / (0.55 * fontsize)) - 4)
    fig.suptitle(textwrap.fill(title, per_line, break_long_words=False), fontsize=fontsize)


def plain_axis(ax: Any) -> None:
    """No offset or scientific notation on the y axis (a constant 1800 reads as 1800)."""
    ax.ticklabel_format(axis="y", style="plain", useOffset=False)
    ax.tick_params(labelsize=8)
    ax.grid(True, lw=0.3, alpha=0.5)


def save(fig: Any, path: Path) -> Path:
    """Lay out (tightly, unless the figure has a layout engine), write ``path`` (PNG), close."""
    import matplotlib.pyplot as plt

    if fig.get_layout_engine() is None:
        fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def controller_colors(controllers: list[str]) -> dict[str, Any]:
    """One colour of matplotlib's ``tab10`` cycle per controller, in the given order."""
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    return {c: cmap(i % 10) for i, c in enumerate(controllers)}


def seeds(ts: pd.DataFrame) -> list[int]:
    """The seeds of a time series, sorted."""
    return sorted(set(ts["seed"]))


def seed_band(ax: Any, data: pd.DataFrame, y: str, color: Any, label: str,
              **line: Any) -> None:  # fmt: skip
    """Plot the mean of ``y`` over seeds against time (min) and, for several seeds, a band from
    the lowest to the highest seed.

    ``data`` holds one controller's rows of one element: columns ``seed``, ``t_end_s``, ``y``.
    """
    by_time = data.groupby("t_end_s")[y]
    mean = by_time.mean()
    minutes = mean.index.to_numpy() / 60.0
    ax.plot(minutes, mean.to_numpy(), color=color, label=label, lw=line.pop("lw", 1.3), **line)
    if data["seed"].nunique() > 1:
        ax.fill_between(minutes, by_time.min().to_numpy(), by_time.max().to_numpy(),
                        color=color, alpha=0.18, lw=0)  # fmt: skip


def over_seeds(ts: pd.DataFrame, band: bool = True) -> str:
    """How a plot summarises the seeds: ``"mean over 2 seeds, band: lowest to highest seed"``
    (without the band's part if not ``band``), or ``"seed 1"`` for one seed."""
    found = seeds(ts)
    if len(found) == 1:
        return f"seed {found[0]}"
    return f"mean over {len(found)} seeds" + (", band: lowest to highest seed" if band else "")
