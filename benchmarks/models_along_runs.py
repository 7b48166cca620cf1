"""Models' open-loop prediction errors along recorded runs, against persistence, per station.

Where the diagnosis of a results folder (``rampnet report``) judges the model a run planned
with, this script judges any model files on any kept runs: for example candidate models on the
MPC runs of a training round, to see which one predicts best where the MPC takes the network.
Each model reads the input it was identified on (its file's ``provenance.fit.input_kind``: the
commanded rates or the served flows), rebuilt from the run files
(:func:`rampnet.results.folder.recorded_trajectory`); the errors are those of
:func:`rampnet.coordinator.identification.validation.validate` (RMSE of h-step open-loop
rollouts from every step, %, and of persistence x(k+h) = x(k)). ::

    python benchmarks/models_along_runs.py --runs results/learn/glendale_learn_sindyc/round_1 \\
        --models shipped=networks/models/glendale_sindyc.json \\
                 round_0=results/learn/glendale_learn_sindyc/models/round_0.json \\
        --seeds 306,307 --out results/along_round1
    python benchmarks/models_along_runs.py --table results/along_round1/along_runs.csv

Writes ``OUT/along_runs.csv`` (model, horizon, station, RMSE, persistence's) and
``OUT/along_runs.md`` (the table printed); ``--table`` rebuilds the table from the CSV.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from rampnet.common.errors import RampnetError
from rampnet.coordinator.identification.model_io import read_model_file
from rampnet.coordinator.identification.validation import ValidationConfig, validate
from rampnet.results.folder import recorded_trajectory


def errors_along_runs(
    folders: list[Path],
    models: dict[str, Path],
    horizons: tuple[int, ...] = (1, 4, 7),
    seeds: set[int] | None = None,
) -> pd.DataFrame:
    """One row per (model, horizon, station): ``rmse_pct``, ``persistence_rmse_pct``, ``runs``.

    ``seeds``: only the runs of these seeds (e.g. those no model was fitted on); None: all.

    Raises
    ------
    RampnetError
        If a folder holds no run files.
    """
    records = []
    for folder in folders:
        found = sorted((folder / "runs").glob("*.json"))
        if not found:
            raise RampnetError(f"{folder}: no run files in runs/")
        records += found
    if seeds is not None:
        records = [r for r in records if int(json.loads(r.read_text())["seed"]) in seeds]
        if not records:
            raise RampnetError(f"no run of seeds {sorted(seeds)} in {[str(f) for f in folders]}")
    rows = []
    for name, path in models.items():
        saved = read_model_file(path)
        fit = json.loads(Path(path).read_text(encoding="utf-8")).get("provenance", {}).get("fit")
        input_kind = (fit or {}).get("input_kind") or "rate"
        data = [recorded_trajectory(r, input_kind) for r in records]
        report = validate(saved.model, data, ValidationConfig(horizons=horizons))
        for h in report.horizons:
            for i, station in enumerate(saved.model.station_ids):
                rows.append({"model": name, "input": input_kind, "horizon": h,
                             "station": station, "rmse_pct": float(report.rmse_pct[h][i]),
                             "persistence_rmse_pct": float(report.persistence_rmse_pct[h][i]),
                             "runs": len(data)})  # fmt: skip
    return pd.DataFrame(rows)


def table(errors: pd.DataFrame) -> str:
    """Markdown: per model, the mean RMSE per horizon against persistence's, and the stations
    where the model beats persistence one step ahead."""
    horizons = sorted(errors.horizon.unique())
    head = ["model", "input", "runs"]
    head += [f"{h}-step RMSE (persistence) (%)" for h in horizons]
    head += ["stations better than persistence 1 step ahead"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, group in errors.groupby("model", sort=False):
        cells = [str(name), str(group.input.iloc[0]), str(int(group.runs.iloc[0]))]
        for h in horizons:
            at = group[group.horizon == h]
            cells.append(f"{at.rmse_pct.mean():.2f} ({at.persistence_rmse_pct.mean():.2f})")
        one = group[group.horizon == min(horizons)]
        better = int(np.sum(one.rmse_pct.to_numpy() < one.persistence_rmse_pct.to_numpy()))
        cells.append(f"{better} of {len(one)}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=Path, nargs="+", help="results folders with runs/*.json")
    parser.add_argument("--models", nargs="+", metavar="NAME=MODEL", help="model files")
    parser.add_argument("--horizons", default="1,4,7", help="steps ahead (default: 1,4,7)")
    parser.add_argument("--seeds", help="only the runs of these seeds (comma-separated)")
    parser.add_argument("--out", type=Path, help="folder for along_runs.csv and along_runs.md")
    parser.add_argument("--table", type=Path, help="rebuild the table from this along_runs.csv")
    args = parser.parse_args(argv)
    if args.table is not None:
        print(table(pd.read_csv(args.table)))
        return 0
    if not (args.runs and args.models and args.out):
        parser.error("--runs, --models and --out are needed (or --table CSV)")
    models = {}
    for item in args.models:
        name, sep, path = item.partition("=")
        if not sep:
            parser.error(f"--models: expected NAME=MODEL, got {item!r}")
        models[name] = Path(path)
    horizons = tuple(int(h) for h in args.horizons.split(","))
    seeds = None if args.seeds is None else {int(v) for v in args.seeds.split(",")}
    errors = errors_along_runs(args.runs, models, horizons, seeds)
    args.out.mkdir(parents=True, exist_ok=True)
    errors.to_csv(args.out / "along_runs.csv", index=False)
    text = table(errors)
    (args.out / "along_runs.md").write_text(text + "\n", encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
