"""The ControlLaw conformance checks: every bundled law passes, and each check can fail."""

from __future__ import annotations

import math
import random
from collections.abc import Callable

import pytest

from rampnet.agents.conformance import (
    LAW_CHECKS,
    ConformanceError,
    ConformanceReport,
    check_control_law,
    measurement_grid,
)
from rampnet.agents.laws import (
    LAW_NAMES,
    Alinea,
    ControlLaw,
    Decision,
    FixedRate,
    FLAlinea,
    LocalMeasurement,
    NoControl,
    PIAlinea,
    check_applied_rate,
    make_law,
)
from rampnet.agents.queue_override import QueueOverride
from rampnet.common.errors import RampnetError
from rampnet.common.rates import RateBounds

BOUNDS = RateBounds(200.0, 1800.0)

#: Every ControlLaw of the package, as its own builder (fresh on each call).
FAMILY: dict[str, Callable[[], ControlLaw]] = {
    "none": lambda: NoControl(BOUNDS),
    "fixed": lambda: FixedRate(900.0, BOUNDS),
    "alinea": lambda: Alinea(BOUNDS),
    "pi-alinea": lambda: PIAlinea(BOUNDS),
    "fl-alinea": lambda: FLAlinea(2, BOUNDS),
    "alinea+q": lambda: QueueOverride(Alinea(BOUNDS), 30.0, 120.0),
    "pi-alinea+q": lambda: QueueOverride(PIAlinea(BOUNDS), 30.0, 120.0),
    "fl-alinea+q": lambda: QueueOverride(FLAlinea(3, BOUNDS), 0.0, 60.0),
    "none+q": lambda: QueueOverride(NoControl(BOUNDS), 50.0, 120.0),
    "fixed+q": lambda: QueueOverride(FixedRate(400.0, RateBounds(300.0, 1500.0)), 20.0, 30.0),
}


def test_the_family_covers_every_registered_law() -> None:
    assert set(LAW_NAMES) <= set(FAMILY)


@pytest.mark.parametrize("name", sorted(FAMILY))
def test_every_law_conforms(name: str) -> None:
    build = FAMILY[name]
    report = check_control_law(build(), build=build)
    assert isinstance(report, ConformanceReport)
    assert report.checks == LAW_CHECKS
    assert report.decisions > len(measurement_grid()) * 3


@pytest.mark.parametrize("name", LAW_NAMES)
def test_every_registered_law_conforms_from_a_deep_copy(name: str) -> None:
    required: dict[str, dict[str, object]] = {"fixed": {"rate_veh_h": 600.0},
                                               "fl-alinea": {"n_lanes": 1}}  # fmt: skip
    law = make_law(name, RateBounds(250.0, 1700.0), **required.get(name, {}))
    assert check_control_law(law, seed=3, steps=12).checks == LAW_CHECKS


def test_a_report_says_what_passed() -> None:
    report = check_control_law(Alinea(BOUNDS))
    assert "Alinea" in str(report) and "bumpless" in str(report)


# -- broken laws: each check catches its breach -----------------------------------------------


class _Base(ControlLaw):
    name = "broken"

    def __init__(self, bounds: RateBounds = BOUNDS) -> None:
        super().__init__(bounds)

    def reset(self) -> None:
        pass


class AboveMax(_Base):
    """Returns r_max + 1 veh/h in congestion."""

    def decide(self, m: LocalMeasurement, last_applied_veh_h: float) -> Decision:
        check_applied_rate(last_applied_veh_h, self.bounds)
        if m.occupancy_pct >= 50.0:
            return Decision(self.bounds.r_max_veh_h + 1.0)
        return Decision(last_applied_veh_h)


class NaNRate(_Base):
    """Smuggles a NaN rate out in a Decision."""

    def decide(self, m: LocalMeasurement, last_applied_veh_h: float) -> Decision:
        check_applied_rate(last_applied_veh_h, self.bounds)
        decision = Decision(last_applied_veh_h)
        object.__setattr__(decision, "rate_veh_h", math.nan)
        return decision


class NotADecision(_Base):
    def decide(self, m: LocalMeasurement, last_applied_veh_h: float) -> Decision:
        return last_applied_veh_h  # type: ignore[return-value]


class UncheckedAlinea(_Base):
    """ALINEA that does not check its occupancy: a NaN reaches the clip, which raises."""

    def decide(self, m: LocalMeasurement, last_applied_veh_h: float) -> Decision:
        last = check_applied_rate(last_applied_veh_h, self.bounds)
        return Decision(self.bounds.clip(last + 70.0 * (15.0 - m.occupancy_pct)))


class ZeroForBad(_Base):
    """Treats a bad occupancy as 0 % without saying so."""

    def decide(self, m: LocalMeasurement, last_applied_veh_h: float) -> Decision:
        last = check_applied_rate(last_applied_veh_h, self.bounds)
        occ = m.occupancy_pct if 0.0 <= m.occupancy_pct <= 100.0 else 0.0
        return Decision(self.bounds.clip(last + 70.0 * (15.0 - occ)))


class ClampsBad(_Base):
    """Reports a bad occupancy but clamps it into [0, 100] % and uses it."""

    def decide(self, m: LocalMeasurement, last_applied_veh_h: float) -> Decision:
        last = check_applied_rate(last_applied_veh_h, self.bounds)
        problems = m.problems(("occupancy_pct",))
        occ = m.occupancy_pct
        occ = 0.0 if math.isnan(occ) else min(100.0, max(0.0, occ))
        rate = self.bounds.clip(last + 70.0 * (15.0 - occ))
        return Decision(rate, "; ".join(problems) or None)


class Windup(_Base):
    """Integrates its own output, ignoring the applied rate after the first step."""

    def __init__(self) -> None:
        super().__init__()
        self._own: float | None = None

    def decide(self, m: LocalMeasurement, last_applied_veh_h: float) -> Decision:
        last = check_applied_rate(last_applied_veh_h, self.bounds)
        if m.problems(("occupancy_pct",)):
            return Decision(last, f"held: occupancy_pct={m.occupancy_pct!r}")
        start = last if self._own is None else self._own
        self._own = self.bounds.clip(start + 70.0 * (15.0 - m.occupancy_pct))
        return Decision(self._own)

    def reset(self) -> None:
        self._own = None


class Noisy(_Base):
    """Adds noise from a generator it does not seed."""

    def __init__(self) -> None:
        super().__init__()
        self._rng = random.Random()

    def decide(self, m: LocalMeasurement, last_applied_veh_h: float) -> Decision:
        last = check_applied_rate(last_applied_veh_h, self.bounds)
        return Decision(self.bounds.clip(last + self._rng.uniform(-10.0, 10.0)))


class NoReset(PIAlinea):
    """PI-ALINEA whose reset forgets nothing."""

    def reset(self) -> None:
        pass


class AcceptsNaNRate(_Base):
    """Does not check the applied rate: a NaN becomes r_max."""

    def decide(self, m: LocalMeasurement, last_applied_veh_h: float) -> Decision:
        if not math.isfinite(last_applied_veh_h) or not self.bounds.contains(last_applied_veh_h):
            return Decision(self.bounds.r_max_veh_h)
        return Decision(last_applied_veh_h)


class WrongError(_Base):
    def decide(self, m: LocalMeasurement, last_applied_veh_h: float) -> Decision:
        if not self.bounds.contains(float(last_applied_veh_h)):
            raise ValueError("bad rate")
        return Decision(last_applied_veh_h)


class SilentError(_Base):
    def decide(self, m: LocalMeasurement, last_applied_veh_h: float) -> Decision:
        if not self.bounds.contains(float(last_applied_veh_h)):
            from rampnet.common.errors import RateOutOfRangeError

            raise RateOutOfRangeError("bad applied rate")
        return Decision(last_applied_veh_h)


class Nameless(Alinea):
    name = ""


@pytest.mark.parametrize(
    ("law", "check", "says"),
    [
        (AboveMax(), "range", "1801.0 veh/h is outside"),
        (NaNRate(), "range", "rate_veh_h=nan veh/h is not finite"),
        (NotADecision(), "range", "not a Decision"),
        (UncheckedAlinea(), "bad_measurement", "raised RateOutOfRangeError"),
        (ZeroForBad(), "bad_measurement", "does not name occupancy_pct=nan"),
        (ClampsBad(), "bad_measurement", "a bad value reached the rate"),
        (Windup(), "bumpless", "does not start from the rate applied last"),
        (Noisy(), "deterministic", "two fresh copies"),
        (NoReset(BOUNDS), "reset", "after reset()"),
        (AcceptsNaNRate(), "applied_rate", "accepted last_applied_veh_h=nan"),
        (WrongError(), "applied_rate", "raised ValueError, not RateOutOfRangeError"),
        (SilentError(), "applied_rate", "does not name the value"),
        (Nameless(BOUNDS), "interface", "is not a name"),
    ],
    ids=lambda v: type(v).__name__ if isinstance(v, ControlLaw) else None,
)
def test_a_broken_law_fails_the_check_it_breaks(law: ControlLaw, check: str, says: str) -> None:
    with pytest.raises(ConformanceError) as info:
        check_control_law(law, build=type(law) if isinstance(law, Noisy) else None)
    message = str(info.value)
    assert message.startswith(f"{check}:"), message
    assert says in message, message


def test_the_error_is_a_rampnet_error_and_an_assertion() -> None:
    with pytest.raises(RampnetError):
        check_control_law(AboveMax())
    with pytest.raises(AssertionError):
        check_control_law(AboveMax())


def test_not_a_law_is_refused() -> None:
    with pytest.raises(ConformanceError, match="is not a ControlLaw"):
        check_control_law(object())  # type: ignore[arg-type]


def test_a_builder_that_returns_something_else_is_refused() -> None:
    with pytest.raises(ConformanceError, match="not a ControlLaw"):
        check_control_law(Alinea(BOUNDS), build=lambda: "alinea")  # type: ignore[arg-type,return-value]


def test_custom_measurements_and_rates_are_used() -> None:
    grid = [LocalMeasurement(100.0, 0.0, 0.0)]
    with pytest.raises(ConformanceError, match="range"):
        check_control_law(AboveMax(), measurements=grid, last_rates_veh_h=[200.0])
    report = check_control_law(Alinea(BOUNDS), measurements=grid, last_rates_veh_h=[200.0])
    assert report.checks == LAW_CHECKS
