"""``rampnet recipe``: regenerate the models rampnet ships for a bundled network (issue 26).

Runs ALINEA with a bounded pseudo-random dither on training seeds (disjoint from the evaluation
seeds 1–3 used in BENCHMARKS.md), then identifies, validates and saves a SINDYc and a DMDc model
with the project's default pipeline (threshold and rank cross-validated over the fitting seeds,
the ``--holdout`` seeds kept for validation) into ``OUT/<scenario>_{sindyc,dmdc}.json``. Shipped
(the default, ``--ship``), they are copied into the bundled models folder
(``networks/models/<scenario>_{sindyc,dmdc}.json``, :data:`rampnet.networks.registry.MODELS_DIR`),
which ``rampnet launch --scenario glendale --controller sindyc-mpc`` uses when no model is given.
Nothing is copied unless the validation accepts both (the candidates stay in ``--out``)::

    rampnet recipe --dither 150 --jobs 2

The shipped glendale models were made from recorded runs of seeds 101–110::

    rampnet recipe --data results/train_new/trajectories --holdout 109,110

``python examples/make_glendale_model.py`` with the same options is the same program, with the
same defaults (glendale, seeds 101–110, dither 150 veh/h, 2 jobs, ``results/glendale_model``,
shipped). The shipped models' runs had the meters dark through the burn-in: ``--scenario
glendale:dark`` runs them so again (``glendale`` itself now has the study's start).

Each glendale training run is 1.5 h of traffic (about 3–7 min of wall time on 2 cores). The
training runs leave in ``OUT/training`` what ``rampnet compare`` writes for its runs: each run's
file (``runs/``), (x, u) trajectory (``trajectories/``, what the models are identified from) and
SUMO outputs (``sumo/``), and the result tables and plots of all of them.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from rampnet.common.argtypes import nonnegative_veh_h, seed_list
from rampnet.common.errors import ConfigError, RampnetError

if TYPE_CHECKING:
    from rampnet.common.scenario import Scenario
    from rampnet.coordinator.identification.identify import IdentifyResult

__all__ = [
    "DEFAULT_DITHER_VEH_H",
    "DEFAULT_SEEDS",
    "KINDS",
    "RECIPE_HELP",
    "RecipeOutput",
    "add_recipe_arguments",
    "main",
    "make_models",
    "recipe",
    "training_runs",
]

#: What ``rampnet recipe`` does (its help line).
RECIPE_HELP = (
    "make the models rampnet ships for a network: ALINEA training runs with dither, then a "
    "SINDYc and a DMDc model identified and validated, copied into the bundled models folder "
    "when both are accepted"
)
#: The training seeds of the shipped models (disjoint from the evaluation seeds).
DEFAULT_SEEDS: tuple[int, ...] = tuple(range(101, 111))
#: The dither of the training runs of the shipped models (veh/h).
DEFAULT_DITHER_VEH_H = 150.0
#: The model kinds a recipe makes, in the order it makes them.
KINDS: tuple[str, ...] = ("sindyc", "dmdc")


@dataclass(frozen=True)
class RecipeOutput:
    """What :func:`make_models` made.

    Attributes
    ----------
    out : Path
        The folder of the training runs, the candidate models and their fit reports.
    fitted : dict of str to IdentifyResult
        The identification of each kind (``sindyc``, ``dmdc``).
    shipped : dict of str to Path
        Where each accepted model was copied in the bundled models folder (empty when not
        shipped, or when a model was rejected).
    """

    out: Path
    fitted: dict[str, IdentifyResult]
    shipped: dict[str, Path] = field(default_factory=dict)

    @property
    def rejected(self) -> list[str]:
        """The kinds whose validation rejected the model."""
        return [kind for kind, result in self.fitted.items() if not result.accepted]


def training_runs(
    scenario: Scenario,
    seeds: Sequence[int],
    out: Path,
    *,
    dither_veh_h: float = DEFAULT_DITHER_VEH_H,
    jobs: int = 1,
    progress: bool = True,
) -> Path:
    """Run ALINEA with dither on every seed, ``jobs`` at once, and write the runs into ``out``.

    The runs are a comparison of ALINEA alone (:func:`rampnet.compare.run_comparison`): each
    run's file (``out/runs/``), its (x, u) trajectory with the commanded rates as u
    (``out/trajectories/``) and SUMO's outputs (``out/sumo/``), then the result tables and plots.

    Parameters
    ----------
    scenario : Scenario
    seeds : sequence of int
        SUMO seeds of the training runs.
    out : Path
        The training folder (created).
    dither_veh_h : float
        Amplitude of the uniform pseudo-random offset added to every rate (veh/h).
    jobs : int
        Runs at once (worker processes), >= 1.
    progress : bool
        Show a progress bar over the runs.

    Returns
    -------
    Path
        The trajectories folder, ``out/trajectories``.

    Raises
    ------
    ConfigError
        If ``jobs`` < 1 or the scenario does not fit its network (before ``out`` is created).
    RunsFailedError
        If a run failed (a SimulationError, one line per failed run; the finished runs are
        written).
    """
    from rampnet.compare import run_comparison
    from rampnet.control.specs import ControllerSpec

    if jobs < 1:
        raise ConfigError(f"--jobs must be >= 1, got {jobs}")
    run_comparison(scenario, [ControllerSpec.parse("alinea")], seeds, out, jobs=jobs,
                   dither_veh_h=dither_veh_h, progress=progress)  # fmt: skip
    return out / "trajectories"


def make_models(
    scenario: Scenario,
    out: Path,
    *,
    seeds: Sequence[int] = DEFAULT_SEEDS,
    holdout: Sequence[int] | None = None,
    dither_veh_h: float = DEFAULT_DITHER_VEH_H,
    jobs: int = 2,
    data: Sequence[Path] | None = None,
    ship: bool = True,
    progress: bool = True,
) -> RecipeOutput:
    """The recipe: training runs (unless ``data`` is given), one model of each kind identified
    and validated, and, with ``ship`` and both accepted, copied into the bundled models folder.

    Parameters
    ----------
    scenario : Scenario
    out : Path
        Folder of the training runs (``out/training``), the candidate models
        (``out/<scenario>_<kind>.json``, a rejected one as ``.rejected.json``) and their reports.
    seeds : sequence of int
        SUMO seeds of the training runs.
    holdout : sequence of int, optional
        Seeds kept for validation (default: the two largest,
        :func:`~rampnet.coordinator.identification.identify.choose_holdout`).
    dither_veh_h : float
        Dither amplitude of the training runs (veh/h).
    jobs : int
        Training runs at once (worker processes).
    data : sequence of Path, optional
        Identify from these trajectory files or folders instead of running (``seeds``,
        ``dither_veh_h`` and ``jobs`` are then unused).
    ship : bool
        Copy the models into :data:`rampnet.networks.registry.MODELS_DIR` as
        ``<scenario>_<kind>.json`` when every one was accepted.
    progress : bool
        Show a progress bar over the training runs.

    Returns
    -------
    RecipeOutput
    """
    from rampnet.coordinator.identification.identify import identify
    from rampnet.networks import registry

    if not data:
        training = out / "training"
        data = [training_runs(scenario, seeds, training, dither_veh_h=dither_veh_h, jobs=jobs,
                              progress=progress)]  # fmt: skip
    fitted = {
        kind: identify(
            list(data),
            out / f"{scenario.name}_{kind}.json",
            kind=kind,
            scenario=scenario,
            holdout_seeds=holdout,
        )
        for kind in KINDS
    }
    shipped: dict[str, Path] = {}
    if ship and all(result.accepted for result in fitted.values()):
        registry.MODELS_DIR.mkdir(parents=True, exist_ok=True)
        for kind, result in fitted.items():
            shipped[kind] = registry.MODELS_DIR / f"{scenario.name}_{kind}.json"
            shutil.copyfile(result.model_path, shipped[kind])
    return RecipeOutput(out, fitted, shipped)


def add_recipe_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add ``rampnet recipe``'s options to ``parser``; return it.

    Parameters
    ----------
    parser : ArgumentParser
        ``rampnet recipe``'s subparser or the example script's parser.
    """
    parser.add_argument("--scenario", default="glendale",
                        help="the network to make models for: a bundled scenario or a scenario "
                        ".toml file")  # fmt: skip
    parser.add_argument("--seeds", type=seed_list, default=list(DEFAULT_SEEDS),
                        help="training seeds")  # fmt: skip
    parser.add_argument("--holdout", type=seed_list,
                        help="held-out seeds, e.g. 109,110 (default: two largest)")  # fmt: skip
    parser.add_argument("--dither", type=nonnegative_veh_h, default=DEFAULT_DITHER_VEH_H,
                        help="dither amplitude (veh/h)")  # fmt: skip
    parser.add_argument("--jobs", type=int, default=2, help="training runs at once")
    parser.add_argument("--out", "--work", dest="out", type=Path,
                        help="folder for the training runs, the candidate models and the fit "
                        "reports (default: results/<scenario>_model)")  # fmt: skip
    parser.add_argument("--data", type=Path, nargs="*",
                        help="reuse these training trajectories instead of running (default: "
                        "run them)")  # fmt: skip
    parser.add_argument("--ship", action=argparse.BooleanOptionalAction, default=True,
                        help="copy the models, when both are accepted, into the bundled models "
                        "folder (networks/models/<scenario>_<kind>.json), which an MPC without "
                        "a model file uses; --no-ship leaves them in --out (default: "
                        "--ship)")  # fmt: skip
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def recipe(args: argparse.Namespace) -> int:
    """Run the recipe with the flags ``args`` and print what it made.

    Parameters
    ----------
    args : Namespace
        The flags of :func:`add_recipe_arguments`.

    Returns
    -------
    int
        0 when every model was accepted (and shipped with ``--ship``), 1 when one was rejected
        (nothing shipped; the candidates stay in ``--out``).
    """
    from rampnet.networks import load_scenario

    scenario = load_scenario(args.scenario)
    out = args.out or Path("results") / f"{scenario.name.replace(':', '_')}_model"
    made = make_models(
        scenario, out, seeds=args.seeds, holdout=args.holdout, dither_veh_h=args.dither,
        jobs=args.jobs, data=args.data, ship=args.ship, progress=not args.no_progress,
    )  # fmt: skip
    for result in made.fitted.values():
        print(result.summary())
    if made.rejected:
        print(f"REJECTED: {made.rejected}; nothing shipped (the candidates are in {out})")
        return 1
    for kind, result in made.fitted.items():
        where = made.shipped.get(kind)
        print(f"{kind}: accepted -> {where}" if where else
              f"{kind}: accepted: {result.model_path} (not shipped)")  # fmt: skip
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``examples/make_glendale_model.py``: ``rampnet recipe`` with its own parser.

    Parameters
    ----------
    argv : sequence of str, optional
        The options (default: the command line).

    Returns
    -------
    int
        :func:`recipe`'s exit code, or 2 after printing a rampnet error as ``rampnet`` does.
    """
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    args = add_recipe_arguments(parser).parse_args(argv)
    try:
        return recipe(args)
    except RampnetError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
