"""Meters that run only when needed: switched on and off by their station, with hysteresis.

Field practice (Minnesota's meters, for one, run only when congestion calls for them): a meter is
dark (all green) in free flow and switches on when its downstream station's occupancy (or flow)
reaches an *on* threshold; it switches off again only once the reading falls below a lower *off*
threshold, so that a reading hovering around one threshold does not switch the meter every
interval. Every law and the MPC run unchanged beneath it: while a meter is dark its law still
sees every measurement (the applied rate it reads is r_max, what a dark meter lets through), and
the interval after it switches on the law's rate applies.

A reading that is unusable (NaN, infinite, negative) keeps the meter as it was.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rampnet.common.errors import ConfigError, ScenarioError

__all__ = ["ACTIVATION_MODES", "ActivationSettings", "MeterActivation"]

#: What switches a meter: ``always`` (it is never dark), or its station's ``occupancy`` (%) or
#: ``flow`` (veh/h, summed over the station's lanes).
ACTIVATION_MODES = ("always", "occupancy", "flow")


@dataclass(frozen=True)
class ActivationSettings:
    """When meters run.

    Parameters
    ----------
    mode : {"always", "occupancy", "flow"}
        What switches a meter (:data:`ACTIVATION_MODES`).
    on : float or None
        The reading at or above which a dark meter switches on (% or veh/h).
    off : float or None
        The reading below which a running meter switches off, below ``on``.

    Raises
    ------
    ScenarioError
        An unknown mode, a threshold missing, negative or not finite, or ``off >= on``.
    """

    mode: str = "always"
    on: float | None = None
    off: float | None = None

    def __post_init__(self) -> None:
        where = "[control] activation"
        if self.mode not in ACTIVATION_MODES:
            raise ScenarioError(
                f"{where} must be one of {list(ACTIVATION_MODES)}, got {self.mode!r}"
            )
        if self.mode == "always":
            if self.on is not None or self.off is not None:
                raise ScenarioError(
                    f'{where} = "always" takes no thresholds, got activation_on = {self.on!r}, '
                    f"activation_off = {self.off!r}"
                )
            return
        for name, value in (("activation_on", self.on), ("activation_off", self.off)):
            if (
                value is None
                or isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
                or value < 0
            ):
                raise ScenarioError(
                    f"{where} = {self.mode!r} needs {name}, a finite number >= 0, got {value!r}"
                )
        if self.mode == "occupancy" and float(self.on) > 100.0:  # type: ignore[arg-type]
            raise ScenarioError(f"[control] activation_on = {self.on} % is above 100 %")
        if not float(self.off) < float(self.on):  # type: ignore[arg-type]
            raise ScenarioError(
                f"[control] activation_off = {self.off} must be below activation_on = {self.on} "
                f"(hysteresis: off below on)"
            )

    @property
    def always(self) -> bool:
        return self.mode == "always"


class MeterActivation:
    """One meter's on/off state under :class:`ActivationSettings`.

    Parameters
    ----------
    settings : ActivationSettings
    active : bool
        The state before the first reading (default: dark, unless ``mode = "always"``).
    """

    def __init__(self, settings: ActivationSettings, active: bool = False) -> None:
        if not isinstance(settings, ActivationSettings):
            raise ConfigError(f"MeterActivation needs ActivationSettings, got {settings!r}")
        self.settings = settings
        self.active = True if settings.always else bool(active)

    def update(self, occupancy_pct: float, flow_veh_h: float) -> bool:
        """Take the interval's station reading; return whether the meter runs next interval.

        Parameters
        ----------
        occupancy_pct : float
            The downstream station's occupancy over the interval (%).
        flow_veh_h : float
            Its flow (veh/h).
        """
        settings = self.settings
        if settings.always:
            return True
        value = occupancy_pct if settings.mode == "occupancy" else flow_veh_h
        try:
            reading = float(value)
        except (TypeError, ValueError):
            return self.active
        if not math.isfinite(reading) or reading < 0:
            return self.active
        if self.active and reading < float(settings.off):  # type: ignore[arg-type]
            self.active = False
        elif not self.active and reading >= float(settings.on):  # type: ignore[arg-type]
            self.active = True
        return self.active

    def reset(self, active: bool = False) -> None:
        """Back to the state before the first reading."""
        self.active = True if self.settings.always else bool(active)
