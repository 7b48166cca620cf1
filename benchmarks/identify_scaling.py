"""Benchmark: SINDYc full vs local library (and DMDc), fit time and held-out accuracy vs size.

By default on synthetic corridor data (:mod:`rampnet.coordinator.identification.synthetic`, a
cell-transmission model with one metered ramp per cell, ALINEA + dither), for
``corridor:25/50/100``-sized networks::

    python benchmarks/identify_scaling.py --sizes 25,50,100 --train-seeds 16 --holdout-seeds 4 \
        --out results/bench_identify.json

Or on recorded trajectories (``rampnet compare`` results folders or ``.npz`` files), split by
seed, with the topology from the scenario::

    python benchmarks/identify_scaling.py --data results/glendale_alinea --scenario glendale

SINDYc uses the :class:`SINDYcConfig` defaults (tuned on glendale), or ``--study`` for the
study's settings. For recorded data, ``benchmarks/identify_recorded.py`` compares both
settings with a time limit on the full library. For each network and model: fit wall time,
library terms and non-zeros, held-out 1/4/7-step RMSE against persistence (mean over stations,
%), accepted or not, and the time of one ``predict`` and one ``jacobians`` call. Prints a
Markdown table (for BENCHMARKS.md); ``--out`` also writes JSON. The full library has
C(2n+2, 2) terms per station at n stations and n meters (20301 at n = 100); ``--full-max``
skips it above that many stations.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
import timeit
from pathlib import Path

import numpy as np
from tabulate import tabulate


def _time_call(fn, repeat: int = 200) -> float:
    """Median wall time of one call (s)."""
    timer = timeit.Timer(fn)
    number = max(1, repeat // 10)
    return float(np.median(timer.repeat(repeat=10, number=number)) / number)


def _evaluate(name: str, fit, test, n_stations: int) -> dict:
    from rampnet.coordinator.identification.validation import validate

    started = time.perf_counter()
    model = fit()
    fit_s = time.perf_counter() - started
    report = validate(model, test)
    x = test[0].x[0]
    u = test[0].u[0]
    info = dict(getattr(model, "fit_info", {}))
    return {
        "model": name,
        "stations": n_stations,
        "fit_s": fit_s,
        "terms": info.get("n_candidate_terms"),
        "nonzero": info.get("n_nonzero", int(np.count_nonzero(getattr(model, "a", 0)))),
        "accepted": report.accepted,
        "reasons": report.reasons,
        **{f"rmse_{h}": report.mean_rmse(h) for h in report.horizons},
        **{f"persistence_{h}": report.mean_persistence(h) for h in report.horizons},
        "predict_ms": 1e3 * _time_call(lambda: model.predict(x, u)),
        "jacobians_ms": 1e3 * _time_call(lambda: model.jacobians(x, u)),
    }


def _run(train, test, topology, args) -> list[dict]:
    from rampnet.coordinator.identification.dmdc import DMDcModel
    from rampnet.coordinator.identification.sindyc import SINDYcConfig, SINDYcModel

    n = len(train.station_ids)
    changes = {}
    if args.neighbourhood is not None:
        changes["neighbourhood"] = args.neighbourhood
    if args.threshold is not None:
        changes["threshold"] = args.threshold
    if args.normalize_columns:
        changes["normalize_columns"] = True
    base = SINDYcConfig.study(**changes) if args.study else SINDYcConfig(**changes)
    rows = []
    if n <= args.full_max:
        rows.append(_evaluate("sindyc-full", lambda: SINDYcModel.fit(train, base), test, n))
    local = SINDYcConfig(**{**base.to_dict(), "library": "local"})
    rows.append(
        _evaluate(
            f"sindyc-local(k={local.neighbourhood})",
            lambda: SINDYcModel.fit(train, local, topology),
            test,
            n,
        )
    )
    rows.append(_evaluate("dmdc", lambda: DMDcModel.fit(train), test, n))
    for row in rows:
        print(
            f"  {row['model']:<22} n={n:<4} fit {row['fit_s']:8.2f} s  "
            f"4-step {row['rmse_4']:.3f} vs {row['persistence_4']:.3f} %  "
            f"{'ACCEPTED' if row['accepted'] else 'rejected: ' + '; '.join(row['reasons'])}",
            file=sys.stderr,
        )
    return rows


def _num(value: float) -> str:
    return f"{value:.2f}" if abs(value) < 1e4 else f"{value:.1e}"


def _markdown(rows: list[dict]) -> str:
    head = ["stations", "model", "fit (s)", "terms", "non-zeros", "RMSE 1/4/7 (%)",
            "persistence 1/4/7 (%)", "accepted", "predict (ms)", "jacobians (ms)"]  # fmt: skip
    lines = []
    for r in rows:
        rmse = "/".join(_num(r[f"rmse_{h}"]) for h in (1, 4, 7))
        pers = "/".join(_num(r[f"persistence_{h}"]) for h in (1, 4, 7))
        lines.append([str(r["stations"]), r["model"], f"{r['fit_s']:.2f}",
                      str(r["terms"] or "-"), str(r["nonzero"]), rmse, pers,
                      "yes" if r["accepted"] else "no", f"{r['predict_ms']:.3f}",
                      f"{r['jacobians_ms']:.3f}"])  # fmt: skip
    return tabulate(lines, head, tablefmt="github", disable_numparse=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="25,50,100", help="synthetic corridor sizes")
    parser.add_argument("--train-seeds", type=int, default=16)
    parser.add_argument("--holdout-seeds", type=int, default=4)
    parser.add_argument("--steps", type=int, default=30, help="control steps per run")
    parser.add_argument("--data", nargs="*", type=Path, help="recorded trajectories instead")
    parser.add_argument("--scenario", help="scenario of --data (for the local topology)")
    parser.add_argument(
        "--neighbourhood",
        type=int,
        default=None,
        help="local library hops (default: the settings')",
    )
    parser.add_argument("--threshold", type=float, default=None, help="STLSQ threshold")
    parser.add_argument(
        "--study",
        action="store_true",
        help="the study's SINDYc settings (SINDYcConfig.study()) instead of the defaults",
    )
    parser.add_argument(
        "--normalize-columns",
        action="store_true",
        help="STLSQ column normalisation (with --study; the defaults have it)",
    )
    parser.add_argument(
        "--full-max", type=int, default=100, help="skip the full library above this many stations"
    )
    parser.add_argument("--blas-threads", type=int, default=1)
    parser.add_argument("--out", type=Path, help="JSON results file")
    args = parser.parse_args(argv)

    import pysindy  # noqa: F401  (imported up front so that no fit time includes it)
    from threadpoolctl import threadpool_limits

    from rampnet.coordinator.identification.synthetic import (
        CorridorConfig,
        corridor_dataset,
        corridor_topology,
    )

    rows: list[dict] = []
    with threadpool_limits(limits=args.blas_threads, user_api="blas"):
        if args.data:
            from rampnet.coordinator.identification.dataset import load_dataset
            from rampnet.coordinator.identification.identify import choose_holdout
            from rampnet.coordinator.identification.topology import topology_from_scenario
            from rampnet.networks import load_scenario

            data = load_dataset(args.data)
            held = choose_holdout(data.seeds, 0.25)
            train, test = data.split_by_seed(held)
            spec = args.scenario or data.scenarios[0]
            topology = topology_from_scenario(load_scenario(spec))
            print(f"{spec}: {len(train)} fit / {len(test)} held-out trajectories", file=sys.stderr)
            rows += _run(train, test, topology, args)
        else:
            for n in (int(s) for s in args.sizes.split(",")):
                config = CorridorConfig(n=n, steps=args.steps)
                train = corridor_dataset(config, range(args.train_seeds))
                test = corridor_dataset(config, range(1000, 1000 + args.holdout_seeds))
                print(f"synthetic corridor:{n}: {train.n_pairs} fit samples", file=sys.stderr)
                rows += _run(train, test, corridor_topology(n), args)
    print(_markdown(rows))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        meta = {
            "python": platform.python_version(),
            "machine": platform.machine(),
            "argv": sys.argv[1:] if argv is None else argv,
        }
        args.out.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
