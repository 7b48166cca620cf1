"""Rebuild BENCHMARKS.md's tables of the world's speed on glendale (issue 29) from their results.

Reads ``results/world_glendale_speed/``: ``summary.csv`` and ``runs.csv`` of
``benchmarks/world_overhead.py --scenarios glendale`` (the measurement), and ``profile.csv``, the
share of the env run's samples per cost, before and after the change, from py-spy profiles of
one env run each (``py-spy record --native -f raw``, aggregated by cost). Usage::

    python benchmarks/world_speed_table.py [results/world_glendale_speed]
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def main() -> None:
    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "results/world_glendale_speed")
    print("| variant | repeat | wall (s) | s per simulated h | load (1 min, before-after) |")
    print("|---|---|---|---|---|")
    for r in _rows(folder / "runs.csv"):
        wall = float(r["wall_s"])
        per_h = wall / (float(r["sim_s"]) / 3600.0)
        load = f"{float(r['load_1min_before']):.2f}-{float(r['load_1min_after']):.2f}"
        print(f"| {r['variant']} | {r['repeat']} | {wall:.1f} | {per_h:.1f} | {load} |")
    print()
    print("| scenario | env / raw | env_no_e1 / raw | E1 reading (share of raw) | same traffic |")
    print("|---|---|---|---|---|")
    for r in _rows(folder / "summary.csv"):
        env = float(r["env_over_raw"])
        no_e1 = r.get("env_no_e1_over_raw")
        no_e1 = f"{float(no_e1):.3f}" if no_e1 else "not run"
        e1 = r.get("e1_reading_share_of_raw")
        e1 = f"{float(e1) * 100:+.1f} %" if e1 else "not run"
        print(f"| {r['scenario']} | **{env:.3f}** | {no_e1} | {e1} | {r['same_traffic']} |")
    profile = folder / "profile.csv"
    if profile.exists():
        print()
        print("| cost (share of the env run's samples) | before | after |")
        print("|---|---|---|")
        for r in _rows(profile):
            unit = "" if r["cost"] == "samples" else " %"  # the last row: samples per profile
            print(f"| {r['cost']} | {r['before_pct']}{unit} | {r['after_pct']}{unit} |")


if __name__ == "__main__":
    main()
