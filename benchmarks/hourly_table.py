"""TTS and solve time per hour of the analysis window, paired by seed against a reference.

For long scenarios (``glendale:day``) a window's TTS hides when a controller gains or loses.
This reads the ``runs/*.json`` of ``rampnet compare`` results folders (the small per-run files
kept under ``benchmarks/results/``) and writes, per controller and hour of the window:

* TTS of the hour (veh·h; the steps k >= 0 whose interval starts in the hour), mean ± std over
  seeds, and the difference to the reference controller paired by seed with its 95 % t interval;
* the solve time of the plans for the hour's intervals (p50 and p99 over every seed's plans, ms)
  and the model versions that planned (learning MPCs), where the run has solver records::

    python benchmarks/hourly_table.py results/learn/day --reference sindyc-mpc:MODEL \
        --out results/learn/day/hourly.md

A (controller, seed) run found in two folders is refused (exit code 2,
:func:`rampnet.results.merge.check_unique_runs`).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from rampnet.common.errors import ConfigError, RampnetError
from rampnet.results.merge import check_unique_runs
from rampnet.results.tables import markdown_table, paired_ci

__all__ = ["hourly_frame", "hourly_table", "read_runs"]


def read_runs(folders: Sequence[Path]) -> list[dict]:
    """Every run record of the folders (``runs/*.json``).

    Raises
    ------
    ConfigError
        A folder without run files, or a (controller, seed) run in two folders
        (:func:`rampnet.results.merge.check_unique_runs`).
    """
    runs: list[dict] = []
    found: list[tuple[Path, pd.DataFrame]] = []
    for folder in folders:
        files = sorted((folder / "runs").glob("*.json"))
        if not files:
            raise ConfigError(f"{folder}: no run files (runs/*.json)")
        records = [json.loads(path.read_text()) for path in files]
        found.append((folder, pd.DataFrame(records, columns=["controller", "seed"])))
        runs += records
    check_unique_runs(found)
    return runs


def hourly_frame(runs: Sequence[dict]) -> pd.DataFrame:
    """One row per (controller, seed, hour): TTS (veh·h), solve times (s) and model versions.

    The hour of a step k >= 0 is ``floor(k · interval / 3600)``; a plan belongs to the hour of
    the interval it is applied in (the one after its measurement).
    """
    rows = []
    for record in runs:
        interval = float(record["control"]["interval_s"])
        measurements = record["measurements"]
        per_hour: dict[int, dict] = {}
        for m in measurements:
            if int(m["k"]) >= 0:
                hour = int(int(m["k"]) * interval // 3600)
                cell = per_hour.setdefault(hour, {"tts": 0.0, "solve": [], "versions": set()})
                cell["tts"] += float(m["tts_veh_h"])
        for m, solver in zip(measurements, record["solver"], strict=False):
            applied = int(m["k"]) + 1
            if not solver or applied < 0 or int(applied * interval // 3600) not in per_hour:
                continue  # no plan, a burn-in plan, or one for after the window
            cell = per_hour[int(applied * interval // 3600)]
            if "solve_time_s" in solver:
                cell["solve"].append(float(solver["solve_time_s"]))
            if "model_version" in solver:
                cell["versions"].add(int(solver["model_version"]))
        for hour, cell in sorted(per_hour.items()):
            rows.append(
                {
                    "controller": str(record["controller"]),
                    "seed": int(record["seed"]),
                    "hour": hour + 1,
                    "tts_veh_h": cell["tts"],
                    "solve_s": cell["solve"],
                    "model_versions": sorted(cell["versions"]),
                }
            )
    return pd.DataFrame(rows)


def hourly_table(frame: pd.DataFrame, reference: str) -> tuple[str, pd.DataFrame]:
    """The markdown table and its CSV frame.

    Raises
    ------
    ConfigError
        The reference is missing, or a controller lacks one of the reference's seeds.
    """
    names = list(dict.fromkeys(frame["controller"]))
    if reference not in names:
        raise ConfigError(f"reference controller {reference!r} is not among {names}")
    ref = frame[frame["controller"] == reference].set_index(["seed", "hour"])["tts_veh_h"]
    header = [
        "controller", "hour", "seeds", "TTS (veh·h)", f"ΔTTS vs {reference} [95 % CI]",
        "solve p50 / p99 (ms)", "model versions",
    ]  # fmt: skip
    lines, out = [], []
    for name in names:
        rows = frame[frame["controller"] == name]
        for hour, group in rows.groupby("hour"):
            seeds = sorted(group["seed"])
            tts = group.set_index("seed")["tts_veh_h"]
            missing = [s for s in seeds if (s, hour) not in ref.index]
            if missing:
                raise ConfigError(f"{name!r} hour {hour}: the reference lacks seeds {missing}")
            std = tts.std() if len(tts) > 1 else float("nan")
            row: dict[str, object] = {
                "controller": name,
                "hour": int(hour),
                "seeds": len(seeds),
                "tts_veh_h": float(tts.mean()),
                "tts_std": float(std),
            }
            cells = [name, str(hour), str(len(seeds)), f"{tts.mean():.1f} ± {std:.1f}"]
            if name == reference:
                cells.append("—")
            else:
                base = np.array([ref[(s, hour)] for s in seeds])
                diff = tts.loc[seeds].to_numpy() - base
                mean, lo, hi = paired_ci(diff)
                pm, plo, phi = paired_ci(100.0 * diff / base)
                row.update(d_tts=mean, d_lo=lo, d_hi=hi, d_pct=pm, d_pct_lo=plo, d_pct_hi=phi)
                cells.append(
                    f"{mean:+.1f} [{lo:+.1f}, {hi:+.1f}] ({pm:+.2f} % [{plo:+.2f}, {phi:+.2f}])"
                )
            solve = np.concatenate([np.asarray(s, float) for s in group["solve_s"]])
            if solve.size:
                p50, p99 = np.percentile(solve, [50, 99]) * 1000.0
                row.update(solve_p50_ms=p50, solve_p99_ms=p99)
                cells.append(f"{p50:.1f} / {p99:.1f}")
            else:
                cells.append("—")
            versions = sorted({v for vs in group["model_versions"] for v in vs})
            row["model_versions"] = " ".join(map(str, versions))
            cells.append(f"{versions[0]}–{versions[-1]}" if versions else "—")
            lines.append(cells)
            out.append(row)
    return markdown_table(lines, header), pd.DataFrame(out)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folders", nargs="+", type=Path, help="rampnet compare results folders")
    parser.add_argument("--reference", required=True, help="the controller to pair against")
    parser.add_argument("--out", type=Path, help="markdown file (a .csv beside it)")
    args = parser.parse_args()
    try:
        table, frame = hourly_table(hourly_frame(read_runs(args.folders)), args.reference)
    except RampnetError as exc:
        print(f"hourly_table: {exc}")
        return 2
    print(table)
    if args.out:
        args.out.write_text(table + "\n")
        frame.to_csv(args.out.with_suffix(".csv"), index=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
