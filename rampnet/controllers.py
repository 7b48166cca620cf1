"""Controller specs of the command line (``none``, ``fixed:600``, ``alinea``, ``alinea+q`` …).

A spec names a local law from :mod:`agents.laws`, optionally with a parameter after a colon
(``fixed:600`` for a fixed rate of 600 veh/h) and ``+q`` to wrap it in the queue override, whose
limit per meter comes from the scenario's ``queue_limit_veh``.
"""

from __future__ import annotations

from dataclasses import dataclass

from agents.laws import LAW_NAMES, ControlLaw, RateBounds, make_law
from agents.queue_override import QueueOverride
from rampnet.errors import ConfigError
from sim.scenario import Scenario

__all__ = ["ControllerSpec", "parse_controllers"]

_DEFAULT_FIXED_RATE_VEH_H = 600.0


@dataclass(frozen=True)
class ControllerSpec:
    """A parsed controller spec.

    Attributes
    ----------
    label : str
        The spec as written, used as the ``controller`` column of every result file.
    law : str
        A name from :data:`agents.laws.LAW_NAMES`.
    fixed_rate_veh_h : float or None
        Rate of a ``fixed`` controller (veh/h).
    queue_override : bool
        Wrap the law in :class:`agents.queue_override.QueueOverride`.
    """

    label: str
    law: str
    fixed_rate_veh_h: float | None = None
    queue_override: bool = False

    @classmethod
    def parse(cls, text: str) -> ControllerSpec:
        label = text.strip()
        body, override = (label[:-2], True) if label.endswith("+q") else (label, False)
        name, _, arg = body.partition(":")
        if name not in LAW_NAMES:
            raise ConfigError(
                f"unknown controller {label!r}; choose from {list(LAW_NAMES)} "
                f"(e.g. 'fixed:600', 'alinea', 'alinea+q' for queue override)"
            )
        rate = None
        if name == "fixed":
            try:
                rate = float(arg) if arg else _DEFAULT_FIXED_RATE_VEH_H
            except ValueError:
                raise ConfigError(f"controller {label!r}: {arg!r} is not a rate in veh/h") from None
        elif arg:
            raise ConfigError(f"controller {label!r}: {name!r} takes no ':' parameter")
        return cls(label=label, law=name, fixed_rate_veh_h=rate, queue_override=override)

    def build(self, scenario: Scenario) -> list[ControlLaw]:
        """One fresh law per meter of ``scenario``, in scenario order."""
        control = scenario.control
        bounds = RateBounds(control.r_min_veh_h, control.r_max_veh_h)
        laws: list[ControlLaw] = []
        for meter in scenario.meters:
            params: dict[str, object] = {}
            if self.law == "fixed":
                params["rate_veh_h"] = self.fixed_rate_veh_h
            elif self.law == "fl-alinea":
                station = scenario.stations[scenario.station_index(meter.station)]
                params["n_lanes"] = len(station.loops)
            elif self.law in ("alinea", "pi-alinea"):
                params["target_occupancy_pct"] = control.target_occupancy_pct
            law = make_law(self.law, bounds, **params)
            if self.queue_override:
                if meter.queue_limit_veh is None:
                    raise ConfigError(
                        f"controller {self.label!r}: meter {meter.id!r} has no queue_limit_veh "
                        f"in scenario {scenario.name!r}"
                    )
                law = QueueOverride(law, meter.queue_limit_veh, control.interval_s)
            laws.append(law)
        return laws


def parse_controllers(text: str) -> list[ControllerSpec]:
    """Parse a comma-separated list of controller specs; duplicates are rejected."""
    specs = [ControllerSpec.parse(part) for part in text.split(",") if part.strip()]
    if not specs:
        raise ConfigError("no controller given")
    labels = [s.label for s in specs]
    if len(set(labels)) != len(labels):
        raise ConfigError(f"a controller is listed twice: {labels}")
    return specs
