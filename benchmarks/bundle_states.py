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
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

DEFAULT_OUT = Path(__file__).parent / "data" / "glendale_states.npz"


def main() -> None:
    from rampnet.coordinator.identification.dataset import load_trajectory
    from rampnet.coordinator.identification.model_io import read_model_file
    from rampnet.networks import bundled_model

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trajectories", nargs="+", type=Path, help="trajectory .npz files")
    parser.add_argument("--scenario", default="glendale", help="whose shipped models to match")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args()
    trajs = [load_trajectory(p) for p in args.trajectories]
    ids = {(t.station_ids, t.meter_ids) for t in trajs}
    if len(ids) != 1:
        raise SystemExit(f"the trajectories disagree on station / meter ids: {sorted(ids)}")
    stations, meters = ids.pop()
    for kind in ("sindyc", "dmdc"):
        saved = read_model_file(bundled_model(args.scenario, kind))
        if (tuple(saved.model.station_ids), tuple(saved.model.meter_ids)) != (stations, meters):
            raise SystemExit(f"the shipped {kind} model of {args.scenario} has other ids")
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
