"""Ramp-meter actuation: one vehicle per green, green M_G, red (3600 - r M_G) / r.

A meter's plan for one control interval is a boolean green mask over the interval's SUMO steps.
Green onsets are spaced 3600 / r s apart on a continuous clock and rounded to whole steps, so the
mean rate is exact even when the red time is not a whole number of steps, and the phase carries
across interval boundaries. Every meter on one traffic light is merged into a single program that
SUMO runs on its own for the whole interval: no per-step Python calls are needed to actuate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rampnet.common.errors import RateOutOfRangeError

__all__ = ["MeterClock", "check_rate", "program_phases"]


def check_rate(meter_id: str, rate_veh_h: float, r_min_veh_h: float, r_max_veh_h: float) -> float:
    """Validate a commanded metering rate.

    Parameters
    ----------
    meter_id : str
        Meter the rate is for (named in the error).
    rate_veh_h : float
        Commanded rate (veh/h).
    r_min_veh_h, r_max_veh_h : float
        Bounds (veh/h).

    Returns
    -------
    float
        The rate, unchanged.

    Raises
    ------
    RateOutOfRangeError
        If the rate is not a finite number within [r_min, r_max]. It is never clipped silently.
    """
    try:
        value = float(rate_veh_h)
    except (TypeError, ValueError):
        raise RateOutOfRangeError(
            f"meter {meter_id!r}: rate {rate_veh_h!r} is not a number (veh/h)"
        ) from None
    if not math.isfinite(value) or not r_min_veh_h - 1e-9 <= value <= r_max_veh_h + 1e-9:
        raise RateOutOfRangeError(
            f"meter {meter_id!r}: rate {rate_veh_h!r} veh/h is outside "
            f"[{r_min_veh_h}, {r_max_veh_h}] veh/h"
        )
    return value


@dataclass
class MeterClock:
    """The green schedule of one meter, carried from interval to interval.

    Parameters
    ----------
    green_steps : int
        Green time per vehicle in SUMO steps.
    step_length_s : float
        SUMO step (s).
    """

    green_steps: int
    step_length_s: float
    next_onset: float = 0.0  # absolute time of the next green onset, in steps
    carry_green: int = 0  # steps of a green that started before the interval boundary

    def dark(self, start: int, n_steps: int) -> np.ndarray:
        """All-green mask for steps [start, start + n_steps) (meter switched off)."""
        self.next_onset = float(start + n_steps)
        self.carry_green = 0
        return np.ones(n_steps, dtype=bool)

    def plan(self, start: int, n_steps: int, rate_veh_h: float) -> np.ndarray:
        """Green mask for steps [start, start + n_steps) at ``rate_veh_h``.

        Parameters
        ----------
        start : int
            First step of the interval (absolute step number).
        n_steps : int
            Steps in the interval.
        rate_veh_h : float
            Validated metering rate (veh/h), > 0.

        Returns
        -------
        numpy.ndarray of bool, shape (n_steps,)
        """
        cycle = 3600.0 / (rate_veh_h * self.step_length_s)
        mask = np.zeros(n_steps, dtype=bool)
        mask[: min(self.carry_green, n_steps)] = True
        # After a rate increase the next green should not wait out the old, longer cycle.
        onset = min(self.next_onset, start + cycle)
        if round(onset) < start:
            onset = float(start)
        end = start + n_steps
        self.carry_green = 0
        while round(onset) < end:
            first = round(onset) - start
            mask[max(first, 0) : first + self.green_steps] = True
            overflow = first + self.green_steps - n_steps
            if overflow > 0:
                self.carry_green = overflow
            onset += cycle
        self.next_onset = onset
        return mask


def program_phases(
    held_state: str,
    green_masks: list[tuple[tuple[int, ...], str, np.ndarray]],
    step_length_s: float,
) -> list[tuple[float, str]]:
    """Merge the meters of one traffic light into a list of (duration s, state) phases.

    Parameters
    ----------
    held_state : str
        The light's signal string with every ramp link red and every other link at its held state.
    green_masks : list of (link indices, green char, mask of shape (n_steps,))
        One entry per meter on this light.
    step_length_s : float
        SUMO step (s).

    Returns
    -------
    list of (float, str)
        Consecutive phases covering the interval.
    """
    n_steps = len(green_masks[0][2])
    base = np.array(list(held_state), dtype="<U1")
    states = np.tile(base, (n_steps, 1))
    for links, green, mask in green_masks:
        idx = np.asarray(links)
        states[np.ix_(mask, idx)] = green
    rows = ["".join(r) for r in states]
    phases: list[tuple[float, str]] = []
    run_start = 0
    for i in range(1, n_steps + 1):
        if i == n_steps or rows[i] != rows[run_start]:
            phases.append(((i - run_start) * step_length_s, rows[run_start]))
            run_start = i
    return phases
