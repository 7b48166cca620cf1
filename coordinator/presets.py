"""MPC presets: the whole MPC configuration of a controller, built from its scenario and model.

``study``
    The study's formulation unchanged (the paper cited in README): occupancy tracking with
    Q = P = I, R = 0, N = 4, soft bounds 0..80 %, the scenario's target (its uniform ô, or
    per-station targets when the scenario says ``target = "auto"``).
``rampnet``
    The study's tracking, made ramp-aware (:mod:`rampnet.coordinator.mpc.config`): per metered ramp
    a queue state w (vehicles on the ramp plus those waiting to enter, w_{k+1} = w_k + T (d_k −
    q_k), demand estimated from the counts), with the ramp's storage (the scenario's
    ``queue_limit_veh``, else the ramp length's) as a soft upper bound, at ``queue_penalty`` per
    vehicle over, wherever r_max could bring the queue back within it over the horizon
    (``queue_limits_where = "reachable"``). Chosen on tuning seeds 201 and 202 of ``glendale`` among
    the options BENCHMARKS.md ("Coordination that pays") lists: with the bounds where reachable, as
    TTS-efficient as ``study`` there (−3.4 % against ALINEA), where the first rule, bounds wherever
    d < r_max (``"servable"``), cost 0.9 points; offset-free prediction and the economic TTS
    objective lost. Since then (issues 24 and 25, not re-evaluated on those seeds): its QPs to
    OSQP 1e-6, polished, with the queues scaled inside the QP (``queue_scale``), and each meter's
    wait limit (the scenario's ``wait_limits_s``) as wait rows where reachable
    (``wait_limits_s``, ``wait_limits_where``).

Both the in-process runner and the coordinator process build their MPC here, so a preset means
the same thing in ``rampnet compare`` and ``rampnet launch``.

What each preset feeds the model as u: ``study`` the commanded rates; ``rampnet`` the served flows q
(the rate capped by what the ramp's queue holds,
:class:`~rampnet.coordinator.mpc.augment.RampQueueModel`). A model says what it was fitted on in
``fit_info["input_kind"]``: ``"rate"`` (the default) or ``"served"`` (``rampnet compare
--train-input served``; :mod:`rampnet.coordinator.identification.dataset`). A served-flow model
matches ``rampnet``; under ``study`` it takes each commanded rate for a flow the ramp delivers in
full, also where the queue cannot supply it. Neither preset checks the model's input kind.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rampnet.common.errors import ConfigError
from rampnet.common.scenario import Scenario
from rampnet.coordinator.mpc.config import DEFAULT_PRESET, PRESETS, MPCConfig, PresetName

if TYPE_CHECKING:
    from rampnet.coordinator.identification.model_io import SavedModel

__all__ = ["DEFAULT_PRESET", "PRESETS", "PresetName", "RAMPNET", "mpc_config"]


#: The ``rampnet`` preset's settings beyond the study's and what the scenario gives.
RAMPNET: Mapping[str, Any] = {
    "ramp_queues": True,
    "queue_penalty": 5.0,
    "queue_limits_where": "reachable",
    # with the queues scaled inside the QP (MPCConfig.queue_scale), OSQP to 1e-6 and polished:
    # the plans of the converged QPs (within 2 veh/h of OSQP at 1e-8 on every recorded glendale
    # state) in 0.6x the time of the QP in vehicles at 1e-5 (BENCHMARKS.md, "Solve time:
    # conditioning the QP")
    "osqp_eps_abs": 1.0e-6,
    "osqp_eps_rel": 1.0e-6,
    "osqp_polish": True,
}


def _model_targets(
    path: Path | None, saved: SavedModel | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Per-station (target %, critical occupancy %, capacity veh/h) saved with a model, if any
    (from ``saved``, the file already read, else read from ``path``)."""
    if saved is None:
        if path is None:
            return None
        from rampnet.coordinator.identification.model_io import read_model_file

        saved = read_model_file(path)
    if saved.targets is None:
        return None
    target = np.array([t.target_pct for t in saved.targets], dtype=float)
    crit = np.array([t.fd.critical_pct if t.fd else t.target_pct for t in saved.targets])
    cap = np.array([t.fd.capacity_veh_h if t.fd else 0.0 for t in saved.targets])
    return target, crit, cap


def mpc_config(
    preset: str,
    scenario: Scenario,
    model_path: str | Path | None = None,
    *,
    overrides: Mapping[str, Any] | None = None,
    targets_pct: Sequence[float] | np.ndarray | None = None,
    saved: SavedModel | None = None,
) -> MPCConfig:
    """The MPC configuration of ``preset`` for a scenario and its controller's model file.

    Parameters
    ----------
    preset : {"study", "rampnet"}
    scenario : Scenario
        Supplies the rate bounds, the control interval, the target setting, the meters' queue
        limits and (read from its network) the stations' segments and the ramps' storage.
    model_path : path, optional
        The controller's model file: per-station targets saved with it.
    overrides : mapping, optional
        :class:`MPCConfig` fields to set after the preset (the preset name becomes
        ``"<preset>+custom"``).
    targets_pct : array_like of shape (n,), optional
        Under ``target = "auto"``: the per-station targets already resolved for the run (%), so
        that no file is read for them here; default: read from the scenario's ``targets_file``
        or the model file. Unused under ``target = "fixed"``.
    saved : SavedModel, optional
        The model file ``model_path`` already read
        (:func:`~rampnet.coordinator.identification.model_io.read_model_file`): its saved targets
        and fundamental-diagram fits are taken from it instead of reading the file again.

    Raises
    ------
    ConfigError
        An unknown preset or override field, or a setting the config rejects.
    """
    if preset not in PRESETS:
        raise ConfigError(f"unknown MPC preset {preset!r}; choose from {list(PRESETS)}")
    control = scenario.control
    path = None if model_path is None else Path(model_path)
    base: dict[str, Any] = {
        "preset": preset,
        "r_min": control.r_min_veh_h,
        "r_max": control.r_max_veh_h,
        "interval_s": float(control.interval_s),
    }
    if control.target != "auto":
        base["target"] = control.target_occupancy_pct
    elif targets_pct is not None:
        base["target"] = tuple(float(t) for t in targets_pct)
    else:
        from rampnet.coordinator.identification.model_io import station_targets

        base["target"] = tuple(station_targets(scenario, path, saved=saved))
    if preset == "rampnet":
        from rampnet.networks.geometry import scenario_geometry

        geometry = scenario_geometry(scenario)
        limits = [
            meter.queue_limit_veh if meter.queue_limit_veh is not None else float(storage)
            for meter, storage in zip(scenario.meters, geometry.storage_veh, strict=True)
        ]
        base.update(RAMPNET)
        # the economic terms' data, for overrides that switch them on (tts_weight, ...)
        base.update(
            queue_limits=tuple(float(v) for v in limits),
            vehicles_per_pct=tuple(geometry.vehicles_per_pct),
            wait_limits_s=tuple(float(w) for w in scenario.wait_limits_s),
        )
        fits = _model_targets(path, saved)
        if fits is not None and np.all(fits[2] > 0):
            base.update(fd_critical_pct=tuple(fits[1]), fd_capacity_veh_h=tuple(fits[2]))
    if overrides:
        names = {f.name for f in dataclasses.fields(MPCConfig)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise ConfigError(f"unknown MPC setting(s) {unknown}")
        base.update(overrides)
        base["preset"] = f"{preset}+custom"
    return MPCConfig(**base)
