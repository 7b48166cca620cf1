"""Admissible metering rates: what the laws clip to and what the bridge accepts."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rampnet.common.checks import config_real
from rampnet.common.errors import ConfigError, RateOutOfRangeError

__all__ = ["RateBounds"]


@dataclass(frozen=True)
class RateBounds:
    """Admissible metering rates of one ramp meter.

    Parameters
    ----------
    r_min_veh_h : float, default 200.0
        Lowest rate the meter may command (veh/h), > 0.
    r_max_veh_h : float, default 1800.0
        Highest rate (veh/h), > ``r_min_veh_h``; with a 2 s green, 1800 veh/h means no red.

    Raises
    ------
    ConfigError
        If a bound is not a finite real number or ``0 < r_min < r_max`` does not hold.
    """

    r_min_veh_h: float = 200.0
    r_max_veh_h: float = 1800.0

    def __post_init__(self) -> None:
        lo = config_real("RateBounds", "r_min_veh_h", self.r_min_veh_h)
        hi = config_real("RateBounds", "r_max_veh_h", self.r_max_veh_h)
        if not 0.0 < lo < hi:
            raise ConfigError(
                f"RateBounds needs 0 < r_min_veh_h < r_max_veh_h, got r_min_veh_h={lo!r}, "
                f"r_max_veh_h={hi!r}"
            )
        object.__setattr__(self, "r_min_veh_h", lo)
        object.__setattr__(self, "r_max_veh_h", hi)

    def contains(self, rate_veh_h: float) -> bool:
        """Whether ``rate_veh_h`` (veh/h) is finite and within ``[r_min, r_max]``."""
        return math.isfinite(rate_veh_h) and self.r_min_veh_h <= rate_veh_h <= self.r_max_veh_h

    def clip(self, rate_veh_h: float) -> float:
        """Clip a non-NaN rate (veh/h, may be infinite) to ``[r_min, r_max]``.

        Raises
        ------
        RateOutOfRangeError
            If ``rate_veh_h`` is NaN (there is nothing sensible to clip it to).
        """
        if math.isnan(rate_veh_h):
            raise RateOutOfRangeError("cannot clip a NaN metering rate")
        return min(self.r_max_veh_h, max(self.r_min_veh_h, float(rate_veh_h)))

    def __str__(self) -> str:
        return f"[{self.r_min_veh_h:g}, {self.r_max_veh_h:g}] veh/h"
