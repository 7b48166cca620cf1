"""The verdict at the top of a report: which controller is best on TTS and on throughput, by how
much, and whether the spread over seeds makes it clear (a paired t interval over the seeds both
controllers ran, as :mod:`rampnet.results.tables` computes it)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from rampnet.results.tables import BASELINE, paired_ci

__all__ = ["verdict"]

#: Summary column, its name in the text, its unit, whether higher is better, decimals.
_FIGURES = (
    ("tts_veh_h", "TTS", "veh·h", False, 1),
    ("throughput_veh", "throughput", "veh", True, 0),
)


def _compare(summary: pd.DataFrame, best: str, other: str, column: str, digits: int,
             unit: str) -> str:  # fmt: skip
    """How ``best`` differs from ``other`` on ``column``, paired over their common seeds."""
    a = summary[summary["controller"] == best].set_index("seed")[column]
    b = summary[summary["controller"] == other].set_index("seed")[column]
    seeds = sorted(set(a.index) & set(b.index))
    if not seeds:
        return f"{other} ran on other seeds: no paired comparison"
    diff = (a.loc[seeds] - b.loc[seeds]).to_numpy(dtype=float)
    base = float(b.loc[seeds].mean())
    pct = f" ({100.0 * diff.mean() / base:+.1f} %)" if base else ""
    text = f"{diff.mean():+.{digits}f} {unit}{pct} against {other}"
    if len(seeds) < 2:
        return f"{text}, on one seed: the spread over seeds is unknown"
    mean, low, high = paired_ci(diff)
    clear = low > 0 or high < 0
    verdict = "clear" if clear else "not clear: the interval holds 0"
    return (f"{text}, paired over {len(seeds)} seeds: 95 % CI [{low:+.{digits}f}, "
            f"{high:+.{digits}f}] {unit}, {verdict}")  # fmt: skip


def verdict(summary: pd.DataFrame) -> list[str]:
    """Sentences on the best controller on TTS and on throughput.

    Parameters
    ----------
    summary : DataFrame
        The frame of ``summary.csv`` (one row per controller and seed).

    Returns
    -------
    list of str
        One sentence per figure: the best controller on the mean over seeds, its difference to
        the runner-up and to no control (when run), each with the 95 % confidence interval of
        the mean paired difference over seeds and whether it excludes 0. One sentence only when
        a single controller ran.
    """
    controllers = list(dict.fromkeys(summary["controller"]))
    if len(controllers) < 2:
        return [f"Only {controllers[0]} ran: nothing to compare it with."]
    sentences = []
    for column, name, unit, higher, digits in _FIGURES:
        means = summary.groupby("controller", sort=False)[column].mean()
        ranked = means.sort_values(ascending=not higher, kind="stable")
        if not np.isfinite(ranked.iloc[0]):
            sentences.append(f"{name}: not recorded.")
            continue
        best, runner_up = str(ranked.index[0]), str(ranked.index[1])
        parts = [_compare(summary, best, runner_up, column, digits, unit)]
        if BASELINE in controllers and BASELINE not in (best, runner_up):
            parts.append(_compare(summary, best, BASELINE, column, digits, unit))
        sentences.append(f"Best on {name}: {best} ({ranked.iloc[0]:.{digits}f} {unit}, mean "
                         f"over seeds), {'; '.join(parts)}.")  # fmt: skip
    return sentences
