"""Every input of a run checked before anything starts: the scenario against its network, each
controller built once (its rate, settings, model or policy file), and each model file's
validation verdict; and the evaluation seeds against the seeds each model file was fitted and
validated on (:func:`seed_overlap`).

``rampnet compare`` and ``rampnet launch`` call :func:`preflight` before they create the results
folder, so a wrong id or value fails in a second with a message that names it, and leaves
nothing behind that looks like a result. ``rampnet compare`` calls :func:`seed_overlap` there too.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rampnet.common.errors import ConfigError, ModelError, RampnetError
from rampnet.common.scenario import Scenario
from rampnet.control.specs import MPC_KINDS, ControllerSpec
from rampnet.networks.check import check_network

__all__ = [
    "LINEAGE_SEED_KEYS",
    "ModelSeeds",
    "ModelVerdict",
    "SeedOverlap",
    "model_seeds",
    "model_verdict",
    "preflight",
    "provenance_seeds",
    "seed_overlap",
]


@dataclass(frozen=True)
class ModelVerdict:
    """What a model file's saved validation says, and whether the run uses it anyway.

    Attributes
    ----------
    model : str
        The model file.
    accepted : bool
        The saved validation accepted the model (False also for a file without validation).
    reasons : tuple of str
        Why it was rejected (empty when accepted).
    allowed_rejected : bool
        Rejected, and run anyway (``--allow-rejected``).
    """

    model: str
    accepted: bool
    reasons: tuple[str, ...]
    allowed_rejected: bool

    def to_dict(self) -> dict[str, Any]:
        """The verdict as ``runs.json`` records it."""
        return {
            "model": self.model,
            "accepted": self.accepted,
            "reasons": list(self.reasons),
            "allowed_rejected": self.allowed_rejected,
        }


def model_verdict(
    label: str, path: Path, kind: str | None = None, *, allow_rejected: bool
) -> ModelVerdict:
    """Read the validation verdict saved in model file ``path`` of controller ``label``.

    Raises
    ------
    ModelError
        If the file cannot be read, or its validation rejected the model (or it has none) and
        ``allow_rejected`` is False.
    """
    from rampnet.coordinator.identification.model_io import read_model_file

    saved = read_model_file(path, expect_kind=kind)
    reasons: tuple[str, ...] = ()
    if not saved.accepted:
        validation = saved.validation or {}
        reasons = tuple(map(str, validation.get("reasons") or ["the file holds no validation"]))
        if not allow_rejected:
            raise ModelError(
                f"controller {label!r}: model file {str(path)!r} was rejected by its "
                f"validation ({'; '.join(reasons)}); pass --allow-rejected to run it anyway"
            )
    return ModelVerdict(str(path), saved.accepted, reasons, not saved.accepted)


def preflight(
    scenario: Scenario, controllers: Sequence[ControllerSpec], *, allow_rejected: bool = False
) -> dict[str, ModelVerdict]:
    """Check the scenario and every controller before any run starts.

    Parameters
    ----------
    scenario : Scenario
    controllers : sequence of ControllerSpec
    allow_rejected : bool
        Run an MPC on a model file whose validation rejected it (its verdict records that).

    Returns
    -------
    dict of str to ModelVerdict
        Per MPC controller with a model file, by label.

    Raises
    ------
    ScenarioError
        If the scenario names a traffic light, lane, edge or loop its network does not have.
    RampnetError
        If a controller does not fit the scenario, naming it: ConfigError for a fixed rate
        outside [r_min, r_max] or a settings or policy file that does not fit, ModelError for a
        model file that does not fit or that its validation rejected.
    """
    check_network(scenario)
    verdicts: dict[str, ModelVerdict] = {}
    for spec in controllers:
        if spec.is_mpc and spec.model_path is not None:
            verdicts[spec.label] = model_verdict(
                spec.label, spec.model_path, MPC_KINDS[spec.law], allow_rejected=allow_rejected
            )
        try:
            spec.check(scenario)
        except RampnetError as exc:
            if str(exc).startswith(f"controller {spec.label!r}"):
                raise
            raise type(exc)(
                f"controller {spec.label!r} on scenario {scenario.name!r}: {exc}"
            ) from exc
    return verdicts


#: The seed lists a round of a model file's ``provenance["lineage"]`` may record.
LINEAGE_SEED_KEYS = ("seeds", "fit_seeds", "holdout_seeds")


@dataclass(frozen=True)
class ModelSeeds:
    """The SUMO seeds a model file's data came from, as its provenance records them.

    Attributes
    ----------
    fit : tuple of int
        Seeds of the trajectories the model was fitted on (``provenance["fit"]``), sorted.
    validation : tuple of int
        Seeds held out to validate it (``provenance["holdout"]`` and
        ``provenance["holdout_seeds"]``), sorted.
    lineage : tuple of int
        Seeds of every round of a model refitted over rounds (``provenance["lineage"]``, a list
        of rounds, each a dict with ``"seeds"`` and / or ``"fit_seeds"`` and
        ``"holdout_seeds"``), sorted.
    """

    fit: tuple[int, ...]
    validation: tuple[int, ...]
    lineage: tuple[int, ...]

    @property
    def all(self) -> tuple[int, ...]:
        """Every seed the model's fit or validation used, any round, sorted."""
        return tuple(sorted({*self.fit, *self.validation, *self.lineage}))


def _seed_list(value: Any, where: str) -> list[int]:
    """``value`` as a list of seeds (ints), or ModelError naming ``where`` and the value."""
    if not isinstance(value, list) or not all(
        isinstance(s, int) and not isinstance(s, bool) for s in value
    ):
        raise ModelError(f"{where} must be a list of integer seeds, got {value!r}")
    return list(value)


def _dataset_seeds(value: Any, where: str) -> set[int]:
    """The seeds of a dataset provenance (``Dataset.provenance()``): its ``seeds`` and those of
    its ``trajectories``."""
    if value is None:
        return set()
    if not isinstance(value, Mapping):
        raise ModelError(f"{where} must be an object, got {value!r}")
    seeds = set(_seed_list(value.get("seeds", []), f"{where}.seeds"))
    trajectories = value.get("trajectories") or []
    if not isinstance(trajectories, list):
        raise ModelError(f"{where}.trajectories must be a list, got {trajectories!r}")
    for i, traj in enumerate(trajectories):
        if isinstance(traj, Mapping) and "seed" in traj:
            seeds |= set(_seed_list([traj["seed"]], f"{where}.trajectories[{i}].seed"))
    return seeds


def provenance_seeds(provenance: Mapping[str, Any], where: str = "provenance") -> ModelSeeds:
    """The seeds a model file's ``provenance`` records (see :class:`ModelSeeds`).

    Parameters
    ----------
    provenance : mapping
        The ``provenance`` of a model file (:attr:`SavedModel.provenance`).
    where : str
        What the provenance belongs to, for the messages (e.g. ``"model file 'm.json'"``).

    Returns
    -------
    ModelSeeds
        Empty tuples where the provenance records nothing.

    Raises
    ------
    ModelError
        If a recorded seed list is not a list of integers, or ``lineage`` is not a list of
        rounds each with at least one of the seed lists :data:`LINEAGE_SEED_KEYS` (the message
        names the field and its value).
    """
    fit = _dataset_seeds(provenance.get("fit"), f"{where}: provenance.fit")
    validation = _dataset_seeds(provenance.get("holdout"), f"{where}: provenance.holdout")
    held = provenance.get("holdout_seeds")
    if held is not None:
        validation |= set(_seed_list(held, f"{where}: provenance.holdout_seeds"))
    lineage: set[int] = set()
    rounds = provenance.get("lineage")
    if rounds is not None:
        if not isinstance(rounds, list):
            raise ModelError(
                f"{where}: provenance.lineage must be a list of rounds, got {rounds!r}"
            )
        for i, entry in enumerate(rounds):
            keys = [k for k in LINEAGE_SEED_KEYS if isinstance(entry, Mapping) and k in entry]
            if not keys:
                raise ModelError(
                    f"{where}: provenance.lineage[{i}] must be an object with "
                    f"{' and / or '.join(map(repr, LINEAGE_SEED_KEYS))}, got {entry!r}"
                )
            for key in keys:
                lineage |= set(_seed_list(entry[key], f"{where}: provenance.lineage[{i}].{key}"))
    return ModelSeeds(tuple(sorted(fit)), tuple(sorted(validation)), tuple(sorted(lineage)))


def model_seeds(path: Path) -> ModelSeeds:
    """The seeds model file ``path`` was fitted and validated on (:func:`provenance_seeds`).

    Raises
    ------
    ModelError
        If the file cannot be read (``read_model_file``) or its provenance records seeds in
        another form.
    """
    from rampnet.coordinator.identification.model_io import read_model_file

    saved = read_model_file(path)
    return provenance_seeds(saved.provenance, f"model file {str(path)!r}")


@dataclass(frozen=True)
class SeedOverlap:
    """Evaluation seeds a controller's model file was fitted or validated on.

    Attributes
    ----------
    model : str
        The model file.
    seeds : tuple of int
        The evaluation seeds it was fitted or validated on (non-empty, sorted).
    """

    model: str
    seeds: tuple[int, ...]

    def to_dict(self) -> dict[str, Any]:
        """The overlap as ``runs.json`` records it."""
        return {"model": self.model, "seeds": list(self.seeds)}


def seed_overlap(
    controllers: Sequence[ControllerSpec],
    seeds: Sequence[int],
    *,
    allow_seed_overlap: bool = False,
) -> dict[str, SeedOverlap]:
    """Check that no evaluation seed is one a controller's model file was fitted or validated on.

    A model scored on the traffic it was fitted or validated on looks better than it is; the
    seeds come from the model file's provenance (:func:`model_seeds`: fit seeds, held-out seeds
    and the seeds of every round of its ``lineage``). Controllers without a model file (to be
    identified by the comparison from its own training seeds) are not checked here.

    Parameters
    ----------
    controllers : sequence of ControllerSpec
    seeds : sequence of int
        The evaluation seeds (SUMO seeds).
    allow_seed_overlap : bool
        Return the overlaps instead of raising (``--allow-seed-overlap``; recorded in
        ``runs.json``).

    Returns
    -------
    dict of str to SeedOverlap
        Per MPC controller whose model file shares seeds with ``seeds``, by label (empty when
        none does).

    Raises
    ------
    ConfigError
        If a model file was fitted or validated on an evaluation seed and ``allow_seed_overlap``
        is False; the message names the controller, the model file, the seeds and the option.
    ModelError
        If a model file cannot be read or records its seeds in another form.
    """
    wanted = set(seeds)
    found: dict[str, SeedOverlap] = {}
    for spec in controllers:
        if not spec.is_mpc or spec.model_path is None:
            continue
        used = model_seeds(spec.model_path)
        common = tuple(sorted(wanted & set(used.all)))
        if common:
            found[spec.label] = SeedOverlap(str(spec.model_path), common)
    if found and not allow_seed_overlap:
        lines = "; ".join(
            f"controller {label!r}: model file {o.model!r} was fitted or validated on "
            f"evaluation seed(s) {list(o.seeds)}"
            for label, o in found.items()
        )
        raise ConfigError(
            f"{lines}; a model evaluated on the traffic it was fitted or validated on looks "
            f"better than it is: choose other --seeds, or pass --allow-seed-overlap to run "
            f"anyway (recorded in runs.json)"
        )
    return found
