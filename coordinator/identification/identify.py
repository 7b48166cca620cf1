"""The identification pipeline behind ``rampnet identify``: load, split, fit, validate, save.

1. Load every trajectory under the given paths
   (:func:`rampnet.coordinator.identification.dataset.load_dataset`).
2. Split by seed: every trajectory of a held-out seed is kept for validation and never used for
   fitting (default: the two largest seeds).
3. Fit a SINDYc (full or local library) or DMDc model on the rest, by default with its STLSQ
   threshold or rank chosen by leave-one-seed-out cross-validation over the fitting seeds
   (:mod:`rampnet.coordinator.identification.selection`); estimate per-station target occupancies
   from the same fitting data.
4. Validate on the held-out trajectories
   (:func:`rampnet.coordinator.identification.validation.validate`,
   which also refuses a model with more terms than its data can carry).
5. Write the model JSON to ``out`` and, next to it, ``<stem>.validation.json`` and
   ``<stem>.derivative_fit.png``; both carry the selection (chosen value and CV table) in
   ``fit_info["selection"]``. A model its validation rejected never goes to ``out``: it is
   written beside it as ``<stem>.rejected.json`` (with ``<stem>.rejected.validation.json`` and
   ``<stem>.rejected.derivative_fit.png``) for diagnosis, its validation saying so, so a later
   command that reads ``out`` cannot take it for an accepted one.
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rampnet.common.errors import ConfigError, DatasetError
from rampnet.coordinator.identification.dataset import Dataset, load_dataset
from rampnet.coordinator.identification.dmdc import DMDcConfig, DMDcModel
from rampnet.coordinator.identification.model_io import json_ready, save_model
from rampnet.coordinator.identification.selection import (
    Selection,
    SelectionConfig,
    select_rank,
    select_threshold,
)
from rampnet.coordinator.identification.sindyc import SINDYcConfig, SINDYcModel
from rampnet.coordinator.identification.targets import StationTarget, TargetConfig, estimate_targets
from rampnet.coordinator.identification.topology import Topology, topology_from_scenario
from rampnet.coordinator.identification.validation import (
    ValidationConfig,
    ValidationReport,
    plot_derivative_fit,
    validate,
)

if TYPE_CHECKING:
    from rampnet.common.scenario import Scenario

__all__ = ["IdentifyResult", "choose_holdout", "identify"]

_KINDS = ("sindyc", "dmdc")


@dataclass(frozen=True)
class IdentifyResult:
    """What :func:`identify` produced.

    Attributes
    ----------
    model : SINDYcModel or DMDcModel
    validation : ValidationReport
    targets : tuple of StationTarget
    model_path, report_path : Path
        The model JSON and the validation report JSON (``<stem>.rejected.json`` and
        ``<stem>.rejected.validation.json`` beside ``out`` for a rejected model).
    figure_path : Path
        Derivative-fit PNG (on the first held-out trajectory).
    fit_seeds, holdout_seeds : tuple of int
    fit_time_s : float
        Wall time of the fit, cross-validation included (s).
    selection : Selection or None
        How the threshold or rank was chosen (None when it was given).
    """

    model: SINDYcModel | DMDcModel
    validation: ValidationReport
    targets: tuple[StationTarget, ...]
    model_path: Path
    report_path: Path
    figure_path: Path
    fit_seeds: tuple[int, ...]
    holdout_seeds: tuple[int, ...]
    fit_time_s: float
    selection: Selection | None = None

    @property
    def accepted(self) -> bool:
        return self.validation.accepted

    def summary(self) -> str:
        """The selection's note and CV table (if any), then the validation's summary."""
        if self.selection is None:
            return self.validation.summary()
        return f"{self.selection.note}\n{self.selection.table()}\n{self.validation.summary()}"


def choose_holdout(
    seeds: Sequence[int], holdout: Sequence[int] | float | int | None
) -> tuple[int, ...]:
    """Seeds to hold out for validation.

    Parameters
    ----------
    seeds : sequence of int
        The data's distinct seeds.
    holdout : None, float in (0, 1), or sequence of int
        None: the two largest seeds (at least three seeds needed). A fraction: that share of
        the seeds (at least one, at most all but one), the largest ones. A sequence: exactly
        those seeds.

    Returns
    -------
    tuple of int, sorted

    Raises
    ------
    DatasetError
        If fewer than two seeds are available (three for the default), or a requested seed is
        not in the data.
    ConfigError
        On a fraction outside (0, 1).
    """
    ordered = sorted(set(seeds))
    if len(ordered) < 2:
        raise DatasetError(
            f"need trajectories from at least two seeds to hold one out for validation, got "
            f"seeds {ordered}"
        )
    if holdout is None:
        if len(ordered) < 3:
            raise DatasetError(
                f"need trajectories from at least three seeds to hold out two for validation "
                f"and fit on the rest, got seeds {ordered} (or name the held-out seeds)"
            )
        return tuple(ordered[-2:])
    if isinstance(holdout, float):
        if not 0.0 < holdout < 1.0:
            raise ConfigError(f"holdout fraction must be in (0, 1), got {holdout!r}")
        count = min(len(ordered) - 1, max(1, math.ceil(holdout * len(ordered))))
        return tuple(ordered[-count:])
    if isinstance(holdout, bool):
        raise ConfigError(f"holdout must be seeds or a fraction in (0, 1), got {holdout!r}")
    if isinstance(holdout, int):
        holdout = [holdout]
    chosen = sorted(set(int(s) for s in holdout))
    missing = [s for s in chosen if s not in ordered]
    if missing:
        raise DatasetError(f"held-out seed(s) {missing} are not in the data (seeds: {ordered})")
    if len(chosen) == len(ordered):
        raise DatasetError("every seed is held out: nothing left to fit on")
    if not chosen:
        raise DatasetError("no held-out seed given")
    return tuple(chosen)


def _scenario(spec: Scenario | str | Path | None, dataset: Dataset) -> Scenario | None:
    from rampnet.common.scenario import Scenario
    from rampnet.networks import load_scenario

    if isinstance(spec, Scenario):
        return spec
    if spec is not None:
        return load_scenario(spec)
    if len(dataset.scenarios) == 1:
        try:
            return load_scenario(dataset.scenarios[0])
        except Exception:  # unknown or synthetic scenario name: the caller gets None
            return None
    return None


def identify(
    paths: Sequence[str | Path],
    out: str | Path,
    *,
    library: str = "full",
    threshold: float | str | None = "cv",
    rank: int | str | None = "cv",
    kind: str = "sindyc",
    holdout_seeds: Sequence[int] | float | None = None,
    scenario: Scenario | str | Path | None = None,
    topology: Topology | None = None,
    neighbourhood: int | None = None,
    sindyc_config: SINDYcConfig | None = None,
    dmdc_config: DMDcConfig | None = None,
    target_config: TargetConfig | None = None,
    validation_config: ValidationConfig | None = None,
    selection_config: SelectionConfig | None = None,
    weights: Mapping[str | Path | int, float] | None = None,
) -> IdentifyResult:
    """Fit, validate and save a model from recorded trajectories.

    Parameters
    ----------
    paths : sequence of path
        Trajectory ``.npz`` files or directories (``rampnet compare`` results folders).
    out : path
        Model JSON to write if validation accepts the model (else ``<stem>.rejected.json``
        beside it); the report and figure go next to it.
    library : {"full", "local"}
        SINDYc library (ignored for DMDc).
    threshold : "cv", float or None
        SINDYc's STLSQ threshold: ``"cv"`` (default) chooses it from ``selection_config``'s grid
        by leave-one-seed-out cross-validation over the fitting seeds (the configured value
        when there is only one); a number is used as given; None takes the config's
        (:class:`SINDYcConfig`'s default is 0.1 on normalised columns,
        :meth:`SINDYcConfig.study` has 2e-4 on raw columns).
    rank : "cv", int, "full" or None
        DMDc's truncation rank, likewise: ``"cv"`` (default, ranks 1 .. n + m + 1), a number,
        ``"full"`` (no truncation), or None for the config's.
    kind : {"sindyc", "dmdc"}
    holdout_seeds : None, fraction or sequence of int
        See :func:`choose_holdout`.
    scenario : Scenario, spec or path, optional
        For the local library's topology, and the fallback target ô. Default: the data's
        scenario name, if it resolves.
    topology : Topology, optional
        Used instead of the scenario's network (e.g. for synthetic data).
    neighbourhood : int, optional
        Station hops of the local library (default: the config's).
    sindyc_config, dmdc_config, target_config, validation_config, selection_config : optional
        Full settings; ``library``, ``threshold`` and ``neighbourhood`` override the SINDYc
        one, ``rank`` the DMDc one. The validation's horizons also score the cross-validation.
    weights : mapping of path or int to float, optional
        A weight (dimensionless, finite, >= 0) per fitting trajectory, keyed by the trajectory's
        file (as given or resolved) or, for a trajectory whose file is not a key, its seed;
        every fitting trajectory needs one, and every key must name a trajectory of the data
        (held-out ones are ignored). The weights are spread over each trajectory's
        transitions, scaled to mean 1 over the fitting transitions (so the ridge and threshold
        act as on an unweighted fit; equal weights give the unweighted fit) and passed to
        the fit as per-sample weights (:meth:`SINDYcModel.fit`, :meth:`DMDcModel.fit`). A
        cross-validated threshold or rank is chosen on the unweighted fitting data, and the
        model is then refitted with the weights and the chosen value. Recorded in the model's
        provenance (``weights``: file -> weight). None (default): unweighted.

    Returns
    -------
    IdentifyResult

    Raises
    ------
    DatasetError
        On unusable data or too few seeds, or weights that miss a fitting trajectory, name
        none, or are negative, not finite or all zero.
    ConfigError
        On bad options, or a local library without a topology.
    """
    if kind not in _KINDS:
        raise ConfigError(f"kind must be one of {_KINDS}, got {kind!r}")
    out = Path(out)
    dataset = load_dataset(list(paths))
    held = choose_holdout(dataset.seeds, holdout_seeds)
    fit_data, test_data = dataset.split_by_seed(held)
    scen = _scenario(scenario, dataset)
    per_trajectory = None if weights is None else _trajectory_weights(dataset, fit_data, weights)
    sample_weight = None if per_trajectory is None else _mean_one(fit_data, per_trajectory)

    started = time.perf_counter()
    selection: Selection | None = None
    model: SINDYcModel | DMDcModel
    if kind == "sindyc":
        config = sindyc_config or SINDYcConfig()
        changes: dict[str, Any] = {"library": library}
        if threshold is not None and threshold != "cv":
            changes["threshold"] = _number_option("threshold", threshold)
        if neighbourhood is not None:
            changes["neighbourhood"] = neighbourhood
        config = dataclasses.replace(config, **changes)
        topo = topology
        if config.library == "local" and topo is None:
            if scen is None:
                raise ConfigError(
                    "library='local' needs the network: pass scenario= (or a topology); the "
                    f"data's scenario {list(dataset.scenarios)} did not resolve"
                )
            topo = topology_from_scenario(scen)
        if threshold == "cv":
            model, selection = select_threshold(
                fit_data, config, topo, selection=selection_config, validation=validation_config
            )
            if sample_weight is not None:
                chosen = dataclasses.replace(config, threshold=float(model.config.threshold))
                model = SINDYcModel.fit(fit_data, chosen, topo, sample_weight=sample_weight)
        else:
            model = SINDYcModel.fit(fit_data, config, topo, sample_weight=sample_weight)
    else:
        config_d = dmdc_config or DMDcConfig()
        if rank is not None and rank != "cv":
            full = rank == "full"
            value = None if full else int(_number_option("rank", rank, integer=True))
            config_d = dataclasses.replace(config_d, rank=value)
        if rank == "cv":
            model, selection = select_rank(
                fit_data, config_d, selection=selection_config, validation=validation_config
            )
            if sample_weight is not None:
                chosen_d = dataclasses.replace(config_d, rank=model.config.rank)
                model = DMDcModel.fit(fit_data, chosen_d, sample_weight=sample_weight)
        else:
            model = DMDcModel.fit(fit_data, config_d, sample_weight=sample_weight)
    if selection is not None:
        model = dataclasses.replace(
            model, fit_info={**model.fit_info, "selection": selection.to_dict()}
        )
    fit_time = time.perf_counter() - started

    if target_config is None:
        fallback = scen.control.target_occupancy_pct if scen is not None else 15.0
        target_config = TargetConfig(fallback_pct=fallback)
    targets = estimate_targets(fit_data, target_config)
    report = validate(model, test_data, validation_config)

    stem = out.name[: -len(out.suffix)] if out.suffix else out.name
    if not report.accepted:
        stem += ".rejected"
        out = out.with_name(f"{stem}{out.suffix or '.json'}")
    report_path = out.with_name(f"{stem}.validation.json")
    figure_path = out.with_name(f"{stem}.derivative_fit.png")
    provenance = {
        "fit": fit_data.provenance(),
        "holdout": test_data.provenance(),
        "holdout_seeds": list(held),
        "library": getattr(model.config, "library", None),
        "scenario_file": str(scen.path) if scen is not None else None,
        "created_unix_s": time.time(),
    }
    if per_trajectory is not None:
        provenance["weights"] = {
            str(t.source or t.label()): w for t, w in zip(fit_data, per_trajectory, strict=True)
        }
    save_model(model, out, targets=targets, validation=report, provenance=provenance)
    plot_derivative_fit(model, test_data[0], figure_path)
    report_doc = {
        "model": str(out),
        "kind": model.kind,
        "fit_seeds": list(fit_data.seeds),
        "holdout_seeds": list(held),
        "fit_time_s": fit_time,
        "fit_info": dict(model.fit_info),
        "validation": report.to_dict(),
        "targets": [t.to_dict() for t in targets],
        "figure": str(figure_path),
    }
    report_path.write_text(
        json.dumps(json_ready(report_doc), indent=1, allow_nan=False) + "\n", encoding="utf-8"
    )
    return IdentifyResult(
        model=model,
        validation=report,
        targets=targets,
        model_path=out,
        report_path=report_path,
        figure_path=figure_path,
        fit_seeds=fit_data.seeds,
        holdout_seeds=held,
        fit_time_s=fit_time,
        selection=selection,
    )


def _trajectory_weights(
    dataset: Dataset, fit_data: Dataset, weights: Mapping[str | Path | int, float]
) -> list[float]:
    """The weight of each fitting trajectory (in ``fit_data``'s order) from ``weights``."""
    by_path: dict[str, float] = {}
    by_seed: dict[int, float] = {}
    for key, value in weights.items():
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise DatasetError(f"weight of {key!r} must be a number, got {value!r}")
        if not math.isfinite(float(value)) or value < 0:
            raise DatasetError(f"weight of {key!r} must be finite and >= 0, got {value!r}")
        if isinstance(key, bool):
            raise DatasetError(f"weights are keyed by trajectory file or seed, got {key!r}")
        if isinstance(key, numbers.Integral):
            by_seed[int(key)] = float(value)
        elif isinstance(key, (str, Path)):
            by_path[str(Path(key).resolve())] = float(value)
        else:
            raise DatasetError(f"weights are keyed by trajectory file or seed, got {key!r}")
    sources = {str(Path(t.source).resolve()) for t in dataset if t.source}
    unknown: list[object] = [*sorted(set(by_path) - sources)]
    unknown += [s for s in sorted(by_seed) if s not in dataset.seeds]
    if unknown:
        raise DatasetError(
            f"weights name {unknown}, which are not trajectories (files or seeds) of the data"
        )
    out: list[float] = []
    for traj in fit_data:
        source = str(Path(traj.source).resolve()) if traj.source else None
        if source is not None and source in by_path:
            out.append(by_path[source])
        elif traj.seed in by_seed:
            out.append(by_seed[traj.seed])
        else:
            raise DatasetError(
                f"no weight for the fitting trajectory {traj.label()}"
                + (f" ({traj.source})" if traj.source else "")
                + ": weights must give every fitting trajectory one, by file or seed"
            )
    return out


def _mean_one(fit_data: Dataset, per_trajectory: Sequence[float]) -> np.ndarray:
    """Per-sample weights of ``fit_data``, scaled to mean 1 over its transitions."""
    spread = fit_data.sample_weights(per_trajectory)
    mean = float(spread.mean())
    return spread if mean == 1.0 else spread / mean


def _number_option(name: str, value: Any, *, integer: bool = False) -> float:
    """A numeric ``threshold`` / ``rank`` option; the configs check its range."""
    kind = numbers.Integral if integer else numbers.Real
    if isinstance(value, bool) or not isinstance(value, kind):
        allowed = '"cv", "full" or an integer' if integer else '"cv" or a number'
        raise ConfigError(f"{name} must be {allowed}, got {value!r}")
    return float(value)
