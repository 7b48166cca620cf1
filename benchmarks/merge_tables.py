"""Merge the result tables of several ``rampnet compare`` folders run on the same scenario and
seeds (e.g. the local laws in one, the MPCs in another) into one ``tables.md``::

    python benchmarks/merge_tables.py results/glendale_laws results/glendale_mpc \
        --out results/glendale_all

Writes ``summary.csv``, ``stations.csv``, ``meters.csv`` and ``tables.md`` into ``--out``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from rampnet.results.tables import comparison_tables


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folders", type=Path, nargs="+")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--title", default="merged comparison")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    frames = {}
    for name in ("summary", "stations", "meters"):
        frame = pd.concat([pd.read_csv(f / f"{name}.csv") for f in args.folders], ignore_index=True)
        frame.to_csv(args.out / f"{name}.csv", index=False)
        frames[name] = frame
    seeds = frames["summary"].groupby("controller").seed.apply(lambda s: tuple(sorted(s)))
    if seeds.nunique() != 1:
        parser.error(f"the folders' controllers were not run on the same seeds: {dict(seeds)}")
    text = comparison_tables(frames["summary"], frames["stations"], frames["meters"], args.title)
    (args.out / "tables.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
