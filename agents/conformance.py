"""Conformance checks of the :class:`~rampnet.agents.laws.ControlLaw` family, for any law.

As PettingZoo ships ``pettingzoo.test.parallel_api_test`` for environments, this module ships
:func:`check_control_law` for local ramp-metering laws: it runs a law through what
:mod:`rampnet.agents.laws` promises of every law, so a law of your own is checked exactly as the
bundled ones are (``none``, ``fixed``, ALINEA, PI-ALINEA, FL-ALINEA and the queue override)::

    from rampnet.agents.conformance import check_control_law
    from rampnet.common.rates import RateBounds

    report = check_control_law(MyLaw(RateBounds(200.0, 1800.0)))  # ConformanceError if not
    print(report)

The checks, in the order they run (a failure raises :class:`ConformanceError` naming the check,
the inputs and the offending value):

``interface``
    The law is a :class:`~rampnet.agents.laws.ControlLaw` with a registry ``name`` (str) and
    :class:`~rampnet.common.rates.RateBounds`.
``range``
    Over a grid of valid measurements from free flow to congestion (occupancy 0 % to 100 %, flow
    0 to 7200 veh/h, queue 0 to 400 veh) and last applied rates r_min, mid-range and r_max
    (veh/h), stepped as one sequence, every decision is a :class:`~rampnet.agents.laws.Decision`
    whose rate is a finite float in [r_min, r_max] veh/h and whose note is None or a non-empty
    str.
``applied_rate``
    A last applied rate that is NaN, infinite or outside the bounds is a caller bug: it raises
    :class:`~rampnet.common.errors.RateOutOfRangeError` whose message names the value.
``deterministic``
    Two fresh copies fed the same closed-loop sequence (each step applying the previous
    decision, with a foreign rate applied now and then, as after an MPC plan) decide the same
    rates with the same notes.
``bad_measurement``
    A bad value (NaN, ±inf, negative, occupancy above 100 %) in any field is never raised and
    never reaches the rate: the decision is the same whatever the bad value, and either its note
    names the field and the value (the law used the field and held the last applied rate) or it
    is the decision of the same step with a good value there (the law does not use the field);
    the law's next decision on a good measurement is still valid.
``bumpless``
    A decision starts from the rate applied last, not from the law's own earlier outputs: two
    copies that saw the same measurements but had r_min applied at every step up to k and r_max
    at every step up to k decide the same at step k + 1 once the same rate is applied there (as
    after an MPC plan: the law resumes from what the plan applied).
``reset``
    After :meth:`~rampnet.agents.laws.ControlLaw.reset` the law decides as a fresh one does: its
    first decision on each of a dozen measurements after a short history, and a whole sequence.

Fresh copies come from ``build`` (a function returning a new law) or, without it, from a deep copy
of the law taken before the first check, so the law passed in must then be fresh itself (just
built or reset; a deep copy also copies a random generator's state, so only ``build`` shows a law
that draws unseeded noise). The law passed in is itself stepped and reset.

Laws over the whole network (HERO, METALINE) are not ControlLaws; they are checked as step
controllers by :func:`rampnet.control.conformance.check_step_controller`.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from rampnet.agents.laws import MEASUREMENT_FIELDS, ControlLaw, Decision, LocalMeasurement
from rampnet.common.errors import ConformanceError, RateOutOfRangeError
from rampnet.common.rates import RateBounds

__all__ = [
    "BAD_VALUES",
    "LAW_CHECKS",
    "ConformanceError",
    "ConformanceReport",
    "check_control_law",
    "measurement_grid",
]

#: The checks of :func:`check_control_law`, in the order they run.
LAW_CHECKS: tuple[str, ...] = (
    "interface",
    "range",
    "applied_rate",
    "deterministic",
    "bad_measurement",
    "bumpless",
    "reset",
)

#: Bad values tried in each measurement field (occupancy %, flow veh/h, queue veh).
BAD_VALUES: dict[str, tuple[float, ...]] = {
    "occupancy_pct": (math.nan, math.inf, -math.inf, -1.0, 100.5),
    "flow_veh_h": (math.nan, math.inf, -1.0),
    "queue_veh": (math.nan, math.inf, -1.0),
}

#: Good measurements the bad values replace a field of: free flow, and congestion.
_BASES = (LocalMeasurement(10.0, 1200.0, 5.0), LocalMeasurement(80.0, 600.0, 60.0))


@dataclass(frozen=True)
class ConformanceReport:
    """What a conformance check ran; returned only when every check passed.

    Attributes
    ----------
    subject : str
        The ``repr`` of the law or controller checked.
    checks : tuple of str
        The checks that ran and passed, in order.
    decisions : int
        Decisions made and checked.
    """

    subject: str
    checks: tuple[str, ...]
    decisions: int

    def __str__(self) -> str:
        return f"{self.subject}: passed {', '.join(self.checks)} ({self.decisions} decisions)"


def measurement_grid(
    occupancy_pct: Sequence[float] = (0.0, 5.0, 15.0, 25.0, 50.0, 100.0),
    flow_veh_h: Sequence[float] = (0.0, 1200.0, 2400.0, 7200.0),
    queue_veh: Sequence[float] = (0.0, 15.0, 60.0, 400.0),
) -> tuple[LocalMeasurement, ...]:
    """Every combination of the given occupancies (%), flows (veh/h) and queues (veh).

    The default spans free flow to congestion, occupancy 0 % and 100 % included; it is the
    ``range`` check's grid.

    Returns
    -------
    tuple of LocalMeasurement, shape (len(occupancy_pct) * len(flow_veh_h) * len(queue_veh),)
    """
    return tuple(
        LocalMeasurement(float(o), float(f), float(q))
        for o in occupancy_pct
        for f in flow_veh_h
        for q in queue_veh
    )


class _Checker:
    """The state of one :func:`check_control_law` run: the law, its fresh copies, a counter."""

    def __init__(self, law: ControlLaw, build: Callable[[], ControlLaw] | None) -> None:
        self.law = law
        self._snapshot = copy.deepcopy(law) if build is None else None
        self._build = build
        self.decisions = 0

    def fresh(self) -> ControlLaw:
        """A new law in its initial state."""
        if self._build is not None:
            law = self._build()
            if not isinstance(law, ControlLaw):
                raise ConformanceError(f"build() returned {law!r}, not a ControlLaw")
            return law
        assert self._snapshot is not None  # taken whenever no build is given
        return copy.deepcopy(self._snapshot)

    def decide(self, law: ControlLaw, m: LocalMeasurement, last: float, check: str) -> Decision:
        """``law.decide(m, last)``, its answer checked (see the ``range`` check)."""
        try:
            decision = law.decide(m, last)
        except Exception as exc:  # noqa: BLE001 - any exception here breaks the contract
            raise ConformanceError(
                f"{check}: {law!r}.decide({m!r}, last_applied_veh_h={last!r}) raised "
                f"{type(exc).__name__}: {exc}"
            ) from exc
        self.decisions += 1
        _check_decision(law.bounds, decision, f"{check}: {law!r}.decide({m!r}, {last!r})")
        return decision

    def drive(
        self, law: ControlLaw, steps: Sequence[tuple[LocalMeasurement, float | None]], check: str
    ) -> list[Decision]:
        """Step ``law`` through ``steps``: each (measurement, applied rate), the applied rate
        None for the previous decision's (closed loop; mid-range on the first step)."""
        out: list[Decision] = []
        last = 0.5 * (law.bounds.r_min_veh_h + law.bounds.r_max_veh_h)
        for m, applied in steps:
            if applied is not None:
                last = applied
            decision = self.decide(law, m, last, check)
            out.append(decision)
            last = decision.rate_veh_h
        return out


def _check_decision(bounds: RateBounds, decision: object, where: str) -> None:
    """Raise ConformanceError unless ``decision`` is a Decision with a finite in-bounds rate."""
    if not isinstance(decision, Decision):
        raise ConformanceError(f"{where} returned {decision!r}, not a Decision")
    rate = decision.rate_veh_h
    if not isinstance(rate, float) or isinstance(rate, bool):
        raise ConformanceError(f"{where}: rate_veh_h={rate!r} is not a float (veh/h)")
    if not math.isfinite(rate):
        raise ConformanceError(f"{where}: rate_veh_h={rate!r} veh/h is not finite")
    if not bounds.contains(rate):
        raise ConformanceError(f"{where}: rate_veh_h={rate!r} veh/h is outside {bounds}")
    note = decision.note
    if note is not None and (not isinstance(note, str) or not note):
        raise ConformanceError(f"{where}: note={note!r} is neither None nor a non-empty str")


def _same(a: Decision, b: Decision) -> bool:
    return a.rate_veh_h == b.rate_veh_h and a.note == b.note


def _names_value(note: str | None, name: str, value: float) -> bool:
    """Whether ``note`` names field ``name`` and ``value`` (as repr or %g)."""
    return note is not None and name in note and (repr(value) in note or f"{value:g}" in note)


def _sequence(
    bounds: RateBounds, grid: Sequence[LocalMeasurement], rng: np.random.Generator, steps: int
) -> list[tuple[LocalMeasurement, float | None]]:
    """A closed-loop sequence over ``grid``: every fifth step a foreign rate is applied."""
    lo, hi = bounds.r_min_veh_h, bounds.r_max_veh_h
    picks = rng.integers(0, len(grid), steps)
    foreign = rng.uniform(lo, hi, steps)
    return [(grid[int(i)], float(foreign[k]) if k % 5 == 4 else None) for k, i in enumerate(picks)]


def check_control_law(
    law: ControlLaw,
    *,
    build: Callable[[], ControlLaw] | None = None,
    measurements: Sequence[LocalMeasurement] | None = None,
    last_rates_veh_h: Sequence[float] | None = None,
    steps: int = 40,
    seed: int = 0,
) -> ConformanceReport:
    """Check that ``law`` keeps the :class:`~rampnet.agents.laws.ControlLaw` contract.

    See the module docstring for the checks.

    Parameters
    ----------
    law : ControlLaw
        The law to check; fresh (just built or reset) unless ``build`` is given. It is stepped
        and reset by the checks.
    build : callable () -> ControlLaw, optional
        Builds a fresh law like ``law`` (same class and settings); default: deep copies of
        ``law`` as it is passed in.
    measurements : sequence of LocalMeasurement, optional
        Valid measurements of the ``range`` check and of the sequences; default
        :func:`measurement_grid` (free flow to congestion, occupancy 0 % and 100 %).
    last_rates_veh_h : sequence of float, optional
        Last applied rates of the ``range`` check (veh/h, within the bounds); default r_min, the
        mid-range rate and r_max.
    steps : int
        Length of the closed-loop sequences of the ``bumpless``, ``deterministic`` and
        ``reset`` checks, >= 4.
    seed : int
        Seed of those sequences.

    Returns
    -------
    ConformanceReport
        The checks passed (all of :data:`LAW_CHECKS`) and how many decisions they made.

    Raises
    ------
    ConformanceError
        The first check that fails, naming the inputs and the value.
    """
    if not isinstance(law, ControlLaw):
        raise ConformanceError(f"interface: {law!r} is not a ControlLaw")
    name = getattr(type(law), "name", None)
    if not isinstance(name, str) or not name:
        raise ConformanceError(f"interface: {type(law).__name__}.name={name!r} is not a name")
    bounds = law.bounds
    if not isinstance(bounds, RateBounds):
        raise ConformanceError(f"interface: {law!r}.bounds={bounds!r} is not a RateBounds")
    if steps < 4:
        raise ConformanceError(f"check_control_law needs steps >= 4, got {steps!r}")
    checker = _Checker(law, build)
    grid = tuple(measurements) if measurements is not None else measurement_grid()
    if not grid:
        raise ConformanceError("check_control_law needs at least one measurement")
    lo, hi = bounds.r_min_veh_h, bounds.r_max_veh_h
    rates = tuple(last_rates_veh_h) if last_rates_veh_h is not None else (lo, 0.5 * (lo + hi), hi)
    done = ["interface"]

    # range: one fresh law through the whole grid, each measurement at each applied rate
    subject = checker.fresh()
    for m in grid:
        for last in rates:
            checker.decide(subject, m, float(last), "range")
    done.append("range")

    _check_applied_rate(checker, grid[0])
    done.append("applied_rate")

    rng = np.random.default_rng(seed)
    sequence = _sequence(bounds, grid, rng, steps)
    first = checker.drive(checker.fresh(), sequence, "deterministic")
    second = checker.drive(checker.fresh(), sequence, "deterministic")
    for k, (a, b) in enumerate(zip(first, second, strict=True)):
        if not _same(a, b):
            raise ConformanceError(
                f"deterministic: two fresh copies of {law!r} fed the same sequence decided "
                f"{a!r} and {b!r} at step {k} ({sequence[k][0]!r})"
            )
    done.append("deterministic")

    _check_bad_measurements(checker)
    done.append("bad_measurement")

    _check_bumpless(checker, grid, sequence)
    done.append("bumpless")

    _check_reset(checker, grid, sequence, first, rng)
    done.append("reset")
    return ConformanceReport(repr(law), tuple(done), checker.decisions)


def _check_applied_rate(checker: _Checker, m: LocalMeasurement) -> None:
    """A NaN, infinite or out-of-bounds last applied rate raises RateOutOfRangeError naming it."""
    bounds = checker.law.bounds
    bad = (math.nan, math.inf, -math.inf, bounds.r_min_veh_h - 1.0, bounds.r_max_veh_h + 1.0)
    for value in bad:
        law = checker.fresh()
        try:
            decision = law.decide(m, value)
        except RateOutOfRangeError as exc:
            if repr(value) not in str(exc) and f"{value:g}" not in str(exc):
                raise ConformanceError(
                    f"applied_rate: {law!r} rejected last_applied_veh_h={value!r} but its "
                    f"message does not name the value: {exc}"
                ) from exc
            continue
        except Exception as exc:  # noqa: BLE001 - the wrong kind of error
            raise ConformanceError(
                f"applied_rate: {law!r}.decide({m!r}, last_applied_veh_h={value!r}) raised "
                f"{type(exc).__name__}, not RateOutOfRangeError: {exc}"
            ) from exc
        raise ConformanceError(
            f"applied_rate: {law!r} accepted last_applied_veh_h={value!r} veh/h (outside "
            f"{bounds} or not finite) and decided {decision!r}; it must raise "
            f"RateOutOfRangeError"
        )


def _check_bad_measurements(checker: _Checker) -> None:
    """Bad field values are reported or ignored, never used (see the module docstring)."""
    bounds = checker.law.bounds
    lo, hi = bounds.r_min_veh_h, bounds.r_max_veh_h
    for base in _BASES:
        for last in (lo, 0.5 * (lo + hi), hi):
            for name in MEASUREMENT_FIELDS:
                reference_law = checker.fresh()
                checker.decide(reference_law, base, 0.5 * (lo + hi), "bad_measurement")
                reference = checker.decide(reference_law, base, last, "bad_measurement")
                rates: dict[float, float] = {}
                for value in BAD_VALUES[name]:
                    law = checker.fresh()
                    checker.decide(law, base, 0.5 * (lo + hi), "bad_measurement")
                    bad = replace(base, **{name: value})
                    decision = checker.decide(law, bad, last, "bad_measurement")
                    reported = _names_value(decision.note, name, value)
                    if not reported and not _same(decision, reference):
                        raise ConformanceError(
                            f"bad_measurement: {law!r}.decide({bad!r}, {last!r}) decided "
                            f"{decision!r}: its note does not name {name}={value!r}, and it "
                            f"differs from the decision with the good value, {reference!r}"
                        )
                    rates[value] = decision.rate_veh_h
                    checker.decide(law, base, decision.rate_veh_h, "bad_measurement (next)")
                if len(set(rates.values())) > 1:
                    raise ConformanceError(
                        f"bad_measurement: {checker.law!r} decided different rates for "
                        f"different bad values of {name} in {base!r} at {last!r} veh/h: "
                        f"{rates!r} (veh/h): a bad value reached the rate"
                    )


def _check_bumpless(
    checker: _Checker,
    grid: Sequence[LocalMeasurement],
    sequence: Sequence[tuple[LocalMeasurement, float | None]],
) -> None:
    """Different rates applied up to step k, the same at k + 1: the same decision at k + 1.

    Probed on the closed-loop sequence (different histories up to a few steps k) and on each
    of a dozen grid measurements held for three steps (so a law that integrates its own
    output from a different first rate shows it wherever its rate is not clipped).
    """
    bounds = checker.law.bounds
    lo, hi = bounds.r_min_veh_h, bounds.r_max_veh_h
    mid = 0.5 * (lo + hi)
    measurements = [m for m, _ in sequence]
    probes = [measurements[: k + 2] for k in range(0, len(measurements) - 1, 7)]
    probes += [[m, m, m] for m in grid[:: max(1, len(grid) // 12)]]
    for probe in probes:
        a, b = checker.fresh(), checker.fresh()
        for m in probe[:-1]:
            checker.decide(a, m, lo, "bumpless")
            checker.decide(b, m, hi, "bumpless")
        da = checker.decide(a, probe[-1], mid, "bumpless")
        db = checker.decide(b, probe[-1], mid, "bumpless")
        if not _same(da, db):
            raise ConformanceError(
                f"bumpless: {checker.law!r} fed {probe!r} with {lo:g} veh/h applied at every "
                f"step but the last ({mid:g} veh/h) decided {da!r} there, with {hi:g} veh/h "
                f"{db!r}: it does not start from the rate applied last"
            )


def _check_reset(
    checker: _Checker,
    grid: Sequence[LocalMeasurement],
    sequence: Sequence[tuple[LocalMeasurement, float | None]],
    expected: Sequence[Decision],
    rng: np.random.Generator,
) -> None:
    """After a short history and reset(), the law's first decision on each of a dozen grid
    measurements is a fresh law's; after one more, its decisions over ``sequence`` are
    ``expected`` (a fresh law's)."""
    law = checker.law
    bounds = law.bounds
    mid = 0.5 * (bounds.r_min_veh_h + bounds.r_max_veh_h)

    def reset() -> None:
        try:
            law.reset()
        except Exception as exc:  # noqa: BLE001 - any exception here breaks the contract
            raise ConformanceError(
                f"reset: {law!r}.reset() raised {type(exc).__name__}: {exc}"
            ) from exc

    for m in grid[:: max(1, len(grid) // 12)]:
        checker.drive(law, _sequence(bounds, grid, rng, 5), "reset")
        reset()
        got = checker.decide(law, m, mid, "reset")
        want = checker.decide(checker.fresh(), m, mid, "reset")
        if not _same(got, want):
            raise ConformanceError(
                f"reset: after reset() {law!r}.decide({m!r}, {mid!r}) decided {got!r} where a "
                f"fresh law decides {want!r}"
            )
    checker.drive(law, _sequence(bounds, grid, rng, len(sequence)), "reset")
    reset()
    after = checker.drive(law, sequence, "reset")
    for k, (a, b) in enumerate(zip(after, expected, strict=True)):
        if not _same(a, b):
            raise ConformanceError(
                f"reset: after reset() {law!r} decided {a!r} at step {k} ({sequence[k][0]!r}) "
                f"where a fresh law decides {b!r}"
            )
