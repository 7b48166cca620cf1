"""TTS and throughput of every controller against a baseline, paired by seed, from results folders.

Seeds are shared between controllers (same SUMO seed, same demand draws), so the spread of the
per-seed difference to the baseline is much smaller than the spread of TTS itself::

    python benchmarks/paired_tts.py results/marl_corridor3_eval results/corr3_fixed \
        --baseline none --out results/paired.md

Prints, and writes to ``--out`` if given, a markdown table: TTS (veh·h), ΔTTS against the
baseline on the same seed (veh·h and %), throughput (veh), mean wait per vehicle at the meters
(s) and green share (%), as mean ± sample std over seeds. A controller in several folders is
taken from the first.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd
from tabulate import tabulate

from rampnet.results.frames import SUMMARY_COLUMNS, upgrade_columns


def _pm(values: pd.Series, digits: int = 1, signed: bool = False) -> str:
    sign = "+" if signed else ""
    std = values.std() if len(values) > 1 else float("nan")
    return f"{values.mean():{sign}.{digits}f} ± {std:.{digits}f}"


def paired_table(summary: pd.DataFrame, baseline: str) -> str:
    """The markdown table of ``summary`` (``summary.csv`` rows) against ``baseline``.

    Raises
    ------
    ValueError
        If ``baseline`` is missing or a controller was not run on every baseline seed.
    """
    if baseline not in set(summary["controller"]):
        raise ValueError(f"baseline {baseline!r} is not among {sorted(set(summary['controller']))}")
    base = summary[summary["controller"] == baseline].set_index("seed")
    header = ["controller", "TTS (veh·h)", f"ΔTTS vs {baseline}, paired (veh·h)", "ΔTTS (%)",
              "throughput (veh)", "mean wait (s)", "green share (%)"]  # fmt: skip
    rows = []
    for name, runs in summary.groupby("controller", sort=False):
        runs = runs.set_index("seed")
        if not set(runs.index) <= set(base.index):
            seeds = sorted(runs.index)
            raise ValueError(f"{name!r} ran on seeds {seeds}, not all of them the baseline's")
        delta = runs["tts_veh_h"] - base.loc[runs.index, "tts_veh_h"]
        pct = 100.0 * delta / base.loc[runs.index, "tts_veh_h"]
        rows.append([name, _pm(runs["tts_veh_h"]), _pm(delta, signed=True), _pm(pct, signed=True),
                     _pm(runs["throughput_veh"], 0), _pm(runs["ramp_wait_mean_s"]),
                     _pm(runs["mean_green_share_pct"])])  # fmt: skip
    return tabulate(rows, header, tablefmt="github", disable_numparse=True) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folders", type=Path, nargs="+", help="rampnet compare results folders")
    parser.add_argument("--baseline", default="none", help="controller label to pair against")
    parser.add_argument("--out", type=Path, help="markdown file to write")
    args = parser.parse_args()
    frames, seen = [], set()
    for folder in args.folders:
        frame = upgrade_columns(pd.read_csv(folder / "summary.csv"), SUMMARY_COLUMNS)
        frame = frame[~frame["controller"].isin(seen)]
        seen |= set(frame["controller"])
        frames.append(frame)
    try:
        text = paired_table(pd.concat(frames, ignore_index=True), args.baseline)
    except ValueError as exc:
        parser.error(str(exc))
    print(text, end="")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
