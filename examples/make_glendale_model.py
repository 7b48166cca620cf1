"""Regenerate the models rampnet ships for its own `glendale` network.

Runs ALINEA with a bounded pseudo-random dither on training seeds (disjoint from the evaluation
seeds 1–3 used in BENCHMARKS.md), then identifies, validates and saves a SINDYc and a DMDc model
with the project's default pipeline (threshold and rank cross-validated over the fitting seeds,
the ``--holdout`` seeds kept for validation) into ``networks/models/glendale_{sindyc,dmdc}.json``,
which ``rampnet launch --scenario glendale --controller sindyc-mpc`` uses when no model is
given. Nothing is copied unless the validation accepts both (the candidates stay in
``--work``)::

    python examples/make_glendale_model.py --dither 150 --jobs 2

The shipped models were made from recorded runs of seeds 101–110::

    python examples/make_glendale_model.py --data results/train_new/trajectories \
        --holdout 109,110

Each training run is 1.5 h of traffic (about 3–7 min of wall time on 2 cores).
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import networks
from coordinator.identification.identify import identify
from networks import load_scenario
from rampnet.compare import run_comparison
from rampnet.controllers import ControllerSpec


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", default="101,102,103,104,105,106,107,108,109,110",
                        help="training seeds")  # fmt: skip
    parser.add_argument("--holdout", help="held-out seeds, e.g. 109,110 (default: two largest)")
    parser.add_argument("--dither", type=float, default=150.0, help="dither amplitude (veh/h)")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--work", type=Path, default=Path("results/glendale_model"),
                        help="folder for the training runs and the fit reports")  # fmt: skip
    parser.add_argument("--data", type=Path, nargs="*",
                        help="reuse these training trajectories instead of running")  # fmt: skip
    args = parser.parse_args()
    scenario = load_scenario("glendale")
    data = args.data
    if not data:
        seeds = [int(s) for s in args.seeds.split(",")]
        run_comparison(scenario, [ControllerSpec.parse("alinea")], seeds, args.work / "training",
                       jobs=args.jobs, dither_veh_h=args.dither)  # fmt: skip
        data = [args.work / "training" / "trajectories"]
    holdout = [int(s) for s in args.holdout.split(",")] if args.holdout else None
    fitted = {}
    for kind in ("sindyc", "dmdc"):
        fitted[kind] = identify(data, args.work / f"glendale_{kind}.json", kind=kind,
                                scenario=scenario, holdout_seeds=holdout)  # fmt: skip
        print(fitted[kind].summary())
    rejected = [kind for kind, result in fitted.items() if not result.accepted]
    if rejected:
        print(f"REJECTED: {rejected}; nothing shipped (the candidates are in {args.work})")
        return 1
    networks.registry.MODELS_DIR.mkdir(parents=True, exist_ok=True)
    for kind, result in fitted.items():
        target = networks.registry.MODELS_DIR / f"glendale_{kind}.json"
        shutil.copyfile(result.model_path, target)
        print(f"{kind}: accepted -> {target}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
