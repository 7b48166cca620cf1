"""Meter schedules: exact mean rates, green share, carried phase, merged programs."""

from __future__ import annotations

import numpy as np
import pytest

from rampnet.common.errors import RateOutOfRangeError
from rampnet.sim.meter import MeterClock, check_rate, program_phases


def _run(clock: MeterClock, rate: float, intervals: int, n: int = 120) -> np.ndarray:
    return np.concatenate([clock.plan(i * n, n, rate) for i in range(intervals)])


@pytest.mark.parametrize("rate", [200.0, 257.0, 600.0, 700.0, 1000.0, 1333.0, 1750.0])
def test_greens_per_hour_match_the_rate(rate: float) -> None:
    mask = _run(MeterClock(green_steps=2, step_length_s=1.0), rate, intervals=30)
    # Onsets are >= 2 steps apart (the cycle is >= the green), so greens never overlap and the
    # number of greens in the hour is the number of green steps / 2.
    assert mask.sum() / 2 == pytest.approx(rate, abs=1.0)
    assert 100 * mask.mean() == pytest.approx(rate * 2 / 36, abs=0.1)


def test_r_max_is_all_green_and_r_min_gives_18_s_cycles() -> None:
    assert _run(MeterClock(2, 1.0), 1800.0, 3).all()
    mask = _run(MeterClock(2, 1.0), 200.0, 1)
    assert np.flatnonzero(mask).tolist()[:4] == [0, 1, 18, 19]


def test_green_straddling_an_interval_boundary_is_carried_over() -> None:
    clock = MeterClock(2, 1.0)
    first = clock.plan(0, 7, 600.0)  # greens at 0 and 6: the second one runs into step 7
    second = clock.plan(7, 7, 600.0)
    assert first.tolist() == [True, True, False, False, False, False, True]
    assert second[0] and not second[1]
    assert second.tolist()[5:7] == [True, True]  # next onset at 12


def test_rate_increase_does_not_wait_out_the_old_cycle() -> None:
    clock = MeterClock(2, 1.0)
    clock.plan(0, 120, 200.0)  # 18 s cycle
    mask = clock.plan(120, 120, 1200.0)  # 3 s cycle
    assert np.flatnonzero(mask)[0] <= 3


def test_program_phases_merges_meters_and_holds_other_links() -> None:
    a = np.array([True, True, False, False])
    b = np.array([False, True, True, False])
    phases = program_phases("rGrG", [((0,), "G", a), ((2,), "g", b)], 1.0)
    assert phases == [(1.0, "GGrG"), (1.0, "GGgG"), (1.0, "rGgG"), (1.0, "rGrG")]
    assert sum(d for d, _ in phases) == 4.0


@pytest.mark.parametrize("bad", [199.9, 1800.5, float("nan"), float("inf"), -5, "fast", None])
def test_check_rate_rejects_out_of_range_rates(bad: object) -> None:
    with pytest.raises(RateOutOfRangeError, match="meter 'M1'"):
        check_rate("M1", bad, 200.0, 1800.0)  # type: ignore[arg-type]


def test_check_rate_accepts_the_bounds() -> None:
    assert check_rate("M1", 200, 200.0, 1800.0) == 200.0
    assert check_rate("M1", 1800.0, 200.0, 1800.0) == 1800.0
