"""The study's three tables as markdown, mean ± std over seeds, plus TTS and throughput."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
import pandas as pd
from tabulate import tabulate

__all__ = [
    "BASELINE",
    "comparison_tables",
    "flow_gains",
    "markdown_table",
    "mean_std",
    "mean_std_table",
    "paired_ci",
    "percent_differences",
    "ramp_figures",
    "totals_table",
]

BASELINE = "none"


def paired_ci(diff: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """Mean of paired differences and its two-sided confidence interval (Student t).

    Parameters
    ----------
    diff : ndarray, shape (k,)
        Per-seed differences, k >= 2.
    level : float
        Confidence level.

    Returns
    -------
    (mean, low, high)

    Raises
    ------
    ValueError
        Fewer than two differences.
    """
    from scipy import stats

    diff = np.asarray(diff, dtype=float)
    if diff.size < 2:
        raise ValueError("a confidence interval needs at least two seeds")
    mean = float(diff.mean())
    half = float(stats.t.ppf(0.5 + level / 2, diff.size - 1) * stats.sem(diff))
    return mean, mean - half, mean + half


def percent_differences(values: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Per-seed paired percentage differences ``100 · (a_s − b_s) / b_s``.

    The percentage the report's verdict and the coordination table give is the mean of these
    over the seeds both controllers ran, with the Student t interval of that mean
    (:func:`paired_ci` of this array): a mean of per-seed ratios, not a ratio of means.

    Parameters
    ----------
    values : ndarray, shape (k,)
        The controller's figure per seed (in its unit, e.g. veh·h).
    reference : ndarray, shape (k,)
        The reference controller's figure on the same seeds, in the same order and unit.

    Returns
    -------
    ndarray, shape (k,)
        Percentages (%); NaN for a seed whose reference figure is 0 or not finite.

    Raises
    ------
    ValueError
        If the two arrays differ in length.
    """
    a = np.asarray(values, dtype=float)
    b = np.asarray(reference, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"{a.size} values against {b.size} reference values: pair them by seed")
    with np.errstate(divide="ignore", invalid="ignore"):
        pct = 100.0 * (a - b) / b
    pct[~np.isfinite(b) | (b == 0)] = np.nan
    return pct


def mean_std(values: pd.Series | np.ndarray, digits: int = 2) -> str:
    """``"mean ± std"`` over seeds (sample std; just the mean for a single seed)."""
    arr = np.asarray(values, dtype=float)
    arr = arr[~np.isnan(arr)]
    if arr.size == 0:
        return "–"
    if arr.size == 1:
        return f"{arr[0]:.{digits}f}"
    return f"{arr.mean():.{digits}f} ± {arr.std(ddof=1):.{digits}f}"


def mean_std_table(
    frame: pd.DataFrame,
    row: str,
    value: str,
    controllers: Sequence[str],
    digits: int,
    average_label: str = "Average",
) -> pd.DataFrame:
    """One of the study's tables as ``"mean ± std"`` strings over seeds.

    Parameters
    ----------
    frame : DataFrame
        Long table with columns ``controller``, ``seed``, ``row`` and ``value`` (e.g. the frame
        of ``stations.csv``).
    row : str
        Column whose items become the table's rows, in first-seen order (e.g. ``"station"``).
    value : str
        Column averaged over seeds (e.g. ``"occ_dev_pct"``, in its own unit).
    controllers : sequence of str
        The table's columns, in order.
    digits : int
        Decimals of the cells.
    average_label : str
        Label of the last row: the average over rows, taken per seed first so that its spread
        is the spread over seeds.

    Returns
    -------
    DataFrame
        Index ``row`` (the items as strings, then ``average_label``), one column per controller.
    """
    order = list(dict.fromkeys(frame[row]))
    rows = [
        [
            mean_std(frame[(frame[row] == item) & (frame["controller"] == c)][value], digits)
            for c in controllers
        ]
        for item in order
    ]
    per_seed = frame.groupby(["controller", "seed"])[value].mean().reset_index()
    rows.append([mean_std(per_seed[per_seed["controller"] == c][value], digits)
                 for c in controllers])  # fmt: skip
    index = pd.Index([*(str(item) for item in order), average_label], name=row)
    return pd.DataFrame(rows, index=index, columns=list(controllers))


def ramp_figures(timeseries: pd.DataFrame, storage: dict[str, float]) -> pd.DataFrame:
    """Per (controller, seed): mean and max ramp queue incl. backlog, max / storage, final
    backlog, over the analysis window (k >= 0).

    Parameters
    ----------
    timeseries : DataFrame
        The frame of ``timeseries.parquet``.
    storage : dict of str to float
        Meter id -> its storage (veh).

    Returns
    -------
    DataFrame
        Columns ``controller``, ``seed``, ``mean_total_queue_veh`` and ``max_total_queue_veh``
        (on the ramp plus waiting to enter, over meters and steps), ``max_queue_over_storage``
        and ``final_backlog_veh`` (waiting to enter at the last step, summed over the meters).
    """
    meters = timeseries[(timeseries["element"] == "meter") & (timeseries["k"] >= 0)].copy()
    meters["total_queue_veh"] = meters["queue_veh"] + meters["backlog_veh"]
    meters["storage_veh"] = meters["id"].map(storage)
    last_k = meters.groupby(["controller", "seed"])["k"].transform("max")
    rows = []
    for (controller, seed), runs in meters.groupby(["controller", "seed"], sort=False):
        final = runs[runs["k"] == last_k.loc[runs.index]]
        rows.append(
            {
                "controller": controller,
                "seed": seed,
                "mean_total_queue_veh": runs["total_queue_veh"].mean(),
                "max_total_queue_veh": runs["total_queue_veh"].max(),
                "max_queue_over_storage": (runs["total_queue_veh"] / runs["storage_veh"]).max(),
                "final_backlog_veh": final["backlog_veh"].sum(),
            }
        )
    return pd.DataFrame(rows)


def flow_gains(stations: pd.DataFrame) -> pd.DataFrame:
    """Each run's flow gain over the :data:`BASELINE` run of the same seed, per station.

    Parameters
    ----------
    stations : DataFrame
        The frame of ``stations.csv``.

    Returns
    -------
    DataFrame
        The rows of ``stations`` that have a baseline run of their seed (the baseline's own rows
        included, with gain 0), plus ``flow_veh_h_base`` and ``flow_gain_veh_h`` (veh/h).
    """
    base = stations[stations["controller"] == BASELINE][["seed", "station", "flow_veh_h"]]
    gains = stations.merge(base, on=["seed", "station"], suffixes=("", "_base"))
    gains["flow_gain_veh_h"] = gains["flow_veh_h"] - gains["flow_veh_h_base"]
    return gains


def totals_table(summary: pd.DataFrame, controllers: Sequence[str]) -> pd.DataFrame:
    """Network totals over the analysis window as ``"mean ± std"`` strings over seeds.

    Parameters
    ----------
    summary : DataFrame
        The frame of ``summary.csv``.
    controllers : sequence of str
        The table's rows, in order.

    Returns
    -------
    DataFrame
        Index ``controller``; columns TTS (veh·h), throughput (veh), the mean and p95 wait per
        vehicle at the meters (s), the share over the wait limit (%), the max ramp queue with
        and without the vehicles waiting to enter (veh), SUMO's teleports in the window and
        the insertion backlog at its end (veh waiting to enter the network).
    """
    columns = {
        "TTS (veh·h)": ("tts_veh_h", 1),
        "throughput (veh)": ("throughput_veh", 0),
        "mean wait (s)": ("ramp_wait_mean_s", 1),
        "p95 wait (s)": ("ramp_wait_p95_s", 1),
        "over wait limit (%)": ("ramp_wait_over_limit_pct", 2),
        "max ramp queue (veh)": ("max_ramp_queue_veh", 0),
        "incl. waiting to enter (veh)": ("max_ramp_queue_incl_backlog_veh", 0),
        "teleports": ("teleports", 0),
        "insertion backlog at end (veh)": ("backlog_end_veh", 0),
    }
    rows = []
    for c in controllers:
        runs = summary[summary["controller"] == c]
        rows.append([mean_std(runs[name], digits) for name, digits in columns.values()])
    return pd.DataFrame(rows, index=pd.Index(list(controllers), name="controller"),
                        columns=list(columns))  # fmt: skip


def markdown_table(rows: Iterable[Sequence[object]], headers: Sequence[object]) -> str:
    """A GitHub-flavoured markdown table, each cell shown as ``str(cell)``.

    Parameters
    ----------
    rows : iterable of sequences
        The body's rows, one cell per header.
    headers : sequence
        The header row.

    Returns
    -------
    str
        The table, without a trailing newline.

    Notes
    -----
    tabulate lays the table out; numbers are not parsed (cells stay as given, e.g. ``"1.50"``,
    and all are left-aligned). Kept by hand: a ``|`` in a cell is escaped and a newline becomes
    a space, which tabulate's ``github`` format does not do and which would break the table.
    """
    return tabulate(
        [[_cell(c) for c in row] for row in rows],
        [_cell(h) for h in headers],
        tablefmt="github",
        disable_numparse=True,
    )


def _cell(value: object) -> str:
    return str(value).replace("|", "\\|").replace("\n", " ")


def _markdown(table: pd.DataFrame, bold_last: bool) -> str:
    rows = [[f"**{label}**" if bold_last and i == len(table) - 1 else label, *cells]
            for i, (label, cells) in enumerate(table.iterrows())]  # fmt: skip
    return markdown_table(rows, [table.index.name, *table.columns])


def comparison_tables(
    summary: pd.DataFrame, stations: pd.DataFrame, meters: pd.DataFrame, title: str
) -> str:
    """Markdown with the study's tables for a ``rampnet compare`` results folder.

    Parameters
    ----------
    summary, stations, meters : DataFrame
        The frames of ``summary.csv``, ``stations.csv`` and ``meters.csv``.
    title : str
        Heading (e.g. the scenario's name and seeds).

    Returns
    -------
    str
    """
    controllers = list(dict.fromkeys(summary["controller"]))
    seeds = sorted(set(summary["seed"]))
    parts = [
        f"# {title}",
        "",
        f"Seeds: {', '.join(str(s) for s in seeds)}. Cells are mean ± std over seeds (sample std).",
        "",
        "## Average deviation from the desired occupancy |occ − ô| per station (%)",
        "",
        _markdown(mean_std_table(stations, "station", "occ_dev_pct", controllers, 2), True),
        "",
    ]
    if BASELINE in controllers:
        others = [c for c in controllers if c != BASELINE]
        gains = flow_gains(stations)
        parts += [
            "## Average flow gain over no control per station (veh/h)",
            "",
            "Gain of each seed over the no-control run of the same seed.",
            "",
            _markdown(mean_std_table(gains, "station", "flow_gain_veh_h", others, 0), True)
            if others
            else "(no other controller)",
            "",
        ]
    else:
        parts += [
            "## Average flow gain over no control per station (veh/h)",
            "",
            f"(not computed: controller {BASELINE!r} was not run)",
            "",
        ]
    parts += [
        "## Average green share per meter (%)",
        "",
        _markdown(mean_std_table(meters, "meter", "green_share_pct", controllers, 1), True),
        "",
        "## Network totals over the analysis window",
        "",
        _markdown(totals_table(summary, controllers), False),
    ]
    return "\n".join(parts) + "\n"
