"""The served-flow trajectories of a results folder's runs, for a model identified on served flows.

``rampnet compare`` and ``rampnet learn`` write each run's identification trajectory with the
input they were asked for (``--train-input`` / ``--input``, default the commanded rates). The run
records (``runs/*.json``) keep every interval's discharged vehicles, so the same runs give the
served-flow trajectory too (:func:`rampnet.results.folder.recorded_trajectory`): u =
discharged_veh · 3600 / T (veh/h), from the last burn-in interval on. This script writes those
into ``OUT/trajectories/`` so that ``rampnet identify --data OUT`` fits the served-flow model on
the very runs the rate model was fitted on::

    python benchmarks/served_trajectories.py results/learn/glendale_learn_sindyc/round_0 \\
        --out results/learn/glendale_served_round0
    rampnet identify --data results/learn/glendale_served_round0 \\
        --out results/learn/glendale_served_round0/models/sindyc_served.json
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rampnet.common.errors import RampnetError
from rampnet.coordinator.identification.dataset import save_trajectory
from rampnet.results.folder import recorded_trajectory
from rampnet.results.run_records import run_stem


def served_trajectories(folder: Path, out: Path) -> list[Path]:
    """Write the served-flow trajectory of every run in ``folder/runs`` to ``out/trajectories``.

    Raises
    ------
    RampnetError
        If the folder has no run records, or a record's scenario file is gone and its scenario
        is not a bundled one.
    """
    records = sorted((folder / "runs").glob("*.json"))
    if not records:
        raise RampnetError(f"{folder}: no run records in runs/")
    written = []
    for path in records:
        trajectory = recorded_trajectory(path, "served")
        target = out / "trajectories" / f"{run_stem(trajectory.controller, trajectory.seed)}.npz"
        target.parent.mkdir(parents=True, exist_ok=True)
        written.append(save_trajectory(trajectory, target))
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", type=Path, help="a rampnet compare (or learn round) folder")
    parser.add_argument("--out", type=Path, required=True, help="folder for trajectories/")
    args = parser.parse_args(argv)
    written = served_trajectories(args.folder, args.out)
    print(f"{len(written)} served-flow trajectories written to {args.out / 'trajectories'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
