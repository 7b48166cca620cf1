"""The verdict at the top of a report: which controller is best on TTS and on throughput, by how
much, and whether the spread over seeds resolves it.

Differences are paired by seed over the seeds both controllers ran. The percentage is the mean
over those seeds of the per-seed paired percentage difference ``100 · (a_s − b_s) / b_s``
(:func:`rampnet.results.tables.percent_differences`, as the coordination table gives it), with
the Student t 95 % interval of that mean (:func:`rampnet.results.tables.paired_ci`). A
difference is resolved only when that interval excludes 0, which needs at least two seeds;
otherwise the verdict says it is not resolved and names no winner.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from rampnet.results.tables import BASELINE, paired_ci, percent_differences

__all__ = ["METHOD", "verdict"]

#: Summary column, its name in the text, its unit, whether higher is better, decimals.
_FIGURES = (
    ("tts_veh_h", "TTS", "veh·h", False, 1),
    ("throughput_veh", "throughput", "veh", True, 0),
)

#: How the verdict's figures are computed, for the report's text.
METHOD = (
    "Differences are paired by seed. A percentage is the mean over the common seeds of the "
    "per-seed difference 100 · (a − b) / b (not a ratio of the means), with the Student t 95 % "
    "interval of that mean; the coordination table (benchmarks/coordination_table.py) uses the "
    "same definition. A difference counts as resolved only when that interval excludes 0, which "
    "needs at least two seeds; otherwise no winner is named."
)


def _compare(summary: pd.DataFrame, best: str, other: str, column: str, digits: int,
             unit: str) -> tuple[bool, str]:  # fmt: skip
    """How ``best`` differs from ``other`` on ``column``, paired over their common seeds: whether
    the difference is resolved, and the text."""
    a = summary[summary["controller"] == best].set_index("seed")[column]
    b = summary[summary["controller"] == other].set_index("seed")[column]
    seeds = sorted(set(a.index) & set(b.index))
    if not seeds:
        return False, f"{best} and {other} ran on other seeds: no paired comparison"
    values, reference = a.loc[seeds].to_numpy(float), b.loc[seeds].to_numpy(float)
    diff = values - reference
    pct = percent_differences(values, reference)
    has_pct = bool(np.all(np.isfinite(pct)))
    text = f"{best} against {other}: {diff.mean():+.{digits}f} {unit}"
    if len(seeds) < 2:
        shown = f", {pct[0]:+.1f} %" if has_pct else ""
        return False, f"{text}{shown} on one seed (the spread over seeds is unknown)"
    _, low, high = paired_ci(diff)
    text += f" (95 % CI [{low:+.{digits}f}, {high:+.{digits}f}])"
    if has_pct:
        mean_pct, low, high = paired_ci(pct)
        text += f", {mean_pct:+.1f} % (95 % CI [{low:+.1f}, {high:+.1f}] %)"
    resolved = low > 0 or high < 0
    status = "resolved" if resolved else "the interval holds 0: not resolved"
    return resolved, f"{text}, paired over {len(seeds)} seeds, {status}"


def verdict(summary: pd.DataFrame) -> list[str]:
    """Sentences on the best controller on TTS and on throughput, if the seeds resolve one.

    Parameters
    ----------
    summary : DataFrame
        The frame of ``summary.csv`` (one row per controller and seed).

    Returns
    -------
    list of str
        One sentence per figure. The controller with the best mean over seeds is named the best
        only when its paired difference to the runner-up is resolved (:data:`METHOD`: the 95 %
        t interval of the mean per-seed percentage difference excludes 0, at least two seeds);
        otherwise the sentence says the difference is not resolved and names no winner. Each
        sentence gives the difference to the runner-up and to no control (when run): in the
        figure's unit and in % (mean of per-seed percentage differences), with their
        intervals. One sentence only when a single controller ran.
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
        resolved, first = _compare(summary, best, runner_up, column, digits, unit)
        parts = [first]
        if BASELINE in controllers and BASELINE not in (best, runner_up):
            parts.append(_compare(summary, best, BASELINE, column, digits, unit)[1])
        if resolved:
            lead = (f"Best on {name}: {best} ({ranked.iloc[0]:.{digits}f} {unit}, mean over "
                    f"seeds)")  # fmt: skip
        else:
            lead = (f"{name[0].upper()}{name[1:]}: no winner, the difference between {best} "
                    f"and {runner_up} is not resolved")  # fmt: skip
        sentences.append(f"{lead}; {'; '.join(parts)}.")
    return sentences
