"""The coordination table: every controller against a reference, paired by seed, with 95 % CIs.

Reads ``rampnet compare`` results folders (``summary.csv`` and ``timeseries.parquet``), takes
the controllers run on the same seeds, and writes a markdown table and a CSV with, per
controller, mean ± sample std over seeds of:

* TTS (veh·h; vehicles in the network plus those waiting to be inserted), throughput (veh);
* mean and max ramp queue (on the ramp plus waiting to be inserted, veh), the max against the
  meter's storage (``queue_limit_veh``; "no storage given" where the scenario gives none), and
  the backlog at the end of the window (veh);
* the mean and p95 wait per vehicle at the meters (s), mean |occ − ô| (%), flow gain over no
  control (veh/h per station);

and the difference to the reference controller paired by seed, with the 95 % confidence interval
of the mean paired difference (Student t, scipy.stats) for TTS and throughput, in the figure's
unit and in %: the mean over seeds of the per-seed percentage difference 100 · (a − b) / b
(:func:`rampnet.results.tables.percent_differences`; not a ratio of the means), with the t
interval of that mean, as the report's verdict gives it::

    python benchmarks/coordination_table.py results/eval_glendale --reference alinea \
        --none none --out results/eval_glendale/coordination.md

A controller may be split over several folders (say seeds 1-5 in one, 6-10 in another), but a
(controller, seed) run in two folders is refused (exit code 2, naming the controller, the seed and
both folders): which of the two runs counts would otherwise be an accident of the argument order.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from rampnet.common.errors import ConfigError, RampnetError
from rampnet.results.frames import SUMMARY_COLUMNS, upgrade_columns
from rampnet.results.merge import check_unique_runs
from rampnet.results.tables import markdown_table, paired_ci, percent_differences, ramp_figures

__all__ = [
    "check_unique_runs",
    "coordination_table",
    "meter_series_from_runs",
    "name_meters",
    "paired_ci",
    "ramp_figures",
    "read_folders",
]


def _pm(values: pd.Series, digits: int = 1) -> str:
    if values.isna().all():
        return "–"  # not measured (a folder from before the figure existed)
    std = values.std() if len(values) > 1 else float("nan")
    return f"{values.mean():.{digits}f} ± {std:.{digits}f}"


#: The max queue / storage cell of a controller whose meters give no ``queue_limit_veh``.
NO_STORAGE = "no storage given"


def _storage(ratios: pd.Series) -> str:
    """Max queue over storage, mean ± std over seeds, or :data:`NO_STORAGE` when no meter of the
    scenario gives its storage (every ratio NaN)."""
    return NO_STORAGE if ratios.isna().all() else _pm(ratios, 2)


def _ci(diff: pd.Series, base: pd.Series, digits: int = 1) -> str:
    """The mean paired difference and its t interval, then the mean of the per-seed percentage
    differences ``100 · diff_s / base_s`` and its t interval."""
    mean, lo, hi = paired_ci(diff.to_numpy())
    pct = percent_differences((base + diff).to_numpy(), base.to_numpy())
    pm, plo, phi = paired_ci(pct)
    absolute = f"{mean:+.{digits}f} [{lo:+.{digits}f}, {hi:+.{digits}f}]"
    return f"{absolute} ({pm:+.2f} % [{plo:+.2f}, {phi:+.2f}])"


def coordination_table(
    summary: pd.DataFrame, ramps: pd.DataFrame, reference: str, none: str | None
) -> tuple[str, pd.DataFrame]:
    """The markdown table and its CSV frame.

    Raises
    ------
    ValueError
        The reference (or ``none``) is missing, or a controller lacks one of its seeds.
    """
    data = summary.merge(ramps, on=["controller", "seed"], how="left")
    names = list(dict.fromkeys(data["controller"]))
    for needed in (reference, none):
        if needed is not None and needed not in names:
            raise ValueError(f"controller {needed!r} is not among {names}")
    ref = data[data["controller"] == reference].set_index("seed")
    dark = data[data["controller"] == none].set_index("seed") if none else None
    header = [
        "controller", "seeds", "TTS (veh·h)", f"ΔTTS vs {reference} [95 % CI]",
        "throughput (veh)", f"Δthroughput vs {reference} [95 % CI]",
        "mean / max ramp queue (veh)", "max queue / storage", "final backlog (veh)",
        "wait mean / p95 (s)", "mean |occ − ô| (%)", "flow gain vs none (veh/h)",
    ]  # fmt: skip
    lines = []
    out_rows = []
    for name in names:
        runs = data[data["controller"] == name].set_index("seed")
        seeds = sorted(runs.index)
        if not set(seeds) <= set(ref.index) or (
            dark is not None and not set(seeds) <= set(dark.index)
        ):
            raise ValueError(f"{name!r} ran on seeds {seeds}, not all of them the reference's")
        d_tts = runs["tts_veh_h"] - ref.loc[seeds, "tts_veh_h"]
        d_thr = runs["throughput_veh"] - ref.loc[seeds, "throughput_veh"]
        gain = (
            runs["mean_flow_veh_h"] - dark.loc[seeds, "mean_flow_veh_h"]
            if dark is not None
            else None
        )
        same = name == reference
        lines.append(
            [
                name,
                len(seeds),
                _pm(runs["tts_veh_h"]),
                "—" if same else _ci(d_tts, ref.loc[seeds, "tts_veh_h"]),
                _pm(runs["throughput_veh"], 0),
                "—" if same else _ci(d_thr, ref.loc[seeds, "throughput_veh"], 0),
                f"{_pm(runs['mean_total_queue_veh'], 0)} / {_pm(runs['max_total_queue_veh'], 0)}",
                _storage(runs["max_queue_over_storage"]),
                _pm(runs["final_backlog_veh"], 0),
                f"{_pm(runs['ramp_wait_mean_s'])} / {_pm(runs['ramp_wait_p95_s'])}",
                _pm(runs["mean_occ_dev_pct"], 2),
                "—" if gain is None else _pm(gain, 0),
            ]
        )
        for seed in seeds:
            out_rows.append(
                {
                    "controller": name,
                    "seed": seed,
                    **runs.loc[seed].to_dict(),
                    "d_tts_vs_reference_veh_h": d_tts.loc[seed],
                    "d_throughput_vs_reference_veh": d_thr.loc[seed],
                    "flow_gain_vs_none_veh_h": None if gain is None else gain.loc[seed],
                }
            )
    return markdown_table(lines, header) + "\n", pd.DataFrame(out_rows)


def meter_series_from_runs(folder: Path) -> pd.DataFrame:
    """The meters' rows of a time series (``controller``, ``seed``, ``k``, ``element``, ``id``,
    ``queue_veh``, ``backlog_veh``) from a folder's ``runs/*.json``, for a kept folder without its
    ``timeseries.parquet``. Meters are named by their index (``"0"``, ``"1"`` …) and mapped to
    their ids by :func:`name_meters`.

    Raises
    ------
    ConfigError
        If the folder has no run files.
    """
    files = sorted((folder / "runs").glob("*.json"))
    if not files:
        raise ConfigError(f"{folder}: neither timeseries.parquet nor run files (runs/*.json)")
    rows = []
    for path in files:
        record = json.loads(path.read_text())
        for m in record["measurements"]:
            pairs = zip(m["queue_veh"], m["backlog_veh"], strict=True)
            for i, (queue, backlog) in enumerate(pairs):
                rows.append({"controller": record["controller"], "seed": int(record["seed"]),
                             "k": int(m["k"]), "element": "meter", "id": str(i),
                             "queue_veh": float(queue), "backlog_veh": float(backlog)})  # fmt: skip
    return pd.DataFrame(rows)


def name_meters(series: pd.DataFrame, meter_ids: Sequence[str]) -> pd.DataFrame:
    """Meters named by their index (:func:`meter_series_from_runs`) renamed to their ids."""
    names = {str(i): mid for i, mid in enumerate(meter_ids)}
    series = series.copy()
    meters = series["element"] == "meter"
    series.loc[meters, "id"] = series.loc[meters, "id"].map(lambda v: names.get(str(v), v))
    return series


def read_folders(folders: Sequence[Path]) -> tuple[pd.DataFrame, pd.DataFrame, str | None]:
    """The summaries and time series of ``folders`` concatenated, and the first folder's scenario
    file (``runs.json``, None without one).

    Raises
    ------
    ConfigError
        If a (controller, seed) run is in two folders (:func:`check_unique_runs`).
    """
    summaries = [
        (folder, upgrade_columns(pd.read_csv(folder / "summary.csv"), SUMMARY_COLUMNS))
        for folder in folders
    ]
    check_unique_runs(summaries)
    series = [
        pd.read_parquet(folder / "timeseries.parquet")
        if (folder / "timeseries.parquet").is_file()
        else meter_series_from_runs(folder)
        for folder in folders
    ]
    spec = None
    for folder in folders:
        if (folder / "runs.json").is_file():
            runs = json.loads((folder / "runs.json").read_text())
            recorded = Path(runs["scenario_file"])
            # a kept folder on another machine: the bundled scenario's name, rebuilt here
            spec = str(recorded) if recorded.is_file() else runs["scenario"]
            break
    return (
        pd.concat([frame for _, frame in summaries], ignore_index=True),
        pd.concat(series, ignore_index=True),
        spec,
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folders", type=Path, nargs="+", help="rampnet compare results folders")
    parser.add_argument("--reference", default="alinea", help="controller to pair against")
    parser.add_argument(
        "--none", default="none", help="no-control label for the flow gain ('' to skip)"
    )
    parser.add_argument(
        "--scenario", default=None, help="scenario (for storage; default: runs.json)"
    )
    parser.add_argument("--out", type=Path, help="markdown file to write (and .csv beside it)")
    args = parser.parse_args()
    from rampnet.networks import load_scenario

    try:
        summary, series, recorded = read_folders(args.folders)
        spec = args.scenario or recorded
        if spec is None:
            raise ConfigError("no folder has a runs.json naming its scenario: give --scenario")
        scenario = load_scenario(spec)
    except RampnetError as exc:
        parser.error(str(exc))  # exit code 2
    storage = {m.id: float(m.queue_limit_veh or np.nan) for m in scenario.meters}
    ramps = ramp_figures(name_meters(series, scenario.meter_ids), storage)
    try:
        text, frame = coordination_table(summary, ramps, args.reference, args.none or None)
    except ValueError as exc:
        parser.error(str(exc))
    print(text, end="")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        frame.to_csv(args.out.with_suffix(".csv"), index=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
