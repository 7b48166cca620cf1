"""Benchmark: SINDYc (full and local library) and DMDc identified from recorded trajectories.

Each data set is ``NAME=PATH[,PATH...]`` (``rampnet compare`` results folders or ``.npz``
files); the network topology (for the local library) comes from the data's scenario. The data is
split by seed: ``--holdout`` seeds (default: the largest one of each set) are never used for
fitting. For every data set, settings (``--configs``: ``study`` = :meth:`SINDYcConfig.study`,
``tuned`` = the :class:`SINDYcConfig` defaults) and library, the script reports the fit wall time,
library terms, non-zeros, held-out 1/4/7-step open-loop RMSE against persistence (mean over
stations, %) and the validation verdict; DMDc once per data set. Local and full are fitted in
the same run, one after the other, so their time ratio is not skewed by a change of machine load.

The full library has C(n+m+2, 2) terms per station (20 301 at 100 stations and 100 meters). Each
full fit runs in a forked child process that is stopped after ``--full-timeout`` seconds, and is
skipped if its library matrix would exceed ``--full-max-mb``; such rows say so. With
``--repeat R`` every fit runs R times and the median wall time is reported (the time limit
covers all R fits).

Glendale, study's and tuned settings, seeds 106 and 107 held out::

    python benchmarks/identify_recorded.py \
        --data glendale=results/glendale_mpc/training/trajectories,results/glendale_train2 \
        --holdout 106,107 --configs study,tuned --out results/bench_identify_glendale.json

Fit time on recorded corridors::

    python benchmarks/identify_recorded.py --data corridor:25=results/corr25 \
        corridor:50=results/corr50 corridor:100=results/corr100 --configs study,tuned \
        --full-timeout 900 --out results/bench_identify_corridors.json

With ``--loso`` every seed is held out in turn and the rows are averaged over the folds.
Prints a Markdown table (for BENCHMARKS.md); ``--out`` also writes JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import platform
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from tabulate import tabulate


def _metrics(model: Any, test: Any, fit_s: float) -> dict:
    from rampnet.coordinator.identification.validation import validate

    report = validate(model, test)
    info = dict(getattr(model, "fit_info", {}))
    nonzero = info.get("n_nonzero")
    if nonzero is None:
        nonzero = int(np.count_nonzero(model.a) + np.count_nonzero(model.b))
    return {
        "fit_s": fit_s,
        "terms": info.get("n_candidate_terms"),
        "nonzero": nonzero,
        "accepted": report.accepted,
        "reasons": report.reasons,
        **{f"rmse_{h}": report.mean_rmse(h) for h in report.horizons},
        **{f"persistence_{h}": report.mean_persistence(h) for h in report.horizons},
        "warnings": info.get("warnings", []),
    }


def _fit_and_validate(kind: str, train: Any, test: Any, config: Any, topology: Any,
                      repeat: int = 1) -> dict:  # fmt: skip
    """Fit ``repeat`` times (median wall time), validate the last fit."""
    from rampnet.coordinator.identification.dmdc import DMDcModel
    from rampnet.coordinator.identification.sindyc import SINDYcModel

    times = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for _ in range(max(1, repeat)):
            started = time.perf_counter()
            if kind == "dmdc":
                model = DMDcModel.fit(train)
            else:
                model = SINDYcModel.fit(train, config, topology)
            times.append(time.perf_counter() - started)
    out = _metrics(model, test, float(np.median(times)))
    out["fit_s_all"] = times
    return out


def _child(conn: Any, *args: Any) -> None:
    try:
        conn.send(_fit_and_validate(*args))
    except Exception as exc:  # noqa: BLE001 - reported as the row's outcome
        conn.send({"error": f"{type(exc).__name__}: {exc}"})
    finally:
        conn.close()


def _with_timeout(timeout_s: float, *args: Any) -> dict:
    """Run :func:`_fit_and_validate` in a forked child; stop it after ``timeout_s``."""
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(child, *args), daemon=True)
    started = time.perf_counter()
    proc.start()
    child.close()
    result = None
    if parent.poll(timeout_s):
        try:
            result = parent.recv()
        except EOFError:
            result = None
    proc.join(5.0)
    if proc.is_alive():
        proc.terminate()
        proc.join()
    if result is None:
        wall = time.perf_counter() - started
        if wall >= timeout_s:
            return {"skipped": f"stopped after the {timeout_s:g} s time limit"}
        return {"error": f"child process died (exit code {proc.exitcode})"}
    return result


def _warm_up() -> None:
    """One tiny fit first, so that no timed fit (or forked child) pays for lazy imports."""
    from rampnet.coordinator.identification.dataset import Dataset, Trajectory
    from rampnet.coordinator.identification.sindyc import SINDYcConfig, SINDYcModel

    rng = np.random.default_rng(0)
    traj = Trajectory(x=rng.uniform(5, 30, (12, 2)), u=rng.uniform(200, 1800, (11, 1)),
                      flow=np.full((12, 2), 1000.0), station_ids=("a", "b"), meter_ids=("m",),
                      interval_s=120.0, scenario="warm-up", controller="random",
                      seed=0)  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for config in (SINDYcConfig.study(), SINDYcConfig()):
            SINDYcModel.fit(Dataset((traj,)), config)


def _full_terms(n: int, m: int, degree: int) -> int:
    return math.comb(n + m + degree, degree)


def _row(name: str, model: str, settings: str, n: int, m: int, samples: int, out: dict) -> dict:
    return {"data": name, "model": model, "settings": settings, "stations": n, "meters": m,
            "samples": samples, **out}  # fmt: skip


def _run_loso(name: str, paths: list[Path], args: argparse.Namespace) -> list[dict]:
    """Every seed held out in turn; one row per model and settings, averaged over the folds."""
    from rampnet.coordinator.identification.dataset import load_dataset

    data = load_dataset(paths)
    folds = [_run_set(name, data, argparse.Namespace(**{**vars(args), "holdout": [seed]}))
             for seed in data.seeds]  # fmt: skip
    rows = []
    for group in zip(*folds, strict=True):
        done = [r for r in group if "fit_s" in r]
        row = {k: group[0][k] for k in ("data", "model", "settings", "stations", "meters")}
        row["folds"] = len(group)
        if len(done) < len(group):
            row["skipped"] = f"{len(group) - len(done)} of {len(group)} folds not fitted"
            rows.append(row)
            continue
        row["samples"] = float(np.mean([r["samples"] for r in done]))
        row["fit_s"] = float(np.mean([r["fit_s"] for r in done]))
        for key in ("rmse_1", "rmse_4", "rmse_7", "persistence_1", "persistence_4",
                    "persistence_7"):  # fmt: skip
            row[key] = float(np.mean([r[key] for r in done]))
        row["worst_skill_4"] = float(min(1 - r["rmse_4"] / r["persistence_4"] for r in done))
        row["n_accepted"] = sum(r["accepted"] for r in done)
        row["accepted"] = row["n_accepted"] == len(done)
        row["terms"] = done[0]["terms"]
        row["nonzero"] = round(float(np.mean([r["nonzero"] for r in done])))
        ratios = [r.get("local_over_full") for r in done if r.get("local_over_full")]
        if ratios:
            row["local_over_full"] = float(np.mean(ratios))
        rows.append(row)
    return rows


def _run_set(name: str, data: Any, args: argparse.Namespace) -> list[dict]:
    from rampnet.coordinator.identification.identify import choose_holdout
    from rampnet.coordinator.identification.sindyc import SINDYcConfig
    from rampnet.coordinator.identification.topology import topology_from_scenario
    from rampnet.networks import load_scenario

    held = choose_holdout(data.seeds, args.holdout)
    train, test = data.split_by_seed(held)
    topology = topology_from_scenario(load_scenario(args.scenario or data.scenarios[0]))
    n, m = len(data.station_ids), len(data.meter_ids)
    print(
        f"{name}: {n} stations, {m} meters; fit seeds {list(train.seeds)} ({train.n_pairs} "
        f"samples), held-out seeds {list(held)} ({test.n_pairs} samples)",
        file=sys.stderr,
    )
    configs = {"study": SINDYcConfig.study(), "tuned": SINDYcConfig()}
    rows = []
    for settings in args.configs:
        base = configs[settings]
        for library in ("local", "full"):
            changes = {"library": library}
            if args.neighbourhood is not None:
                changes["neighbourhood"] = args.neighbourhood
            config = SINDYcConfig(**{**base.to_dict(), **changes})
            label = f"sindyc-{library}" + (
                f"(k={config.neighbourhood})" if library == "local" else ""
            )
            if library == "full":
                mb = train.n_pairs * _full_terms(n, m, config.degree) * 8 / 1e6
                if args.full_max_mb and mb > args.full_max_mb:
                    out = {"skipped": f"library matrix {mb:.0f} MB > --full-max-mb "
                                      f"{args.full_max_mb:g}"}  # fmt: skip
                else:
                    out = _with_timeout(args.full_timeout, "sindyc", train, test, config,
                                        topology, args.repeat)  # fmt: skip
            else:
                out = _fit_and_validate("sindyc", train, test, config, topology, args.repeat)
            rows.append(_row(name, label, settings, n, m, train.n_pairs, out))
            _log(rows[-1])
    rows.append(_row(name, "dmdc", "-", n, m, train.n_pairs,
                     _fit_and_validate("dmdc", train, test, None, None, args.repeat)))  # fmt: skip
    _log(rows[-1])
    # local / full fit-time ratio per settings, from this run
    for settings in args.configs:
        times = {r["model"][:12]: r.get("fit_s") for r in rows if r["settings"] == settings}
        local, full = times.get("sindyc-local"), times.get("sindyc-full")
        for r in rows:
            if r["settings"] == settings and r["model"].startswith("sindyc-local"):
                r["local_over_full"] = local / full if local and full else None
    return rows


def _log(row: dict) -> None:
    if "fit_s" in row:
        verdict = "ACCEPTED" if row["accepted"] else "rejected: " + "; ".join(row["reasons"])
        text = (
            f"fit {row['fit_s']:8.2f} s  4-step {row['rmse_4']:.3g} vs "
            f"{row['persistence_4']:.3g} %  {verdict}"
        )
    else:
        text = row.get("skipped") or row.get("error", "?")
    print(f"  {row['data']:<14} {row['model']:<13} {row['settings']:<6} {text}", file=sys.stderr)


def _num(value: float | None) -> str:
    if value is None or not math.isfinite(value):
        return "∞"
    return f"{value:.2f}" if abs(value) < 1e4 else f"{value:.1e}"


def _verdict(row: dict) -> str:
    if "folds" in row:
        return f"{row['n_accepted']}/{row['folds']} folds"
    return "yes" if row["accepted"] else "no"


def _markdown(rows: list[dict]) -> str:
    head = ["data", "model", "settings", "fit (s)", "local/full fit time", "terms", "non-zeros",
            "RMSE 1/4/7 (%)", "persistence 1/4/7 (%)", "accepted"]  # fmt: skip
    lines = []
    for r in rows:
        if "fit_s" not in r:
            lines.append([r["data"], r["model"], r["settings"],
                          str(r.get("skipped") or r.get("error")), *[""] * 6])  # fmt: skip
            continue
        rmse = "/".join(_num(r[f"rmse_{h}"]) for h in (1, 4, 7))
        pers = "/".join(_num(r[f"persistence_{h}"]) for h in (1, 4, 7))
        ratio = r.get("local_over_full")
        lines.append([r["data"], r["model"], r["settings"], f"{r['fit_s']:.3g}",
                      f"{ratio:.3g}" if ratio else "", str(r["terms"] or "-"), str(r["nonzero"]),
                      rmse, pers, _verdict(r)])  # fmt: skip
    return tabulate(lines, head, tablefmt="github", disable_numparse=True)


def _holdout(text: str | None) -> Any:
    if text is None:
        return None
    if "." in text:
        return float(text)
    return [int(s) for s in text.split(",")]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", nargs="+", required=True, help="NAME=PATH[,PATH...] per set")
    parser.add_argument("--holdout", type=_holdout, default=None,
                        help="held-out seeds (comma-separated) or a fraction (e.g. 0.25); "
                             "default: the largest seed")  # fmt: skip
    parser.add_argument("--loso", action="store_true",
                        help="leave-one-seed-out: every seed held out in turn, rows averaged "
                             "over the folds (accepted: in every fold)")  # fmt: skip
    parser.add_argument("--scenario", help="scenario of the data (default: the data's own)")
    parser.add_argument(
        "--configs",
        default="study,tuned",
        help="comma-separated: study (the study's settings), tuned (defaults)",
    )
    parser.add_argument(
        "--neighbourhood",
        type=int,
        default=None,
        help="local library hops (default: the settings': study 1, tuned 2)",
    )
    parser.add_argument(
        "--full-timeout",
        type=float,
        default=900.0,
        help="stop a full-library fit after this many seconds",
    )
    parser.add_argument(
        "--full-max-mb",
        type=float,
        default=4000.0,
        help="skip a full-library fit whose library matrix exceeds this (MB)",
    )
    parser.add_argument(
        "--repeat",
        type=int,
        default=1,
        help="fit each model this many times; the median wall time is reported",
    )
    parser.add_argument("--blas-threads", type=int, default=1)
    parser.add_argument("--out", type=Path, help="JSON results file")
    args = parser.parse_args(argv)
    args.configs = [c.strip() for c in args.configs.split(",") if c.strip()]
    unknown = set(args.configs) - {"study", "tuned"}
    if unknown:
        parser.error(f"unknown --configs {sorted(unknown)}")

    from threadpoolctl import threadpool_limits

    _warm_up()

    rows: list[dict] = []
    with threadpool_limits(limits=args.blas_threads, user_api="blas"):
        for spec in args.data:
            name, sep, paths = spec.partition("=")
            if not sep:
                name, paths = Path(spec).name, spec
            files = [Path(p) for p in paths.split(",")]
            if args.loso:
                rows += _run_loso(name, files, args)
            else:
                from rampnet.coordinator.identification.dataset import load_dataset

                rows += _run_set(name, load_dataset(files), args)
    print(_markdown(rows))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        meta = {
            "python": platform.python_version(),
            "machine": platform.machine(),
            "cpus": multiprocessing.cpu_count(),
            "argv": sys.argv[1:] if argv is None else argv,
            "created_unix_s": time.time(),
        }
        args.out.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
