"""Controller specs of the command line (``none``, ``fixed:600``, ``alinea+q``, ``sindyc-mpc`` …).

A spec names a local law from :mod:`agents.laws`, optionally with a parameter after a colon
(``fixed:600`` for a fixed rate of 600 veh/h) and ``+q`` to wrap it in the queue override, whose
limit per meter comes from the scenario's ``queue_limit_veh``; or an MPC: ``sindyc-mpc`` (SQP on
a SINDYc model) or ``dmd-mpc`` (one QP on a DMDc model), with the model file after a colon
(``sindyc-mpc:model.json``) or, without one, a model that ``rampnet compare`` identifies first
from ALINEA runs on training seeds. MPC controllers fall back to ALINEA (with ``+q``, ALINEA with
queue override) for any step whose solve fails.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from agents.laws import LAW_NAMES, ControlLaw, RateBounds, make_law
from agents.queue_override import QueueOverride
from coordinator.mpc import MPCConfig
from rampnet.errors import ConfigError
from rampnet.step_controllers import LocalLawsController, MPCController, StepController
from sim.scenario import Scenario

__all__ = ["MPC_KINDS", "ControllerSpec", "parse_controllers"]

_DEFAULT_FIXED_RATE_VEH_H = 600.0
#: MPC controller names and the model kind each one needs.
MPC_KINDS: dict[str, str] = {"sindyc-mpc": "sindyc", "dmd-mpc": "dmdc"}


@dataclass(frozen=True)
class ControllerSpec:
    """A parsed controller spec.

    Attributes
    ----------
    label : str
        The spec as written, used as the ``controller`` column of every result file.
    law : str
        A name from :data:`agents.laws.LAW_NAMES`, or from :data:`MPC_KINDS`.
    fixed_rate_veh_h : float or None
        Rate of a ``fixed`` controller (veh/h).
    queue_override : bool
        Wrap the local law (for an MPC: its ALINEA fallback) in the queue override.
    model_path : Path or None
        Model file of an MPC controller (None: to be identified first).
    mpc_config : MPCConfig or None
        MPC settings (None: the study's, with the scenario's bounds and target).
    """

    label: str
    law: str
    fixed_rate_veh_h: float | None = None
    queue_override: bool = False
    model_path: Path | None = None
    mpc_config: MPCConfig | None = None

    @property
    def is_mpc(self) -> bool:
        return self.law in MPC_KINDS

    @classmethod
    def parse(cls, text: str) -> ControllerSpec:
        label = text.strip()
        body, override = (label[:-2], True) if label.endswith("+q") else (label, False)
        name, _, arg = body.partition(":")
        if name not in LAW_NAMES and name not in MPC_KINDS:
            raise ConfigError(
                f"unknown controller {label!r}; choose from {[*LAW_NAMES, *MPC_KINDS]} "
                f"(e.g. 'fixed:600', 'alinea+q' for queue override, 'sindyc-mpc:model.json')"
            )
        rate, model = None, None
        if name == "fixed":
            try:
                rate = float(arg) if arg else _DEFAULT_FIXED_RATE_VEH_H
            except ValueError:
                raise ConfigError(f"controller {label!r}: {arg!r} is not a rate in veh/h") from None
        elif name in MPC_KINDS:
            model = Path(arg) if arg else None
            if model is not None and not model.is_file():
                raise ConfigError(f"controller {label!r}: model file {arg!r} does not exist")
        elif arg:
            raise ConfigError(f"controller {label!r}: {name!r} takes no ':' parameter")
        return cls(label=label, law=name, fixed_rate_veh_h=rate, queue_override=override,
                   model_path=model)  # fmt: skip

    def _laws(self, scenario: Scenario, name: str) -> list[ControlLaw]:
        control = scenario.control
        bounds = RateBounds(control.r_min_veh_h, control.r_max_veh_h)
        laws: list[ControlLaw] = []
        for meter in scenario.meters:
            params: dict[str, object] = {}
            if name == "fixed":
                params["rate_veh_h"] = self.fixed_rate_veh_h
            elif name == "fl-alinea":
                station = scenario.stations[scenario.station_index(meter.station)]
                params["n_lanes"] = len(station.loops)
            elif name in ("alinea", "pi-alinea"):
                params["target_occupancy_pct"] = control.target_occupancy_pct
            law = make_law(name, bounds, **params)
            if self.queue_override:
                if meter.queue_limit_veh is None:
                    raise ConfigError(
                        f"controller {self.label!r}: meter {meter.id!r} has no queue_limit_veh "
                        f"in scenario {scenario.name!r}"
                    )
                law = QueueOverride(law, meter.queue_limit_veh, control.interval_s)
            laws.append(law)
        return laws

    def default_mpc_config(self, scenario: Scenario) -> MPCConfig:
        """The study's MPC (N = 4, Q = P = I, R = 0) with the scenario's bounds and target."""
        control = scenario.control
        return MPCConfig(
            target=control.target_occupancy_pct,
            r_min=control.r_min_veh_h,
            r_max=control.r_max_veh_h,
        )

    def build(self, scenario: Scenario) -> StepController:
        """A fresh controller for ``scenario`` (laws in scenario order)."""
        if not self.is_mpc:
            return LocalLawsController(scenario, self._laws(scenario, self.law))
        if self.model_path is None:
            raise ConfigError(f"controller {self.label!r} has no model file yet")
        from coordinator.model_io import load_model

        model = load_model(
            self.model_path,
            expect_stations=scenario.station_ids,
            expect_meters=scenario.meter_ids,
            expect_kind=MPC_KINDS[self.law],
        )
        fallback = LocalLawsController(scenario, self._laws(scenario, "alinea"))
        config = self.mpc_config or self.default_mpc_config(scenario)
        return MPCController(scenario, model, fallback, config, linear=self.law == "dmd-mpc")


def parse_controllers(text: str) -> list[ControllerSpec]:
    """Parse a comma-separated list of controller specs; duplicates are rejected."""
    specs = [ControllerSpec.parse(part) for part in text.split(",") if part.strip()]
    if not specs:
        raise ConfigError("no controller given")
    labels = [s.label for s in specs]
    if len(set(labels)) != len(labels):
        raise ConfigError(f"a controller is listed twice: {labels}")
    return specs
