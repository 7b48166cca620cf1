"""Storage and wait limits held per seed: the metering-practice issue's per-seed test.

Reads the ``meters.csv`` and ``summary.csv`` of ``rampnet compare`` results folders (small files,
kept under ``benchmarks/results/``) and writes, per controller:

* on how many seeds every ramp stayed within its storage: the largest queue of any meter,
  vehicles waiting to enter included (``max_queue_incl_backlog_veh``), at most ``--storage-ratio``
  (default 1.0) times its ``queue_limit_veh``; and the worst seed's ratio and meter;
* on how many seeds more than ``--within-pct`` (default 99 %) of the vehicles were served within
  their meter's wait limit (``ramp_wait_over_limit_pct`` below 100 − within); the worst seed's
  share over the limit;
* on how many seeds both held::

    python benchmarks/limits_table.py results/roads/bottleneck_eval --out limits.md

With ``--per-seed FILE`` also one row per (controller, seed): the worst meter, its ratio, and
what that meter did over the run (green share %, mean rate veh/h, vehicles still waiting at the
end), which tells a meter that held its ramp back from one whose merge would not take more
(green nearly all the time and the queue still growing).

Meters without a ``queue_limit_veh`` are left out of the storage test (and named in the output).
A (controller, seed) run found in two folders is refused (exit code 2).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import pandas as pd

from rampnet.common.errors import ConfigError, RampnetError
from rampnet.results.merge import check_unique_runs
from rampnet.results.tables import markdown_table

__all__ = ["limits_frame", "limits_table", "per_seed_table", "read_folders"]


def read_folders(folders: Sequence[Path]) -> tuple[pd.DataFrame, pd.DataFrame, str]:
    """The folders' ``meters.csv`` and ``summary.csv`` rows, and the scenario runs.json names.

    Raises
    ------
    ConfigError
        A folder without its files or runs.json, or a (controller, seed) run in two folders.
    """
    meters, summaries, found = [], [], []
    spec: str | None = None
    for folder in folders:
        for name in ("meters.csv", "summary.csv", "runs.json"):
            if not (folder / name).is_file():
                raise ConfigError(f"{folder}: no {name}")
        summary = pd.read_csv(folder / "summary.csv")
        found.append((folder, summary))
        summaries.append(summary)
        meters.append(pd.read_csv(folder / "meters.csv"))
        if spec is None:
            runs = json.loads((folder / "runs.json").read_text())
            recorded = Path(runs["scenario_file"])
            spec = str(recorded) if recorded.is_file() else runs["scenario"]
    check_unique_runs(found)
    if spec is None:
        raise ConfigError("no results folder given")
    return pd.concat(meters, ignore_index=True), pd.concat(summaries, ignore_index=True), spec


def limits_frame(
    meters: pd.DataFrame, summary: pd.DataFrame, storage_veh: Mapping[str, float]
) -> pd.DataFrame:
    """One row per (controller, seed): the worst meter's queue over storage and the share over
    the wait limit.

    Parameters
    ----------
    meters : DataFrame
        ``meters.csv`` rows (controller, seed, meter, max_queue_incl_backlog_veh, ...).
    summary : DataFrame
        ``summary.csv`` rows (controller, seed, ramp_wait_over_limit_pct, ...).
    storage_veh : mapping of str to float
        Each meter's storage (``queue_limit_veh``, veh); meters not in it are left out.

    Returns
    -------
    DataFrame
        controller, seed, ``worst_ratio`` (max queue incl. backlog / storage), ``worst_meter``,
        ``over_limit_pct`` (% of the vehicles served over their wait limit).
    """
    rows = meters[meters["meter"].isin(list(storage_veh))].copy()
    if rows.empty:
        raise ConfigError("no meter of these runs gives its storage (queue_limit_veh)")
    rows["ratio"] = rows["max_queue_incl_backlog_veh"] / rows["meter"].map(storage_veh)
    worst = rows.loc[rows.groupby(["controller", "seed"])["ratio"].idxmax()]
    out = worst[["controller", "seed", "ratio", "meter"]].rename(
        columns={"ratio": "worst_ratio", "meter": "worst_meter"}
    )
    waits = summary[["controller", "seed", "ramp_wait_over_limit_pct"]].rename(
        columns={"ramp_wait_over_limit_pct": "over_limit_pct"}
    )
    return out.merge(waits, on=["controller", "seed"], how="inner").reset_index(drop=True)


def limits_table(
    frame: pd.DataFrame, *, storage_ratio: float = 1.0, within_pct: float = 99.0
) -> tuple[str, pd.DataFrame]:
    """Per controller: the seeds that held storage, the wait limit and both (markdown, frame)."""
    rows = []
    for controller, runs in frame.groupby("controller", sort=False):
        storage_ok = runs["worst_ratio"] <= storage_ratio
        wait_ok = runs["over_limit_pct"] < 100.0 - within_pct
        worst = runs.loc[runs["worst_ratio"].idxmax()]
        rows.append({
            "controller": controller,
            "seeds": len(runs),
            f"storage held (≤ {storage_ratio:g}×)": f"{int(storage_ok.sum())} / {len(runs)}",
            "worst max queue / storage": (
                f"{worst['worst_ratio']:.2f} ({worst['worst_meter']}, seed {int(worst['seed'])})"
            ),
            f"> {within_pct:g} % within the wait limit": f"{int(wait_ok.sum())} / {len(runs)}",
            "worst % over the limit": f"{runs['over_limit_pct'].max():.2f}",
            "both held": f"{int((storage_ok & wait_ok).sum())} / {len(runs)}",
        })  # fmt: skip
    table = pd.DataFrame(rows)
    return markdown_table(table.itertuples(index=False), list(table.columns)), table


#: What ``per_seed_table`` reports of each seed's worst meter (``meters.csv`` columns).
WORST_METER_COLUMNS = ("green_share_pct", "mean_rate_veh_h", "backlog_end_veh")


def per_seed_table(frame: pd.DataFrame, meters: pd.DataFrame) -> tuple[str, pd.DataFrame]:
    """One row per (controller, seed): the worst meter and what it did (markdown, frame).

    Parameters
    ----------
    frame : DataFrame
        :func:`limits_frame`'s rows.
    meters : DataFrame
        The ``meters.csv`` rows the frame came from (:data:`WORST_METER_COLUMNS` among them).

    Returns
    -------
    str, DataFrame
        Columns controller, seed, worst_meter, worst_ratio, over_limit_pct and the worst meter's
        green share (%), mean rate (veh/h) and end backlog (veh).
    """
    missing = [c for c in WORST_METER_COLUMNS if c not in meters.columns]
    if missing:
        raise ConfigError(f"meters.csv has no column(s) {missing}")
    cols = ["controller", "seed", "meter", *WORST_METER_COLUMNS]
    table = frame.merge(
        meters[cols],
        left_on=["controller", "seed", "worst_meter"],
        right_on=["controller", "seed", "meter"],
        how="left",
    ).drop(columns="meter")
    table = table.sort_values(["seed", "controller"], kind="stable").reset_index(drop=True)
    rows = (
        (r.controller, int(r.seed), r.worst_meter, f"{r.worst_ratio:.2f}",
         f"{r.over_limit_pct:.2f}", f"{r.green_share_pct:.0f}", f"{r.mean_rate_veh_h:.0f}",
         f"{r.backlog_end_veh:.0f}")
        for r in table.itertuples(index=False)
    )  # fmt: skip
    header = ["controller", "seed", "worst meter", "max queue / storage",
              "% over the wait limit", "its green share (%)", "its mean rate (veh/h)",
              "its backlog at the end (veh)"]  # fmt: skip
    return markdown_table(rows, header), table


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", type=Path, nargs="+", help="rampnet compare results folders")
    parser.add_argument("--storage-ratio", type=float, default=1.0)
    parser.add_argument("--within-pct", type=float, default=99.0)
    parser.add_argument("--out", type=Path, help="markdown file to write (and .csv beside it)")
    parser.add_argument(
        "--per-seed", type=Path, help="also each seed's worst meter: markdown file (and .csv)"
    )
    args = parser.parse_args(argv)
    from rampnet.networks import load_scenario

    try:
        meters, summary, spec = read_folders(args.folders)
        scenario = load_scenario(spec)
        storage = {m.id: float(m.queue_limit_veh) for m in scenario.meters
                   if m.queue_limit_veh}  # fmt: skip
        unlimited = [m.id for m in scenario.meters if not m.queue_limit_veh]
        frame = limits_frame(meters, summary, storage)
        text, table = limits_table(frame, storage_ratio=args.storage_ratio,
                                   within_pct=args.within_pct)  # fmt: skip
        per_seed = per_seed_table(frame, meters) if args.per_seed is not None else None
    except RampnetError as exc:
        parser.error(str(exc))  # exit code 2
    if unlimited:
        text += f"\nNo storage given (left out of the storage test): {', '.join(unlimited)}\n"
    print(text, end="")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        table.to_csv(args.out.with_suffix(".csv"), index=False)
    if per_seed is not None:
        args.per_seed.parent.mkdir(parents=True, exist_ok=True)
        args.per_seed.write_text(per_seed[0])
        per_seed[1].to_csv(args.per_seed.with_suffix(".csv"), index=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
