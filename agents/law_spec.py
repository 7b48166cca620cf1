"""A local law as written on the command line (``alinea``, ``fixed:600``, ``pi-alinea+q``), built
for one meter of a scenario with the scenario's bounds, target and queue limit.

Both the in-process runner (one law per meter) and each agent process (its own meter's law) build
laws through :meth:`LawSpec.build`, so they run exactly the same law.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rampnet.agents.laws import LAW_NAMES, ControlLaw, make_law
from rampnet.agents.queue_override import QueueOverride
from rampnet.common.errors import ConfigError
from rampnet.common.rates import RateBounds
from rampnet.common.scenario import Scenario

__all__ = ["DEFAULT_FIXED_RATE_VEH_H", "LawSpec", "meter_target"]

DEFAULT_FIXED_RATE_VEH_H = 600.0


@dataclass(frozen=True)
class LawSpec:
    """A local law and its options.

    Attributes
    ----------
    name : str
        A name from :data:`rampnet.agents.laws.LAW_NAMES`.
    fixed_rate_veh_h : float or None
        Rate of a ``fixed`` law (veh/h).
    queue_override : bool
        Wrap the law in the queue override (limit from the meter's ``queue_limit_veh``).
    """

    name: str
    fixed_rate_veh_h: float | None = None
    queue_override: bool = False

    def __post_init__(self) -> None:
        if self.name not in LAW_NAMES:
            raise ConfigError(f"unknown local law {self.name!r}; laws: {list(LAW_NAMES)}")
        if self.name == "fixed" and self.fixed_rate_veh_h is None:
            object.__setattr__(self, "fixed_rate_veh_h", DEFAULT_FIXED_RATE_VEH_H)

    @classmethod
    def parse(cls, text: str) -> LawSpec:
        """Parse ``name[:rate][+q]``; only ``fixed`` takes a ``:rate`` (veh/h)."""
        label = text.strip()
        body, override = (label[:-2], True) if label.endswith("+q") else (label, False)
        name, _, arg = body.partition(":")
        if name not in LAW_NAMES:
            raise ConfigError(f"unknown local law {label!r}; laws: {list(LAW_NAMES)} "
                              f"(e.g. 'fixed:600', 'alinea+q' for queue override)")  # fmt: skip
        rate = None
        if name == "fixed" and arg:
            try:
                rate = float(arg)
            except ValueError:
                raise ConfigError(f"law {label!r}: {arg!r} is not a rate in veh/h") from None
        elif arg:
            raise ConfigError(f"law {label!r}: {name!r} takes no ':' parameter")
        return cls(name, rate, override)

    @property
    def label(self) -> str:
        rate = f":{self.fixed_rate_veh_h:g}" if self.name == "fixed" else ""
        return f"{self.name}{rate}{'+q' if self.queue_override else ''}"

    def build(
        self, scenario: Scenario, meter_index: int, target_pct: float | None = None
    ) -> ControlLaw:
        """A fresh law for meter ``meter_index`` of ``scenario``.

        ``target_pct`` overrides the scenario's ô for the ALINEA laws (a per-station target,
        see ``target = "auto"`` in :class:`rampnet.common.scenario.ControlSettings`).
        """
        control = scenario.control
        meter = scenario.meters[meter_index]
        params: dict[str, object] = {}
        if self.name == "fixed":
            params["rate_veh_h"] = self.fixed_rate_veh_h
        elif self.name == "fl-alinea":
            station = scenario.stations[scenario.station_index(meter.station)]
            params["n_lanes"] = len(station.loops)
        elif self.name in ("alinea", "pi-alinea"):
            params["target_occupancy_pct"] = (
                control.target_occupancy_pct if target_pct is None else target_pct
            )
        law = make_law(self.name, RateBounds(control.r_min_veh_h, control.r_max_veh_h), **params)
        if self.queue_override:
            if meter.queue_limit_veh is None:
                raise ConfigError(
                    f"law {self.label!r}: meter {meter.id!r} has no queue_limit_veh in scenario "
                    f"{scenario.name!r}"
                )
            wait = scenario.wait_limits_s[scenario.meter_ids.index(meter.id)]
            law = QueueOverride(law, meter.queue_limit_veh, control.interval_s, wait)
        return law

    def build_all(
        self, scenario: Scenario, station_targets_pct: Sequence[float] | np.ndarray | None = None
    ) -> list[ControlLaw]:
        """One fresh law per meter, in scenario order.

        ``station_targets_pct`` (shape (n,), %): each law regulates its station to its entry.
        """
        return [
            self.build(scenario, i, meter_target(scenario, i, station_targets_pct))
            for i in range(len(scenario.meters))
        ]


def meter_target(
    scenario: Scenario, meter_index: int, station_targets_pct: Sequence[float] | np.ndarray | None
) -> float | None:
    """The target of the station meter ``meter_index`` reads, or None without per-station ones."""
    if station_targets_pct is None:
        return None
    station = scenario.meters[meter_index].station
    return float(station_targets_pct[scenario.station_index(station)])
