"""``rampnet learn``: identification on the controller's own plans, in offline rounds (issue 24).

A model identified from ALINEA runs has seen the traffic ALINEA makes, not the traffic the MPC
makes with it. Learning rounds close that gap offline, on training seeds:

* round 0 is today's recipe (:mod:`rampnet.train.recipe`): ALINEA with dither on the round-0 seeds
  (default 101–105 fitted, 106–107 held out), or the ALINEA runs of an existing results folder
  (``--round0 FOLDER``, e.g. what ``rampnet recipe`` or ``rampnet compare --dither`` wrote);
* round k >= 1 runs the MPC (``sindyc-mpc`` or ``dmd-mpc``, preset ``rampnet`` or ``study``) on
  round k-1's model, with the episode runner's dither around its plans, on fresh seeds:
  ``seed_base + 10 (k-1) + 1 .. + n_fit`` fitted and the next ``n_holdout`` held out (default
  301–305 and 306–307 for round 1, 311–315 and 316–317 for round 2, ...);
* after every round, the data of all rounds so far is pooled (every round's fitting runs, and
  round 0's held-out runs and the latest round's, held out), each round's runs weighted
  (``equal``, ``decay:G``: round j's weight G**(k-j) in round k's fit, or one weight per round),
  and the model is refitted with those per-sample weights and validated
  (:func:`rampnet.coordinator.identification.identify.identify`) on the held-out runs of the latest
  round and of ALINEA; the previous round's model is validated on the latest held-out runs too;
* the loop stops at the round budget (``--rounds R``: rounds 0 .. R-1) or when the new model's
  held-out N-step error (open-loop rollouts over the validation's longest horizon on the
  latest round's held-out runs) is no lower than the previous model's on the same runs
  (:func:`stop_reason`);
* ``model.json`` is the best round's model: of the rounds' models its validation accepted, the
  one with the lowest N-step error on the latest round's held-out runs (:func:`choose_round`).

Every model file records its lineage (``provenance.lineage``, one entry per round with its
seeds, controller, dither, input kind, weight, results folder and validation figures;
:mod:`rampnet.report.lineage` renders it). Written under ``OUT``: ``round_<k>/`` (the
``rampnet compare`` folder of round k's runs), ``models/round_<k>.json`` (with the validation
report and figure beside it; a rejected model as ``round_<k>.rejected.json``), ``learn.json``
(every round's figures, where the loop stopped and why, the chosen round and why; rewritten
after every round, so ``--resume`` reuses the finished ones), ``learn.md`` (the same as a table)
and ``model.json`` (``model.rejected.json`` if no round's model was accepted)::

    rampnet learn --scenario glendale --kind sindyc --rounds 3 --out results/glendale_learn
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rampnet.common.argtypes import nonnegative_veh_h, seed, seed_list
from rampnet.common.checks import config_integer, config_nonnegative, config_positive
from rampnet.common.errors import ConfigError, DatasetError
from rampnet.train.recipe import DEFAULT_DITHER_VEH_H

if TYPE_CHECKING:
    from rampnet.common.scenario import Scenario
    from rampnet.coordinator.identification.dataset import Trajectory
    from rampnet.coordinator.identification.validation import ValidationReport

__all__ = [
    "CONTROLLERS",
    "LEARN_HELP",
    "HeldOutErrors",
    "LearnConfig",
    "LearnOutput",
    "RoundRecord",
    "RoundWeights",
    "add_learn_arguments",
    "choose_round",
    "learn_command",
    "run_learning",
    "stop_reason",
]

#: What ``rampnet learn`` does (its help line).
LEARN_HELP = (
    "learn a model in rounds: ALINEA runs with dither (round 0), then the MPC on the previous "
    "round's model with dither around its plans on fresh training seeds, the pooled data of "
    "all rounds refitted with a weight per round and validated on held-out runs of the latest "
    "round and of ALINEA, until the round budget or until the held-out error stops improving"
)
#: The MPC controller of each model kind.
CONTROLLERS: dict[str, str] = {"sindyc": "sindyc-mpc", "dmdc": "dmd-mpc"}
_INPUTS = ("rate", "served")
_PRESETS = ("rampnet", "study")
#: Seeds a round k >= 1 may use: seed_base + 10 (k-1) + 1 .. + 10.
_SEEDS_PER_ROUND = 10
_ALINEA = "alinea"


@dataclass(frozen=True)
class RoundWeights:
    """The weight of each round's runs in a pooled fit.

    Attributes
    ----------
    mode : {"equal", "decay", "list"}
        ``equal``: every round 1; ``decay``: round j's runs weigh ``gamma ** (k - j)`` in round
        k's fit; ``list``: round j's runs weigh ``values[j]`` in every fit.
    gamma : float
        The decay factor G (> 0; ``decay`` only).
    values : tuple of float
        One weight (> 0) per round, round 0 first (``list`` only).
    """

    mode: str = "equal"
    gamma: float = 1.0
    values: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.mode not in ("equal", "decay", "list"):
            raise ConfigError(
                f"round weights must be equal, decay:G or a comma list, got mode {self.mode!r}"
            )
        object.__setattr__(self, "gamma", config_positive("RoundWeights", "gamma", self.gamma))
        values = tuple(config_positive("RoundWeights", "values", v) for v in self.values)
        if (self.mode == "list") != bool(values):
            raise ConfigError("round weights: a comma list needs one weight per round")
        object.__setattr__(self, "values", values)

    @classmethod
    def parse(cls, text: str) -> RoundWeights:
        """``equal``, ``decay:G`` (G > 0) or a comma list of weights > 0 (``1,0.5,0.25``).

        Raises
        ------
        ConfigError
            For anything else, naming the text.
        """
        text = str(text).strip()
        if text == "equal":
            return cls()
        try:
            if text.startswith("decay:"):
                return cls("decay", gamma=float(text.partition(":")[2]))
            return cls("list", values=tuple(float(p) for p in text.split(",") if p.strip()))
        except (ValueError, ConfigError):
            raise ConfigError(
                f"--round-weights must be equal, decay:G with G > 0 or a comma list of weights "
                f"> 0 (one per round, round 0 first), got {text!r}"
            ) from None

    def weight(self, j: int, k: int) -> float:
        """The weight of round j's runs in round k's fit (j <= k)."""
        if self.mode == "decay":
            return float(self.gamma ** (k - j))
        if self.mode == "list":
            return self.values[j]
        return 1.0

    @property
    def label(self) -> str:
        """The setting as ``--round-weights`` takes it."""
        if self.mode == "decay":
            return f"decay:{self.gamma:g}"
        if self.mode == "list":
            return ",".join(f"{v:g}" for v in self.values)
        return "equal"


def _seeds(owner: str, name: str, values: Sequence[int]) -> tuple[int, ...]:
    seeds = tuple(config_integer(owner, name, s) for s in values)
    if not seeds or len(set(seeds)) != len(seeds):
        raise ConfigError(f"{owner}.{name} must be distinct seeds, got {list(values)!r}")
    return seeds


@dataclass(frozen=True)
class LearnConfig:
    """The settings of ``rampnet learn``.

    Attributes
    ----------
    kind : {"sindyc", "dmdc"}
        The model identified; its MPC (``sindyc-mpc`` or ``dmd-mpc``) runs rounds k >= 1.
    input_kind : {"rate", "served"}
        What the models are identified on: the commanded rates or the served flows (veh/h;
        the trajectories' ``input_kind``, as ``rampnet compare --train-input``).
    rounds : int
        The round budget R >= 1: rounds 0 .. R-1 (R = 1: round 0 only).
    preset : {"rampnet", "study"}
        The MPC preset of rounds k >= 1.
    dither_veh_h : float
        Dither of the MPC runs around their plans (veh/h, >= 0; the episode runner's).
    round0_dither_veh_h : float
        Dither of round 0's ALINEA runs (veh/h, >= 0; the recipe's 150 by default).
    seed_base : int
        Round k >= 1 uses seeds ``seed_base + 10 (k-1) + 1 ..``.
    n_fit, n_holdout : int
        Seeds fitted on (>= 1) and held out (>= 1) in each round k >= 1; n_fit + n_holdout <= 10.
    round0_fit_seeds, round0_holdout_seeds : tuple of int
        Round 0's seeds when it is run (fitted on, held out).
    round_weights : RoundWeights or str
        The weight of each round's runs in the pooled fit (a string is parsed,
        :meth:`RoundWeights.parse`); a list needs ``rounds`` weights.
    min_improvement : float
        The new model must lower the previous model's held-out N-step error by this fraction,
        in [0, 1), for the loop to go on (0: any decrease).
    jobs : int
        Runs at once (worker processes), >= 1.
    allow_rejected : bool
        Run the MPC on a model its validation rejected (else such a round is an error).

    Raises
    ------
    ConfigError
        On any value out of range, an unknown kind, input kind or preset, overlapping seeds, or
        a weight list of another length than ``rounds``.
    """

    kind: str = "sindyc"
    input_kind: str = "rate"
    rounds: int = 3
    preset: str = "rampnet"
    dither_veh_h: float = 100.0
    round0_dither_veh_h: float = DEFAULT_DITHER_VEH_H
    seed_base: int = 300
    n_fit: int = 5
    n_holdout: int = 2
    round0_fit_seeds: tuple[int, ...] = (101, 102, 103, 104, 105)
    round0_holdout_seeds: tuple[int, ...] = (106, 107)
    round_weights: RoundWeights | str = "equal"
    min_improvement: float = 0.0
    jobs: int = 2
    allow_rejected: bool = False

    def __post_init__(self) -> None:
        owner = "LearnConfig"
        if self.kind not in CONTROLLERS:
            raise ConfigError(f"unknown model kind {self.kind!r}; choose from {list(CONTROLLERS)}")
        if self.input_kind not in _INPUTS:
            raise ConfigError(
                f"unknown input kind {self.input_kind!r}; choose from {list(_INPUTS)}"
            )
        if self.preset not in _PRESETS:
            raise ConfigError(f"unknown MPC preset {self.preset!r}; choose from {list(_PRESETS)}")
        if isinstance(self.rounds, bool) or not isinstance(self.rounds, int) or self.rounds < 1:
            raise ConfigError(
                f"--rounds must be an integer >= 1 (round 0, the ALINEA round, counts), got "
                f"{self.rounds!r}"
            )
        for name in ("dither_veh_h", "round0_dither_veh_h"):
            object.__setattr__(self, name, config_nonnegative(owner, name, getattr(self, name)))
        for name, low in (("seed_base", 0), ("n_fit", 1), ("n_holdout", 1), ("jobs", 1)):
            object.__setattr__(
                self, name, config_integer(owner, name, getattr(self, name), low=low)
            )
        if self.n_fit + self.n_holdout > _SEEDS_PER_ROUND:
            raise ConfigError(
                f"n_fit + n_holdout must be <= {_SEEDS_PER_ROUND} (a round's seeds), got "
                f"{self.n_fit} + {self.n_holdout}"
            )
        fit0 = _seeds(owner, "round0_fit_seeds", self.round0_fit_seeds)
        held0 = _seeds(owner, "round0_holdout_seeds", self.round0_holdout_seeds)
        if set(fit0) & set(held0):
            raise ConfigError(f"round 0's seeds {sorted(set(fit0) & set(held0))} are both fitted "
                              "on and held out")  # fmt: skip
        object.__setattr__(self, "round0_fit_seeds", fit0)
        object.__setattr__(self, "round0_holdout_seeds", held0)
        overlap = sorted(set(fit0 + held0) & set(self.mpc_seeds()))
        if overlap:
            raise ConfigError(f"round 0's seeds {overlap} are also seeds of the MPC rounds "
                              f"(seed_base {self.seed_base})")  # fmt: skip
        weights = self.round_weights
        if isinstance(weights, str):
            weights = RoundWeights.parse(weights)
        if not isinstance(weights, RoundWeights):
            raise ConfigError(f"round_weights must be a RoundWeights or a string, got {weights!r}")
        if weights.mode == "list" and len(weights.values) != self.rounds:
            raise ConfigError(f"--round-weights lists {len(weights.values)} weights for "
                              f"{self.rounds} rounds (one per round, round 0 first)")  # fmt: skip
        object.__setattr__(self, "round_weights", weights)
        if not 0.0 <= config_nonnegative(owner, "min_improvement", self.min_improvement) < 1.0:
            raise ConfigError(f"min_improvement must be in [0, 1), got {self.min_improvement!r}")
        if not isinstance(self.allow_rejected, bool):
            raise ConfigError(f"allow_rejected must be true or false, got {self.allow_rejected!r}")

    @property
    def weights(self) -> RoundWeights:
        """:attr:`round_weights`, parsed."""
        assert isinstance(self.round_weights, RoundWeights)  # __post_init__ parsed it
        return self.round_weights

    @property
    def controller(self) -> str:
        """The MPC of rounds k >= 1 (``sindyc-mpc`` or ``dmd-mpc``)."""
        return CONTROLLERS[self.kind]

    def round_seeds(self, k: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """(fitted, held-out) seeds of round k (round 0: the configured ones)."""
        if k == 0:
            return self.round0_fit_seeds, self.round0_holdout_seeds
        first = self.seed_base + _SEEDS_PER_ROUND * (k - 1) + 1
        seeds = tuple(range(first, first + self.n_fit + self.n_holdout))
        return seeds[: self.n_fit], seeds[self.n_fit :]

    def mpc_seeds(self) -> tuple[int, ...]:
        """Every seed the MPC rounds 1 .. R-1 may use."""
        return tuple(s for k in range(1, self.rounds) for part in self.round_seeds(k) for s in part)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready settings (``round_weights`` as its label)."""
        data = dataclasses.asdict(self)
        data["round_weights"] = self.weights.label
        data["round0_fit_seeds"] = list(self.round0_fit_seeds)
        data["round0_holdout_seeds"] = list(self.round0_holdout_seeds)
        return data


@dataclass(frozen=True)
class HeldOutErrors:
    """A model's validation figures on one set of held-out runs.

    Attributes
    ----------
    horizon : int
        N, the validation's longest horizon (control steps).
    one_step_pct, n_step_pct : float
        The model's 1-step and N-step open-loop rollout RMSE, mean over stations (%; inf when
        the rollouts were not finite).
    persistence_one_step_pct, persistence_n_step_pct : float
        Persistence's, x(k+l) = x(k), on the same windows (%).
    accepted : bool
        Whether the validation on these runs alone accepts the model.
    seeds : tuple of int
        The held-out runs' seeds.
    """

    horizon: int
    one_step_pct: float
    n_step_pct: float
    persistence_one_step_pct: float
    persistence_n_step_pct: float
    accepted: bool
    seeds: tuple[int, ...]

    @classmethod
    def from_report(cls, report: ValidationReport, seeds: Sequence[int]) -> HeldOutErrors:
        """The figures of a report of
        :func:`~rampnet.coordinator.identification.validation.validate` on the runs of ``seeds``."""
        n = max(report.horizons)

        def finite(value: float) -> float:
            return value if math.isfinite(value) else math.inf

        return cls(
            horizon=n,
            one_step_pct=finite(report.mean_rmse(min(report.horizons))),
            n_step_pct=finite(report.mean_rmse(n)),
            persistence_one_step_pct=report.mean_persistence(min(report.horizons)),
            persistence_n_step_pct=report.mean_persistence(n),
            accepted=report.accepted,
            seeds=tuple(sorted(seeds)),
        )

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data["seeds"] = list(self.seeds)
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in data.items()}  # fmt: skip

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> HeldOutErrors:
        """Inverse of :meth:`to_dict` (None errors read as inf)."""

        def number(key: str) -> float:
            value = data.get(key)
            return math.inf if value is None else float(value)

        return cls(int(data["horizon"]), number("one_step_pct"), number("n_step_pct"),
                   number("persistence_one_step_pct"), number("persistence_n_step_pct"),
                   bool(data["accepted"]), tuple(int(s) for s in data["seeds"]))  # fmt: skip


@dataclass(frozen=True)
class RoundRecord:
    """One finished round.

    Attributes
    ----------
    round : int
    controller : str
        The label of the controller its runs used (``alinea`` or the MPC on round k-1's model).
    dither_veh_h : float or None
        The runs' dither (veh/h; None for a reused round-0 folder whose runs differ in it).
    input_kind : {"rate", "served"}
    results_folder : Path
        The ``rampnet compare`` folder of its runs (or the reused ``--round0`` folder).
    fit_seeds, holdout_seeds : tuple of int
    fit_files, holdout_files : tuple of Path
        The trajectory files of those seeds.
    model : Path
        The model fitted after the round (``models/round_<k>.json`` or ``.rejected.json``).
    accepted : bool
        Its validation's verdict (on the latest and ALINEA held-out runs together).
    weights : dict of int to float
        The weight of each round's runs in this round's fit.
    holdout : HeldOutErrors
        The model on this round's held-out runs.
    alinea_holdout : HeldOutErrors
        The model on round 0's held-out (ALINEA) runs.
    previous_holdout : HeldOutErrors or None
        Round k-1's model on this round's held-out runs (None for round 0).
    """

    round: int
    controller: str
    dither_veh_h: float | None
    input_kind: str
    results_folder: Path
    fit_seeds: tuple[int, ...]
    holdout_seeds: tuple[int, ...]
    fit_files: tuple[Path, ...]
    holdout_files: tuple[Path, ...]
    model: Path
    accepted: bool
    weights: dict[int, float]
    holdout: HeldOutErrors
    alinea_holdout: HeldOutErrors
    previous_holdout: HeldOutErrors | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (paths as strings)."""
        return {
            "round": self.round,
            "controller": self.controller,
            "dither_veh_h": self.dither_veh_h,
            "input_kind": self.input_kind,
            "results_folder": str(self.results_folder),
            "fit_seeds": list(self.fit_seeds),
            "holdout_seeds": list(self.holdout_seeds),
            "fit_files": [str(p) for p in self.fit_files],
            "holdout_files": [str(p) for p in self.holdout_files],
            "model": str(self.model),
            "accepted": self.accepted,
            "weights": {str(j): w for j, w in self.weights.items()},
            "holdout": self.holdout.to_dict(),
            "alinea_holdout": self.alinea_holdout.to_dict(),
            "previous_holdout": None if self.previous_holdout is None
            else self.previous_holdout.to_dict(),
        }  # fmt: skip

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RoundRecord:
        """Inverse of :meth:`to_dict`."""
        previous = data.get("previous_holdout")
        return cls(
            round=int(data["round"]),
            controller=str(data["controller"]),
            dither_veh_h=None if data["dither_veh_h"] is None else float(data["dither_veh_h"]),
            input_kind=str(data["input_kind"]),
            results_folder=Path(data["results_folder"]),
            fit_seeds=tuple(int(s) for s in data["fit_seeds"]),
            holdout_seeds=tuple(int(s) for s in data["holdout_seeds"]),
            fit_files=tuple(Path(p) for p in data["fit_files"]),
            holdout_files=tuple(Path(p) for p in data["holdout_files"]),
            model=Path(data["model"]),
            accepted=bool(data["accepted"]),
            weights={int(j): float(w) for j, w in data["weights"].items()},
            holdout=HeldOutErrors.from_dict(data["holdout"]),
            alinea_holdout=HeldOutErrors.from_dict(data["alinea_holdout"]),
            previous_holdout=None if previous is None else HeldOutErrors.from_dict(previous),
        )

    def lineage_entry(self, weight: float) -> dict[str, Any]:
        """This round as an entry of a model file's ``provenance.lineage``, with the weight its
        runs had in that model's fit (``seeds``: every seed of the round, fitted on or held out,
        what the evaluation's seed-overlap check reads)."""
        return {
            "round": self.round,
            "controller": self.controller,
            "dither_veh_h": self.dither_veh_h,
            "input_kind": self.input_kind,
            "weight": weight,
            "results_folder": str(self.results_folder),
            "seeds": sorted({*self.fit_seeds, *self.holdout_seeds}),
            "fit_seeds": list(self.fit_seeds),
            "holdout_seeds": list(self.holdout_seeds),
            "model": str(self.model),
            "accepted": self.accepted,
            "holdout": self.holdout.to_dict(),
            "alinea_holdout": self.alinea_holdout.to_dict(),
            "previous_model_holdout": None if self.previous_holdout is None
            else self.previous_holdout.to_dict(),
        }  # fmt: skip


@dataclass(frozen=True)
class LearnOutput:
    """What :func:`run_learning` made.

    Attributes
    ----------
    out : Path
    rounds : list of RoundRecord
        The rounds run (or reused), in order.
    stop_reason : str
        Why the loop ended.
    chosen : int
        The round whose model is ``model_path``.
    why : str
        Why that round was chosen.
    model_path : Path
        ``OUT/model.json`` (``OUT/model.rejected.json`` when no round's model was accepted).
    latest_errors : dict of int to float
        Each round's model's N-step error on the latest round's held-out runs (%).
    """

    out: Path
    rounds: list[RoundRecord]
    stop_reason: str
    chosen: int
    why: str
    model_path: Path
    latest_errors: dict[int, float] = field(default_factory=dict)

    @property
    def accepted(self) -> bool:
        """Whether the chosen model was accepted by its validation."""
        return self.rounds[self.chosen].accepted


def stop_reason(
    new_error_pct: float, previous_error_pct: float, min_improvement: float = 0.0
) -> str | None:
    """Why the rounds stop after a round, or None if its model improved on the previous one.

    The new model improved when its held-out N-step error is finite and below the previous
    model's on the same held-out runs by at least the fraction ``min_improvement``.

    Parameters
    ----------
    new_error_pct : float
        The new round's model's N-step RMSE on the new round's held-out runs (%; inf or NaN for
        rollouts that were not finite).
    previous_error_pct : float
        The previous round's model's N-step RMSE on the same runs (%).
    min_improvement : float
        Required relative decrease, in [0, 1).

    Returns
    -------
    str or None
        The reason, naming both errors; None to go on.
    """
    if not math.isfinite(new_error_pct):
        return f"the new model's held-out N-step error is not finite ({new_error_pct})"
    if not math.isfinite(previous_error_pct):
        return None
    needed = (1.0 - min_improvement) * previous_error_pct
    if new_error_pct < needed:
        return None
    by = f" by {100 * min_improvement:g} %" if min_improvement else ""
    return (
        f"the held-out N-step error stopped improving{by}: {new_error_pct:.4g} % for the new "
        f"model vs {previous_error_pct:.4g} % for the previous one on the same held-out runs"
    )


def choose_round(errors_pct: Mapping[int, float], accepted: Mapping[int, bool]) -> tuple[int, str]:
    """The round whose model to keep: the lowest held-out N-step error among accepted models.

    Parameters
    ----------
    errors_pct : mapping of int to float
        Each round's model's N-step RMSE on the latest round's held-out runs (%).
    accepted : mapping of int to bool
        Whether each round's model was accepted by its validation.

    Returns
    -------
    (int, str)
        The round (ties: the earlier) and why it was chosen. When no model was accepted, the
        lowest error of all, and the reason says so.

    Raises
    ------
    ConfigError
        If ``errors_pct`` is empty.
    """
    if not errors_pct:
        raise ConfigError("no round to choose from")
    pool = [k for k in errors_pct if accepted.get(k)]
    among = "the accepted models" if pool else "all models (none was accepted)"
    pool = pool or list(errors_pct)

    def key(k: int) -> tuple[float, int]:
        value = errors_pct[k]
        return (value if math.isfinite(value) else math.inf, k)

    best = min(pool, key=key)
    return best, (
        f"round {best}: the lowest held-out N-step error on the latest round's held-out runs "
        f"({errors_pct[best]:.4g} %) of {among}"
    )


# ----------------------------------------------------------------------------------- the rounds
def _trajectories_folder(folder: Path) -> Path:
    """A results folder's trajectories: ``FOLDER/trajectories``, ``FOLDER/training/trajectories``
    (what ``rampnet recipe`` and an MPC without a model leave) or FOLDER itself."""
    if not folder.is_dir():
        raise ConfigError(f"--round0 folder {str(folder)!r} does not exist or is not a folder")
    for candidate in (folder / "trajectories", folder / "training" / "trajectories", folder):
        if any(candidate.glob("*.npz")):
            return candidate
    raise DatasetError(
        f"--round0 folder {str(folder)!r} holds no trajectories (no .npz in it, in "
        f"trajectories/ or in training/trajectories/): give a results folder of ALINEA runs, "
        f"e.g. what 'rampnet recipe' or 'rampnet compare --controllers alinea --dither D' wrote"
    )


def _alinea_runs(folder: Path) -> dict[int, tuple[Path, Trajectory]]:
    """Seed -> (file, trajectory) of the ALINEA runs of a round-0 folder."""
    from rampnet.coordinator.identification.dataset import load_trajectory

    where = _trajectories_folder(folder)
    runs: dict[int, tuple[Path, Trajectory]] = {}
    for path in sorted(where.glob("*.npz")):
        traj = load_trajectory(path)
        if traj.controller != _ALINEA:
            continue
        if traj.seed in runs:
            raise DatasetError(
                f"--round0 folder {str(folder)!r}: two ALINEA trajectories of seed {traj.seed} "
                f"({runs[traj.seed][0]} and {path})"
            )
        runs[traj.seed] = (path.resolve(), traj)
    if not runs:
        raise DatasetError(f"--round0 folder {str(where)!r} holds no ALINEA trajectory (only "
                           "other controllers' runs)")  # fmt: skip
    return runs


def _check_files(k: int, files: Sequence[Path]) -> None:
    missing = [p for p in files if not Path(p).is_file()]
    if missing:
        raise DatasetError(
            f"round {k}: trajectory file {str(missing[0])!r} is missing"
            + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else "")
            + "; a round's files must stay where it wrote them (or start again without --resume)"
        )


def _run_round(
    scenario: Scenario,
    config: LearnConfig,
    k: int,
    controller_text: str,
    dither_veh_h: float,
    out: Path,
    *,
    resume: bool,
    progress: bool,
) -> tuple[str, dict[int, Path]]:
    """Run one round's runs with ``rampnet compare``; (controller label, seed -> trajectory)."""
    from rampnet.compare.run import RunsFailedError, run_comparison
    from rampnet.control.specs import ControllerSpec
    from rampnet.results.folder import save_run_trajectory

    spec = ControllerSpec.parse(controller_text)
    fit, held = config.round_seeds(k)
    output = run_comparison(
        scenario, [spec], [*fit, *held], out, jobs=config.jobs, dither_veh_h=dither_veh_h,
        train_input=config.input_kind, progress=progress, resume=resume,
        allow_rejected=config.allow_rejected,
    )  # fmt: skip
    if output.failures:
        raise RunsFailedError(f"round {k} runs", output.failures, len(fit) + len(held))
    # compare writes its runs' trajectories with the commanded rates: write the input asked for.
    files = {r.seed: save_run_trajectory(r, out, dither_veh_h, input_kind=config.input_kind)
             for r in output.results}  # fmt: skip
    return spec.label, {s: p.resolve() for s, p in files.items()}


def _held_out(files: Sequence[Path]) -> Any:
    from rampnet.coordinator.identification.dataset import load_dataset

    return load_dataset(list(files))


def _fit_round(
    scenario: Scenario,
    config: LearnConfig,
    k: int,
    previous: Sequence[RoundRecord],
    run: dict[str, Any],
    out: Path,
) -> RoundRecord:
    """Pool every round's data, fit and validate round k's model, record its lineage."""
    from rampnet.coordinator.identification.identify import identify
    from rampnet.coordinator.identification.model_io import load_model, update_provenance
    from rampnet.coordinator.identification.validation import validate

    fit_files, held_files = tuple(run["fit_files"]), tuple(run["holdout_files"])
    round0_held = held_files if k == 0 else previous[0].holdout_files
    weights: dict[Path, float] = {}
    for record in previous:
        _check_files(record.round, record.fit_files)
        weights |= dict.fromkeys(record.fit_files, config.weights.weight(record.round, k))
    if previous:
        _check_files(0, round0_held)
    _check_files(k, fit_files + held_files)
    weights |= dict.fromkeys(fit_files, config.weights.weight(k, k))
    held_seeds = tuple(run["holdout_seeds"])
    round0_seeds = previous[0].holdout_seeds if previous else held_seeds
    paths = [*weights, *held_files, *(round0_held if previous else ())]
    result = identify(
        paths, out / "models" / f"round_{k}.json", kind=config.kind, scenario=scenario,
        holdout_seeds=sorted({*held_seeds, *round0_seeds}),
        weights={str(p): w for p, w in weights.items()},
    )  # fmt: skip
    latest_data, alinea_data = _held_out(held_files), _held_out(round0_held)
    latest = HeldOutErrors.from_report(validate(result.model, latest_data), held_seeds)
    alinea = HeldOutErrors.from_report(validate(result.model, alinea_data), round0_seeds)
    before = None
    if previous:
        old = load_model(previous[-1].model)
        before = HeldOutErrors.from_report(validate(old, latest_data), held_seeds)
    record = RoundRecord(
        round=k, controller=run["controller"], dither_veh_h=run["dither_veh_h"],
        input_kind=config.input_kind, results_folder=Path(run["results_folder"]),
        fit_seeds=tuple(run["fit_seeds"]), holdout_seeds=held_seeds, fit_files=fit_files,
        holdout_files=held_files, model=result.model_path.resolve(), accepted=result.accepted,
        weights={r.round: config.weights.weight(r.round, k) for r in [*previous]}
        | {k: config.weights.weight(k, k)},
        holdout=latest, alinea_holdout=alinea, previous_holdout=before,
    )  # fmt: skip
    lineage = [r.lineage_entry(record.weights[r.round]) for r in [*previous, record]]
    update_provenance(record.model, {"lineage": lineage, "learn": config.to_dict()})
    return record


def _round0_run(
    scenario: Scenario,
    config: LearnConfig,
    out: Path,
    round0: Path | None,
    *,
    resume: bool,
    progress: bool,
) -> dict[str, Any]:
    """Round 0's runs: ALINEA with dither (run into ``OUT/round_0``) or a folder's, reused."""
    if round0 is None:
        label, files = _run_round(scenario, config, 0, _ALINEA, config.round0_dither_veh_h,
                                  out / "round_0", resume=resume, progress=progress)  # fmt: skip
        fit, held = config.round_seeds(0)
        return {"controller": label, "dither_veh_h": config.round0_dither_veh_h,
                "results_folder": str((out / "round_0").resolve()),
                "fit_seeds": fit, "holdout_seeds": held,
                "fit_files": [files[s] for s in fit],
                "holdout_files": [files[s] for s in held]}  # fmt: skip
    runs = _alinea_runs(round0)
    kinds = {traj.input_kind for _, traj in runs.values()}
    if kinds != {config.input_kind}:
        raise DatasetError(
            f"--round0 folder {str(round0)!r}: its ALINEA trajectories carry input kind(s) "
            f"{sorted(kinds)}, not {config.input_kind!r} (--input); record them with that "
            f"input (rampnet compare --train-input) or learn with --input {sorted(kinds)[0]}"
        )
    seeds = sorted(runs)
    overlap = sorted(set(seeds) & set(config.mpc_seeds()))
    if overlap:
        raise ConfigError(f"--round0 folder {str(round0)!r}: its seeds {overlap} are also seeds "
                          f"of the MPC rounds (choose another --seed-base)")  # fmt: skip
    wanted = config.round0_holdout_seeds
    held = tuple(wanted) if set(wanted) <= set(seeds) else tuple(seeds[-len(wanted) :])
    fit = tuple(s for s in seeds if s not in held)
    if not fit:
        raise DatasetError(f"--round0 folder {str(round0)!r} has the seeds {seeds} only: "
                           f"nothing left to fit on once {list(held)} are held out")  # fmt: skip
    dithers = {runs[s][1].extra.get("dither_veh_h") for s in seeds}
    dither = dithers.pop() if len(dithers) == 1 else None
    return {"controller": _ALINEA, "dither_veh_h": dither,
            "results_folder": str(round0.resolve()), "fit_seeds": fit, "holdout_seeds": held,
            "fit_files": [runs[s][0] for s in fit],
            "holdout_files": [runs[s][0] for s in held]}  # fmt: skip


def _settings(config: LearnConfig, scenario: Scenario, round0: Path | None) -> dict[str, Any]:
    return {**config.to_dict(), "scenario": scenario.name,
            "scenario_file": str(scenario.path), "round0": None if round0 is None
            else str(round0.resolve())}  # fmt: skip


def _same_settings(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
    """The settings that differ, but for the round budget and the jobs."""
    free = ("rounds", "jobs")
    keys = (set(old) | set(new)) - set(free)
    return sorted(k for k in keys if json.dumps(old.get(k)) != json.dumps(new.get(k)))


def _finished_rounds(out: Path, settings: Mapping[str, Any], resume: bool) -> list[RoundRecord]:
    """The rounds a previous ``rampnet learn`` finished in ``out`` (with ``resume``)."""
    state = out / "learn.json"
    started = state.is_file() or any(out.glob("round_*")) or (out / "models").is_dir()
    if not resume:
        if started:
            raise ConfigError(f"{out} holds learning rounds already: pass --resume to reuse the "
                              "finished ones, or choose another --out")  # fmt: skip
        return []
    if not state.is_file():
        return []
    try:
        doc = json.loads(state.read_text(encoding="utf-8"))
        records = [RoundRecord.from_dict(r) for r in doc["rounds"]]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"{state} is unreadable ({exc}); delete it to start again") from None
    differ = _same_settings(doc.get("settings") or {}, settings)
    if differ:
        raise ConfigError(f"{out} was learned with other settings ({', '.join(differ)}): "
                          "--resume needs the same ones, but for --rounds and --jobs")  # fmt: skip
    for record in records:
        _check_files(record.round, [*record.fit_files, *record.holdout_files])
        if not record.model.is_file():
            raise DatasetError(f"round {record.round}: model file {str(record.model)!r} is "
                               "missing; start again without --resume")  # fmt: skip
    return records


def _write_state(
    out: Path,
    settings: Mapping[str, Any],
    records: Sequence[RoundRecord],
    extra: Mapping[str, Any] | None = None,
) -> Path:
    from rampnet.coordinator.identification.model_io import json_ready

    doc = {"settings": dict(settings), "rounds": [r.to_dict() for r in records], **(extra or {})}
    path = out / "learn.json"
    path.write_text(json.dumps(json_ready(doc), indent=1, allow_nan=False) + "\n",
                    encoding="utf-8")  # fmt: skip
    return path


def _markdown(output: LearnOutput, settings: Mapping[str, Any]) -> str:
    from rampnet.results.tables import markdown_table

    horizon = output.rounds[-1].holdout.horizon

    def pct(value: float | None) -> str:
        return "–" if value is None or not math.isfinite(value) else f"{value:.3f}"

    headers = ["round", "controller", "fit seeds", "held-out seeds", "weight (last fit)",
               "1-step RMSE (%)", "persistence 1-step (%)", f"{horizon}-step RMSE (%)",
               f"persistence {horizon}-step (%)", f"previous model {horizon}-step (%)",
               f"{horizon}-step on ALINEA held-out (%)",
               f"{horizon}-step on the latest held-out (%)", "accepted"]  # fmt: skip
    last = output.rounds[-1].weights
    rows = []
    for r in output.rounds:
        mark = " **chosen**" if r.round == output.chosen else ""
        rows.append([
            f"{r.round}{mark}", r.controller, ",".join(map(str, r.fit_seeds)),
            ",".join(map(str, r.holdout_seeds)), f"{last.get(r.round, 0.0):g}",
            pct(r.holdout.one_step_pct), pct(r.holdout.persistence_one_step_pct),
            pct(r.holdout.n_step_pct), pct(r.holdout.persistence_n_step_pct),
            pct(None if r.previous_holdout is None else r.previous_holdout.n_step_pct),
            pct(r.alinea_holdout.n_step_pct), pct(output.latest_errors.get(r.round)),
            "yes" if r.accepted else "no",
        ])  # fmt: skip
    return "\n\n".join([
        f"# rampnet learn: {settings.get('scenario')}, {settings.get('kind')}",
        f"Input {settings.get('input_kind')}, MPC preset {settings.get('preset')}, round "
        f"weights {settings.get('round_weights')}, round budget {settings.get('rounds')}. "
        f"Errors are open-loop rollout RMSE, mean over stations, on each round's held-out runs "
        f"unless the column says otherwise.",
        markdown_table(rows, headers),
        f"Stopped: {output.stop_reason}.",
        f"Chosen: {output.why}; written to {output.model_path}.",
    ]) + "\n"  # fmt: skip


def run_learning(
    scenario: Scenario,
    out: Path,
    config: LearnConfig | None = None,
    *,
    round0: Path | None = None,
    resume: bool = False,
    progress: bool = True,
) -> LearnOutput:
    """Run the learning rounds (see the module docstring) and write their files into ``out``.

    Parameters
    ----------
    scenario : Scenario
        The network and window of every run.
    out : Path
        The folder of the rounds, models and summaries (created).
    config : LearnConfig, optional
    round0 : Path, optional
        A results folder of ALINEA training runs to reuse as round 0 (its ALINEA trajectories,
        of ``config.input_kind``); round 0's held-out seeds are ``config.round0_holdout_seeds``
        if the folder has them all, else as many of its largest seeds.
    resume : bool
        Reuse the rounds ``learn.json`` records as finished (same settings, but for the round
        budget and the jobs) and the finished runs of an interrupted round.
    progress : bool
        Show progress bars (over the rounds, and over each round's runs).

    Returns
    -------
    LearnOutput

    Raises
    ------
    ConfigError
        On bad settings, a missing ``round0`` folder, a non-empty ``out`` without ``resume``,
        a model its validation rejected for the next round's MPC without ``allow_rejected``.
    DatasetError
        If ``round0`` holds no (ALINEA) trajectories or trajectories of another input kind, a
        trajectory holds NaN (the loader names the file and the field), or a finished round's
        trajectory or model file is missing (named).
    RunsFailedError
        If a round's run failed.
    """
    from tqdm import tqdm

    config = config or LearnConfig()
    if round0 is not None:
        round0 = Path(round0)
        _trajectories_folder(round0)  # a missing or empty folder before anything runs
    out = Path(out)
    settings = _settings(config, scenario, round0)
    finished = _finished_rounds(out, settings, resume)
    reused = None  # a round-0 folder's runs, read (and checked) before anything is written
    if round0 is not None and not finished:
        reused = _round0_run(scenario, config, out, round0, resume=resume, progress=progress)
    out.mkdir(parents=True, exist_ok=True)
    records: list[RoundRecord] = []
    reason = f"the round budget (--rounds {config.rounds}) was reached"
    bar = tqdm(total=config.rounds, desc=f"learning rounds ({config.kind})", unit="round",
               disable=not progress)  # fmt: skip
    for k in range(config.rounds):
        if k < len(finished):
            record = finished[k]
        else:
            if k == 0:
                run = reused or _round0_run(scenario, config, out, round0, resume=resume,
                                            progress=progress)  # fmt: skip
            else:
                previous = records[-1]
                text = f"{config.controller}:{previous.model}@{config.preset}"
                label, files = _run_round(scenario, config, k, text, config.dither_veh_h,
                                          out / f"round_{k}", resume=resume,
                                          progress=progress)  # fmt: skip
                fit, held = config.round_seeds(k)
                run = {"controller": label, "dither_veh_h": config.dither_veh_h,
                       "results_folder": str((out / f"round_{k}").resolve()),
                       "fit_seeds": fit, "holdout_seeds": held,
                       "fit_files": [files[s] for s in fit],
                       "holdout_files": [files[s] for s in held]}  # fmt: skip
            record = _fit_round(scenario, config, k, records, run, out)
        records.append(record)
        _write_state(out, settings, records)
        bar.set_postfix_str(f"round {k}: {record.holdout.n_step_pct:.3g} %")
        bar.update()
        if k >= 1 and record.previous_holdout is not None:
            why = stop_reason(record.holdout.n_step_pct, record.previous_holdout.n_step_pct,
                              config.min_improvement)  # fmt: skip
            if why is not None:
                reason = f"after round {k}, {why}"
                break
    bar.close()
    return _finish(out, settings, records, reason)


def _finish(
    out: Path, settings: Mapping[str, Any], records: list[RoundRecord], reason: str
) -> LearnOutput:
    """Score every round's model on the latest held-out runs, choose, write the summaries."""
    from rampnet.coordinator.identification.model_io import load_model
    from rampnet.coordinator.identification.validation import validate

    latest = records[-1]
    data = _held_out(latest.holdout_files)
    errors: dict[int, float] = {}
    for record in records:
        if record is latest:
            errors[record.round] = record.holdout.n_step_pct
        elif record.round == latest.round - 1 and latest.previous_holdout is not None:
            errors[record.round] = latest.previous_holdout.n_step_pct
        else:
            report = validate(load_model(record.model), data)
            errors[record.round] = HeldOutErrors.from_report(
                report, latest.holdout_seeds
            ).n_step_pct
    chosen, why = choose_round(errors, {r.round: r.accepted for r in records})
    accepted = records[chosen].accepted
    model_path = out / ("model.json" if accepted else "model.rejected.json")
    for stale in (out / "model.json", out / "model.rejected.json"):
        stale.unlink(missing_ok=True)
    shutil.copyfile(records[chosen].model, model_path)
    output = LearnOutput(out, records, reason, chosen, why, model_path, errors)
    extra = {
        "stopped": {"after_round": latest.round, "reason": reason},
        "latest_holdout": {"round": latest.round, "seeds": list(latest.holdout_seeds)},
        "n_step_on_latest_holdout_pct": {str(k): v for k, v in errors.items()},
        "chosen": {"round": chosen, "why": why, "accepted": accepted, "model": str(model_path),
                   "from": str(records[chosen].model)},
    }  # fmt: skip
    _write_state(out, settings, records, extra)
    (out / "learn.md").write_text(_markdown(output, settings), encoding="utf-8")
    return output


# ---------------------------------------------------------------------------- command line
def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def add_learn_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add ``rampnet learn``'s options to ``parser``; return it.

    Parameters
    ----------
    parser : ArgumentParser
        ``rampnet learn``'s subparser (the command line adds ``--scenario``, ``--duration`` and
        ``--burn-in``, which :func:`learn_command` gets as the scenario).
    """
    defaults = LearnConfig()
    parser.add_argument(
        "--kind",
        default=defaults.kind,
        choices=list(CONTROLLERS),
        help="the model: sindyc (for sindyc-mpc) or dmdc (for dmd-mpc)",
    )
    parser.add_argument(
        "--input",
        dest="input_kind",
        default=defaults.input_kind,
        choices=list(_INPUTS),
        help="what the models are identified on: the commanded rates or the "
        "served flows (rampnet compare --train-input)",
    )
    parser.add_argument(
        "--rounds",
        type=_integer,
        default=defaults.rounds,
        help="round budget R: rounds 0 (ALINEA) .. R-1 (the MPC), R >= 1",
    )
    parser.add_argument(
        "--preset",
        default=defaults.preset,
        choices=list(_PRESETS),
        help="MPC preset of the rounds k >= 1",
    )
    parser.add_argument(
        "--dither",
        type=nonnegative_veh_h,
        default=defaults.dither_veh_h,
        help="dither of the MPC runs around their plans (veh/h)",
    )
    parser.add_argument(
        "--round0-dither",
        type=nonnegative_veh_h,
        default=defaults.round0_dither_veh_h,
        help="dither of round 0's ALINEA runs (veh/h)",
    )
    parser.add_argument(
        "--round0",
        type=Path,
        metavar="FOLDER",
        help="reuse the ALINEA runs of this results folder as round 0 (what "
        "rampnet recipe or rampnet compare --dither wrote; default: run them)",
    )
    parser.add_argument(
        "--round0-seeds",
        type=seed_list,
        metavar="SEEDS",
        default=list(defaults.round0_fit_seeds),
        help="seeds of round 0's ALINEA runs fitted on (when it is run; with "
        "--round0 the folder's seeds not held out)",
    )
    parser.add_argument(
        "--round0-holdout",
        type=seed_list,
        metavar="SEEDS",
        default=list(defaults.round0_holdout_seeds),
        help="seeds of round 0's ALINEA runs held out (with --round0: these if "
        "the folder has them, else as many of its largest seeds)",
    )
    parser.add_argument(
        "--seed-base",
        type=seed,
        default=defaults.seed_base,
        help="round k >= 1 runs seeds SEED_BASE + 10 (k-1) + 1 ..",
    )
    parser.add_argument(
        "--n-fit", type=_integer, default=defaults.n_fit, help="seeds fitted on per round k >= 1"
    )
    parser.add_argument(
        "--n-holdout",
        type=_integer,
        default=defaults.n_holdout,
        help="seeds held out per round k >= 1 (the next ones)",
    )
    parser.add_argument(
        "--round-weights",
        metavar="equal|decay:G|W0,W1,..",
        default="equal",
        help="weight of each round's runs in the pooled fit: equal, decay:G "
        "(round j weighs G**(k-j) in round k's fit) or one weight per round, "
        "round 0 first (1,2,4)",
    )
    parser.add_argument(
        "--min-improvement",
        type=float,
        default=defaults.min_improvement,
        help="go on only while a round lowers the held-out N-step error by "
        "this fraction of the previous model's",
    )
    parser.add_argument("--jobs", type=_integer, default=defaults.jobs, help="runs at once")
    parser.add_argument(
        "--allow-rejected",
        action="store_true",
        help="run the MPC on a model its validation rejected",
    )
    parser.add_argument(
        "--out",
        type=Path,
        help="folder of the rounds, models and summaries (default: results/<scenario>_learn)",
    )
    parser.add_argument(
        "--resume", action="store_true", help="reuse the finished rounds (and runs) in --out"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    return parser  # fmt: skip


def learn_command(args: argparse.Namespace, scenario: Scenario) -> int:
    """``rampnet learn`` with the flags of :func:`add_learn_arguments`; prints what it made.

    Parameters
    ----------
    args : Namespace
    scenario : Scenario
        The network and window of every run (``--scenario``, ``--duration``, ``--burn-in``).

    Returns
    -------
    int
        0 when the chosen model was accepted by its validation, 1 when no round's was.
    """
    from rampnet.report.lineage import lineage_text, read_lineage

    config = LearnConfig(
        kind=args.kind, input_kind=args.input_kind, rounds=args.rounds, preset=args.preset,
        dither_veh_h=args.dither, round0_dither_veh_h=args.round0_dither,
        seed_base=args.seed_base, n_fit=args.n_fit, n_holdout=args.n_holdout,
        round0_fit_seeds=tuple(args.round0_seeds),
        round0_holdout_seeds=tuple(args.round0_holdout), round_weights=args.round_weights,
        min_improvement=args.min_improvement, jobs=args.jobs,
        allow_rejected=args.allow_rejected,
    )  # fmt: skip
    out = args.out or Path("results") / f"{scenario.name.replace(':', '_')}_learn"
    output = run_learning(scenario, out, config, round0=args.round0, resume=args.resume,
                          progress=not args.no_progress)  # fmt: skip
    lineage = read_lineage(output.model_path) or []
    print(lineage_text(lineage))
    print(f"stopped: {output.stop_reason}")
    print(f"chosen: {output.why}")
    if not output.accepted:
        print(f"REJECTED: no round's model was accepted; the best is in {output.model_path}")
        return 1
    print(f"model written to {output.model_path} (rounds in {out}, summary {out / 'learn.md'})")
    return 0
