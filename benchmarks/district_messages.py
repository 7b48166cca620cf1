"""What the MPCs of a comparison cost per control step: messages, bytes, iterations, latency.

Reads the run files (``runs/*.json``) of ``rampnet compare`` results folders and, per controller,
over its controlled steps (k >= 0 with a solver record), writes a markdown table and a CSV (one
row per controller and seed) of:

* for the district MPC: boundary messages published per step, their deliveries (a message read
  by each neighbour whose model needs it), their bytes, the iterations per step and the share of
  steps whose predictions settled within the tolerances before the iteration cap;
* for every MPC: the solve time per step (all solves) and the latency of the step (the district
  MPC with its districts in parallel: per iteration the slowest district's solve, summed over
  the iterations; a central MPC: its solve time), median, p95 and max (ms);
* the share of meter-steps that fell back to the local law (a failed solve).

::

    python benchmarks/district_messages.py results/district_corridor6 \\
        --out benchmarks/results/district_mpc_corridor6/messages.md

The run files themselves (they hold every measurement) stay out of the repository; the CSV is
what the table is rebuilt from (``--from-csv``).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["message_rows", "message_table"]

COLUMNS = [
    "controller", "seed", "steps", "messages_per_step", "deliveries_per_step",
    "kilobytes_per_step", "iterations_per_step", "converged_share", "solve_ms_median",
    "latency_ms_median", "latency_ms_p95", "latency_ms_max", "fallback_share",
]  # fmt: skip


def _per_step(records: Sequence[dict], key: str) -> np.ndarray:
    return np.array([float(r.get(key, np.nan)) for r in records], dtype=float)


def message_rows(folders: Sequence[Path]) -> pd.DataFrame:
    """One row per (controller, seed) of MPC runs in ``folders`` (see the module docstring).

    Raises
    ------
    ValueError
        A folder without run files, or a (controller, seed) run in two folders.
    """
    rows: list[dict[str, object]] = []
    seen: dict[tuple[str, int], Path] = {}
    for folder in folders:
        files = sorted((folder / "runs").glob("*.json"))
        if not files:
            raise ValueError(f"{folder}: no run files (runs/*.json)")
        for path in files:
            record = json.loads(path.read_text(encoding="utf-8"))
            key = (str(record["controller"]), int(record["seed"]))
            if key in seen:
                raise ValueError(f"{key[0]} seed {key[1]} is in {seen[key]} and {folder}")
            seen[key] = folder
            first_k = int(record["measurements"][0]["k"])
            steps = [
                (s, src)
                for j, (s, src) in enumerate(zip(record["solver"], record["sources"], strict=True))
                if s and first_k + j >= 0 and "solve_time_s" in s
            ]
            if not steps:
                continue  # not an MPC run
            solver = [s for s, _ in steps]
            district = "messages" in solver[0]
            solve = _per_step(solver, "solve_time_s")
            latency = _per_step(solver, "latency_s") if district else solve
            sources = [src for _, src in steps]
            local = sum(1 for src in sources for s in src if s == "local")
            rows.append(
                {
                    "controller": key[0],
                    "seed": key[1],
                    "steps": len(solver),
                    "messages_per_step": _per_step(solver, "messages").mean() if district else 0.0,
                    "deliveries_per_step": (
                        _per_step(solver, "deliveries").mean() if district else 0.0
                    ),
                    "kilobytes_per_step": (
                        _per_step(solver, "message_bytes").mean() / 1e3 if district else 0.0
                    ),
                    "iterations_per_step": (
                        _per_step(solver, "district_iterations").mean() if district else 1.0
                    ),
                    "converged_share": (
                        float(np.mean([bool(s.get("converged")) for s in solver]))
                        if district
                        else np.nan
                    ),
                    "solve_ms_median": 1e3 * float(np.nanmedian(solve)),
                    "latency_ms_median": 1e3 * float(np.nanmedian(latency)),
                    "latency_ms_p95": 1e3 * float(np.nanpercentile(latency, 95)),
                    "latency_ms_max": 1e3 * float(np.nanmax(latency)),
                    "fallback_share": local / max(1, sum(len(src) for src in sources)),
                }
            )
    return pd.DataFrame(rows, columns=COLUMNS)


def message_table(rows: pd.DataFrame) -> str:
    """The markdown table: per controller the mean over seeds (latency p95 and max: over all)."""
    header = (
        "| controller | seeds | steps | messages / step | deliveries / step | kB / step | "
        "iterations / step | settled | solve ms (median) | latency ms (median / p95 / max) | "
        "fallback |\n|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for name, group in rows.groupby("controller", sort=False):
        settled = group["converged_share"].mean()
        mean = group.mean(numeric_only=True)
        lines.append(
            f"| {name} | {len(group)} | {int(group['steps'].sum())} | "
            f"{mean['messages_per_step']:.2f} | {mean['deliveries_per_step']:.2f} | "
            f"{mean['kilobytes_per_step']:.1f} | {mean['iterations_per_step']:.2f} | "
            f"{'–' if np.isnan(settled) else f'{100 * settled:.0f} %'} | "
            f"{group['solve_ms_median'].median():.0f} | "
            f"{group['latency_ms_median'].median():.0f} / {group['latency_ms_p95'].max():.0f} / "
            f"{group['latency_ms_max'].max():.0f} | {100 * group['fallback_share'].mean():.1f} % |"
        )
    return header + "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folders", type=Path, nargs="*", help="rampnet compare results folders")
    parser.add_argument("--from-csv", type=Path, help="rebuild the table from a CSV written here")
    parser.add_argument("--out", type=Path, help="markdown file to write (and .csv beside it)")
    args = parser.parse_args()
    try:
        if args.from_csv is not None:
            rows = pd.read_csv(args.from_csv)
        elif args.folders:
            rows = message_rows(args.folders)
        else:
            parser.error("give results folders or --from-csv")
    except (ValueError, OSError) as exc:
        parser.error(str(exc))
    text = message_table(rows)
    print(text, end="")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        if args.from_csv is None:
            rows.to_csv(args.out.with_suffix(".csv"), index=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
