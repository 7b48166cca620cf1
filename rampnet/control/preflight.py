"""Every input of a run checked before anything starts: the scenario against its network, each
controller built once (its rate, settings, model or policy file), and each model file's
validation verdict.

``rampnet compare`` and ``rampnet launch`` call :func:`preflight` before they create the results
folder, so a wrong id or value fails in a second with a message that names it, and leaves
nothing behind that looks like a result.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rampnet.common.errors import ModelError, RampnetError
from rampnet.common.scenario import Scenario
from rampnet.control.specs import MPC_KINDS, ControllerSpec
from rampnet.networks.check import check_network

__all__ = ["ModelVerdict", "model_verdict", "preflight"]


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
