"""Bundle recorded MPC states for the benchmarks: every (x(k), u(k-1)), k >= 1, of trajectories.

Writes a small ``.npz`` that :mod:`mpc_vs_ipopt` reads from the repository, so the benchmark needs
no results folder. Arrays: ``x0`` (S, n) occupancies (%), ``u_prev`` (S, m) the rates applied in
the step before (veh/h), ``seed`` and ``k`` (S,) where each state comes from, ``station_ids``,
``meter_ids``, and ``meta`` (JSON: scenario, controller, source files). The ids are checked
against the shipped models' (``networks/models``), so the states fit them.

Usage (the bundled file, from the glendale ALINEA + dither runs that made the shipped models;
seeds 109 and 110 were held out of their fit)::

    T=/work/results/train_new/trajectories
    python benchmarks/bundle_states.py $T/alinea_seed108.npz $T/alinea_seed109.npz \\
        $T/alinea_seed110.npz --out benchmarks/data/glendale_states.npz

With ``--run FOLDER`` the states come from a ``rampnet compare`` results folder instead (its
``timeseries.parquet``), with what the ramp-aware preset needs beside them: ``queue_veh`` (S, m)
the vehicles queued at each meter at the end of the interval (on the ramp plus waiting to be
inserted) and ``served_veh_h`` (S, m) the flow its meter served in it, as the coordinator
measures them (``preset_solve_time.py`` reads them the same way). Each row k holds the interval's
occupancies and the rates applied in it (``u_prev`` of the MPC solved after it). Every recorded
row from k = -1 on is kept in order, so a benchmark can replay the Planner's estimators (the
ramp demand) over the run; ``solve`` (S,) marks the rows to solve (``--solve-from``,
``--max-states`` per seed). ``--model`` checks the ids against a model file instead of the
shipped ones (corridor:100 ships none). The bundled ramp-state files::

    rampnet compare --scenario glendale --controllers alinea --seeds 109 --dither 150 \\
        --jobs 1 --out /tmp/glen109
    rampnet compare --scenario glendale --controllers alinea --seeds 110 --dither 150 \\
        --jobs 1 --out /tmp/glen110
    python benchmarks/bundle_states.py --run /tmp/glen109 /tmp/glen110 \\
        --out benchmarks/data/glendale_ramp_states.npz
    rampnet compare --scenario corridor:100 --controllers alinea --seeds 101,102 --dither 100 \\
        --jobs 1 --out /tmp/corr100
    rampnet identify --data /tmp/corr100 --library local --holdout 102 --threshold 2 \\
        --out /tmp/corr100_model/corridor100_sindyc.json
    python benchmarks/bundle_states.py --compact-model /tmp/corr100_model/corridor100_sindyc.json \\
        --out benchmarks/data/corridor100_sindyc.json
    python benchmarks/bundle_states.py --run /tmp/corr100 --seeds 102 \\
        --model benchmarks/data/corridor100_sindyc.json \\
        --out benchmarks/data/corridor100_states.npz

``--compact-model IN --out OUT`` writes a SINDYc model file without its all-zero feature columns
(a local-library fit of 100 stations keeps 1 571 candidate features of which a few are used: the
file shrinks from 1.6 MB to tens of KB) and checks that the written model predicts exactly what
the original does at random points of the box.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

DEFAULT_OUT = Path(__file__).parent / "data" / "glendale_states.npz"
KINDS = ("sindyc", "dmdc")


def _check_ids(stations: tuple[str, ...], meters: tuple[str, ...], scenario: str,
               model: Path | None) -> None:  # fmt: skip
    """Exit unless the ids are those of the shipped models of ``scenario`` (or of ``model``)."""
    from rampnet.coordinator.identification.model_io import read_model_file
    from rampnet.networks import bundled_model

    files = [model] if model is not None else [bundled_model(scenario, k) for k in KINDS]
    for path in files:
        if path is None:
            raise SystemExit(f"{scenario} ships no model: give --model")
        saved = read_model_file(path)
        if (tuple(saved.model.station_ids), tuple(saved.model.meter_ids)) != (stations, meters):
            raise SystemExit(f"the model {path} has other station / meter ids")


def bundle_run(folder: Path, seeds: list[int] | None, controller: str, solve_from: int,
               max_states: int) -> dict[str, np.ndarray]:  # fmt: skip
    """The arrays of a ``rampnet compare`` folder's run(s) (see the module docstring)."""
    import pandas as pd

    from rampnet import networks

    spec = json.loads((folder / "runs.json").read_text())["scenario_file"]
    scenario = networks.load_scenario(spec)
    ts = pd.read_parquet(folder / "timeseries.parquet")
    ts = ts[(ts["controller"] == controller) & (ts["k"] >= -1)]
    seeds = seeds or sorted(int(s) for s in ts["seed"].unique())
    per: dict[str, list[np.ndarray]] = {key: [] for key in
                                        ("x0", "u_prev", "queue_veh", "served_veh_h", "seed",
                                         "k", "solve")}  # fmt: skip
    for seed in seeds:
        run = ts[ts["seed"] == seed]
        if run.empty:
            raise SystemExit(f"no run of {controller!r} on seed {seed} in {folder}")

        def pivot(element: str, column: str, ids: tuple[str, ...], run: Any = run) -> np.ndarray:
            rows = run[run["element"] == element]
            return rows.pivot(index="k", columns="id", values=column)[list(ids)].to_numpy()

        meters = scenario.meter_ids
        ks = np.sort(run["k"].unique())
        occ = pivot("station", "occupancy_pct", scenario.station_ids)
        per["x0"].append(occ)
        per["u_prev"].append(pivot("meter", "rate_veh_h", meters))
        per["queue_veh"].append(pivot("meter", "queue_veh", meters)
                                + pivot("meter", "backlog_veh", meters))  # fmt: skip
        per["served_veh_h"].append(pivot("meter", "discharged_veh", meters) * 3600.0
                                   / scenario.control.interval_s)  # fmt: skip
        per["seed"].append(np.full(ks.size, seed))
        per["k"].append(ks)
        solve = ks >= solve_from
        if max_states:
            solve &= np.cumsum(solve) <= max_states
        per["solve"].append(solve)
    out = {key: np.concatenate(val) for key, val in per.items()}
    out["station_ids"] = np.array(scenario.station_ids)
    out["meter_ids"] = np.array(scenario.meter_ids)
    out["meta"] = np.array(json.dumps({
        "scenario": scenario.name, "controllers": [controller], "sources": [str(folder)],
        "seeds": seeds, "what": "every row k >= -1 of each run, in order; 'solve' marks the "
        f"states to solve (k >= {solve_from}, at most {max_states or 'all'} per seed)",
    }))  # fmt: skip
    return out


def compact_model(source: Path, out: Path) -> None:
    """Write ``source`` (a SINDYc model file) to ``out`` without its all-zero feature columns,
    compactly, and check the two predict the same (see the module docstring)."""
    from rampnet.coordinator.identification.model_io import load_model

    data = json.loads(source.read_text(encoding="utf-8"))
    body = data["sindyc"]
    coef = np.asarray(body["coefficients"], dtype=float)
    keep = np.flatnonzero(np.any(coef != 0.0, axis=0))
    body["coefficients"] = coef[:, keep].tolist()
    body["features"] = [body["features"][i] for i in keep]
    body["feature_names"] = [body["feature_names"][i] for i in keep]
    data.setdefault("fit_info", {})["compacted"] = (
        f"{coef.shape[1] - keep.size} all-zero feature columns of {coef.shape[1]} dropped "
        "by benchmarks/bundle_states.py --compact-model (same predictions)"
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(data, separators=(",", ":")) + "\n", encoding="utf-8")
    a, b = load_model(source), load_model(out)
    rng = np.random.default_rng(0)
    n, m = len(a.station_ids), len(a.meter_ids)
    for _ in range(20):
        x, u = rng.uniform(0.0, 60.0, n), rng.uniform(200.0, 1800.0, m)
        if not np.allclose(a.predict(x, u), b.predict(x, u), rtol=1e-12, atol=1e-12):
            raise SystemExit("the compacted model predicts otherwise: not written")
    print(f"wrote {out} ({out.stat().st_size} bytes; {keep.size} of {coef.shape[1]} features)")


def _has_seed(folder: Path, seed: int) -> bool:
    """Whether a compare folder holds a run of ``seed`` (its runs.json's seeds)."""
    return seed in json.loads((folder / "runs.json").read_text()).get("seeds", [])


def merge(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Several :func:`bundle_run` results as one (the same stations and meters)."""
    first = parts[0]
    for other in parts[1:]:
        for key in ("station_ids", "meter_ids"):
            if not np.array_equal(first[key], other[key]):
                raise SystemExit("the runs disagree on station / meter ids")
    out = {key: np.concatenate([p[key] for p in parts]) for key in first
           if key not in ("station_ids", "meter_ids", "meta")}  # fmt: skip
    metas = [json.loads(str(p["meta"])) for p in parts]
    meta = {**metas[0], "sources": [s for m in metas for s in m["sources"]],
            "seeds": [s for m in metas for s in m["seeds"]]}  # fmt: skip
    return {**out, "station_ids": first["station_ids"], "meter_ids": first["meter_ids"],
            "meta": np.array(json.dumps(meta))}  # fmt: skip


def main() -> None:
    from rampnet.coordinator.identification.dataset import load_trajectory

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trajectories", nargs="*", type=Path, help="trajectory .npz files")
    parser.add_argument("--scenario", default="glendale", help="whose shipped models to match")
    parser.add_argument("--run", type=Path, nargs="+", default=None,
                        help="rampnet compare folder(s) (with ramp queues) instead")  # fmt: skip
    parser.add_argument("--seeds", default="", help="--run: seeds to keep (default: all)")
    parser.add_argument("--controller", default="alinea", help="--run: the runs' controller")
    parser.add_argument("--solve-from", type=int, default=1, help="--run: first k to solve")
    parser.add_argument("--max-states", type=int, default=0,
                        help="--run: at most this many states to solve per seed")  # fmt: skip
    parser.add_argument(
        "--model",
        type=Path,
        default=None,
        help="check the ids against this model file (default: shipped ones)",
    )
    parser.add_argument(
        "--compact-model",
        type=Path,
        default=None,
        metavar="MODEL",
        help="write MODEL without its all-zero SINDYc features to --out",
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args()
    if args.compact_model is not None:
        compact_model(args.compact_model, args.out)
        return
    if args.run is not None:
        seeds = [int(s) for s in args.seeds.split(",") if s]
        parts = [bundle_run(folder, [s for s in seeds if _has_seed(folder, s)] or None,
                            args.controller, args.solve_from, args.max_states)
                 for folder in args.run]  # fmt: skip
        arrays = merge(parts)
        meta = json.loads(str(arrays["meta"]))
        _check_ids(tuple(arrays["station_ids"]), tuple(arrays["meter_ids"]), meta["scenario"],
                   args.model)  # fmt: skip
        args.out.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(args.out, **arrays)
        print(f"wrote {int(arrays['solve'].sum())} states to solve "
              f"({arrays['seed'].size} rows) to {args.out}")  # fmt: skip
        return
    if not args.trajectories:
        parser.error("give trajectory files or --run")
    trajs = [load_trajectory(p) for p in args.trajectories]
    ids = {(t.station_ids, t.meter_ids) for t in trajs}
    if len(ids) != 1:
        raise SystemExit(f"the trajectories disagree on station / meter ids: {sorted(ids)}")
    stations, meters = ids.pop()
    _check_ids(stations, meters, args.scenario, args.model)
    x0, u_prev, seed, k = [], [], [], []
    for t in trajs:
        steps = np.arange(1, t.x.shape[0])
        x0.append(t.x[steps])
        u_prev.append(t.u[steps - 1])
        seed.append(np.full(steps.size, t.seed))
        k.append(steps)
    meta = {
        "scenario": trajs[0].scenario,
        "controllers": sorted({t.controller for t in trajs}),
        "sources": [Path(str(t.source)).name for t in trajs],
        "what": "every (x(k), u(k-1)), k >= 1, of each trajectory",
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        args.out,
        x0=np.concatenate(x0),
        u_prev=np.concatenate(u_prev),
        seed=np.concatenate(seed),
        k=np.concatenate(k),
        station_ids=np.array(stations),
        meter_ids=np.array(meters),
        meta=np.array(json.dumps(meta)),
    )
    print(f"wrote {sum(a.shape[0] for a in x0)} states to {args.out}")


if __name__ == "__main__":
    main()
