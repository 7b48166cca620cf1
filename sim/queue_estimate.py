"""A ramp's queue estimated from two loops: count balance corrected by the entrance occupancy.

After Vigos, Papageorgiou and Wang, "Real-time estimation of vehicle-count within signalized
links", *Transportation Research Part C* 16 (2008): the vehicles N between a loop at the ramp's
entrance (the queue detector) and one at its meter (the passage detector) follow the count
balance, the process of a scalar Kalman filter,

    N(k) = N(k-1) + c_in(k) - c_out(k),     variance growing by (s (c_in + c_out))^2 + f^2,

whose miscounts (a loop that misses a vehicle now and then) accumulate without bound. Its drift is
corrected with a measurement of N from the entrance loop's time occupancy o (%): a lane of
L metres in traffic of uniform density holds ``y = L o / (100 l)`` vehicles (l: vehicle length
plus loop length), the linear relation N = a o of the paper with a = L / (100 l), b = 0. The
occupancy is a mean over the interval, so y measures the interval's mean vehicles, taken as the
mean of the balance at its two ends.

The relation holds when the ramp's traffic is uniform: when the queue reaches the entrance loop
(its occupancy at least ``queue_occupancy_pct``) and when the ramp has no standing queue (the
meter offered greens that no vehicle took, or a dark meter's vehicles passed it at speed). Then
the measurement corrects the estimate both ways. In between, a queue standing at the meter but
short of the entrance, the loop sees the arrivals' free-flow density and y undercounts the
queue: the measurement is then only a lower bound, applied when the estimate falls below it.
The estimate stays within [0, storage], the storage being the vehicles the stretch between the
loops holds at standstill.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from rampnet.common.errors import ConfigError
from rampnet.common.queue_estimate import QueueEstimateSettings

__all__ = ["LoopCounts", "QueueEstimator", "count_balance", "estimate_series"]


@dataclass(frozen=True)
class LoopCounts:
    """What a meter's two loops and its signal gave over one control interval.

    Attributes
    ----------
    count_in_veh, count_out_veh : float
        Vehicles that passed the queue (entrance) loop and the passage loop (veh).
    occupancy_in_pct : float
        Time occupancy of the entrance loop over the interval (%).
    greens : int or None
        Green onsets the meter offered in the interval; None for a dark meter.
    passage_speed_m_s : float
        Mean speed of the vehicles that passed the passage loop (m/s); NaN when none did.
    """

    count_in_veh: float
    count_out_veh: float
    occupancy_in_pct: float
    greens: int | None
    passage_speed_m_s: float = math.nan


class QueueEstimator:
    """The Kalman filter of one ramp (see the module docstring).

    Parameters
    ----------
    length_m : float
        Lane length between the queue loop and the passage loop (m), > 0.
    settings : QueueEstimateSettings
    occupancy : bool
        Correct the count balance with the occupancy measurement (default); False gives the
        count balance alone, clipped to [0, storage].

    Attributes
    ----------
    estimate_veh : float
        The current estimate (veh); 0 at the start (SUMO starts with an empty network).
    variance_veh2 : float
        Its variance (veh²).
    """

    def __init__(
        self, length_m: float, settings: QueueEstimateSettings, *, occupancy: bool = True
    ) -> None:
        if not (isinstance(length_m, (int, float)) and math.isfinite(length_m) and length_m > 0):
            raise ConfigError(f"QueueEstimator: length_m must be > 0 m, got {length_m!r}")
        self.length_m = float(length_m)
        self.settings = settings
        self.occupancy = occupancy
        self.estimate_veh = 0.0
        self.variance_veh2 = 0.0

    @property
    def storage_veh(self) -> float:
        """Vehicles the stretch between the loops holds at standstill (veh)."""
        return self.length_m / self.settings.jam_spacing_m

    def occupancy_veh(self, occupancy_pct: float) -> float:
        """The vehicles a uniform density at the entrance loop's occupancy puts between the
        loops (veh): ``L o / (100 l)``."""
        return self.length_m * occupancy_pct / (100.0 * self.settings.vehicle_length_m)

    def regime(self, counts: LoopCounts) -> str:
        """How the interval's occupancy measures the ramp: ``queue`` (the queue covers the
        entrance loop), ``free`` (no standing queue), else ``bound`` (a lower bound only)."""
        s = self.settings
        if counts.occupancy_in_pct >= s.queue_occupancy_pct:
            return "queue"
        if counts.greens is None:
            speed = counts.passage_speed_m_s
            free = counts.count_out_veh == 0 or (
                math.isfinite(speed) and speed >= s.free_passage_speed_m_s
            )
        else:
            unused = counts.greens - counts.count_out_veh
            free = unused >= max(s.unused_greens, s.unused_green_share * counts.greens)
        return "free" if free else "bound"

    def update(self, counts: LoopCounts) -> float:
        """Take one interval's loop counts; returns the estimate at its end (veh)."""
        s = self.settings
        previous = self.estimate_veh
        predicted = previous + counts.count_in_veh - counts.count_out_veh
        counted = counts.count_in_veh + counts.count_out_veh
        variance = (
            self.variance_veh2 + (s.count_error_share * counted) ** 2 + s.count_error_floor_veh**2
        )
        if self.occupancy:
            measured = self.occupancy_veh(counts.occupancy_in_pct)
            mean = 0.5 * (previous + predicted)
            regime = self.regime(counts)
            measured = min(measured, self.storage_veh)
            if regime != "bound" or mean < measured:
                sd = s.occupancy_sd_veh + s.occupancy_sd_share * measured
                gain = variance / (variance + sd**2)
                predicted += gain * (measured - mean)
                variance *= 1.0 - gain
        self.estimate_veh = float(min(max(predicted, 0.0), self.storage_veh))
        self.variance_veh2 = float(variance)
        return self.estimate_veh


def estimate_series(
    counts: Iterable[LoopCounts],
    length_m: float,
    settings: QueueEstimateSettings,
    *,
    occupancy: bool = True,
) -> np.ndarray:
    """Run a fresh :class:`QueueEstimator` over a sequence of intervals.

    Returns
    -------
    ndarray, shape (len(counts),)
        The estimate at the end of each interval (veh).
    """
    estimator = QueueEstimator(length_m, settings, occupancy=occupancy)
    return np.array([estimator.update(c) for c in counts], dtype=float)


def count_balance(
    counts: Iterable[LoopCounts], length_m: float, settings: QueueEstimateSettings
) -> np.ndarray:
    """The count balance alone (no occupancy correction) over a sequence of intervals (veh)."""
    return estimate_series(counts, length_m, settings, occupancy=False)
