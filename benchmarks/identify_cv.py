"""Benchmark: sparsity chosen by cross-validation, against the fixed settings, on recorded runs.

Runs :func:`rampnet.coordinator.identification.identify.identify` for SINDYc (full and local
library) and DMDc with ``threshold="cv"`` / ``rank="cv"`` (leave-one-seed-out over the fitting
seeds), and, for comparison, with the fixed values given by ``--fixed-threshold`` and
``--fixed-rank``. Every fit holds out the same ``--holdout`` seeds. Writes each model and its
validation report into ``--out`` and a Markdown file ``tables.md`` there with the CV tables, the
chosen values (and the values AIC and BIC would choose), the held-out 1/4/7-step RMSE against
persistence and the wall time of each identification::

    python benchmarks/identify_cv.py --data /work/results/train_new/trajectories \\
        --holdout 109,110 --scenario glendale --out results/identify_cv
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

from tabulate import tabulate


def _seeds(text: str) -> list[int]:
    return [int(s) for s in text.split(",") if s.strip()]


def _ic_choice(rows: list[dict[str, Any]], key: str) -> Any:
    finite = [r for r in rows if r[key] is not None]
    return min(finite, key=lambda r: r[key])["value"] if finite else None


def _fmt(v: float | None, digits: int = 3) -> str:
    return "–" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", nargs="+", required=True, type=Path)
    parser.add_argument("--holdout", type=_seeds, help="held-out seeds (default: two largest)")
    parser.add_argument("--scenario", default="glendale")
    parser.add_argument("--fixed-threshold", type=float, default=0.1)
    parser.add_argument("--fixed-rank", type=int, default=10)
    parser.add_argument(
        "--score-horizons",
        type=_seeds,
        help="horizons the CV score averages (default: the validation's 1,4,7)",
    )
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()

    from rampnet.coordinator.identification.identify import identify
    from rampnet.coordinator.identification.selection import SelectionConfig

    grid = SelectionConfig(score_horizons=tuple(args.score_horizons or ()) or None)

    runs = [
        ("SINDYc full", "sindyc_full_cv", {"kind": "sindyc", "library": "full"}),
        ("SINDYc local", "sindyc_local_cv", {"kind": "sindyc", "library": "local"}),
        ("DMDc", "dmdc_cv", {"kind": "dmdc"}),
        ("SINDYc full", "sindyc_full_fixed",
         {"kind": "sindyc", "library": "full", "threshold": args.fixed_threshold}),
        ("SINDYc local", "sindyc_local_fixed",
         {"kind": "sindyc", "library": "local", "threshold": args.fixed_threshold}),
        ("DMDc", "dmdc_fixed", {"kind": "dmdc", "rank": args.fixed_rank}),
    ]  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    results = []
    for label, stem, options in runs:
        started = time.perf_counter()
        result = identify(args.data, args.out / f"{stem}.json", holdout_seeds=args.holdout,
                          scenario=args.scenario, selection_config=grid, **options)  # fmt: skip
        wall = time.perf_counter() - started
        print(f"{stem}: {wall:.1f} s, {'accepted' if result.accepted else 'REJECTED'}", flush=True)
        results.append((label, stem, result, wall))

    first = results[0][2]
    lines = [
        f"Fit seeds {list(first.fit_seeds)}, held out {list(first.holdout_seeds)}.",
        "",
    ]
    for label, stem, result, wall in results:
        sel = result.selection
        if sel is None:
            continue
        rows = [r.to_dict() for r in sel.rows]
        lines += [
            f"#### {label}: {sel.parameter} by cross-validation ({stem}, {wall:.1f} s wall, "
            f"selection {sel.wall_s:.1f} s)",
            "",
            sel.note + f"; persistence scores {_fmt(sel.persistence_score_pct)} %. "
            f"AIC would choose {_ic_choice(rows, 'aic')}, BIC {_ic_choice(rows, 'bic')}.",
            "",
            sel.table(),
            "",
        ]
    header = ["model", "setting", "parameters", "RMSE 1 / 4 / 7 (%)",
              "persistence 1 / 4 / 7 (%)", "accepted", "wall (s)"]  # fmt: skip
    held_out = []
    for label, _stem, result, wall in results:
        v = result.validation
        model = result.model
        setting = (
            f"threshold {model.config.threshold:g}"
            if model.kind == "sindyc"
            else f"rank {model.fit_info['rank']}"
        )
        setting += " (cv)" if result.selection is not None else " (fixed)"
        rmse = " / ".join(_fmt(v.mean_rmse(h)) for h in v.horizons)
        pers = " / ".join(_fmt(v.mean_persistence(h)) for h in v.horizons)
        verdict = "yes" if v.accepted else "no: " + "; ".join(v.reasons)
        params = int(model.parameter_counts().sum())
        held_out.append([label, setting, str(params), rmse, pers, verdict, f"{wall:.1f}"])
    lines += ["#### Held-out validation", "",
              tabulate(held_out, header, tablefmt="github", disable_numparse=True)]  # fmt: skip
    text = "\n".join(lines) + "\n"
    (args.out / "tables.md").write_text(text, encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
