"""Conformance checks of the :class:`~rampnet.control.step_controllers.StepController` family.

As PettingZoo ships ``pettingzoo.test.parallel_api_test``, :func:`check_step_controller` drives a
controller through measurements made up for its scenario, without SUMO, and checks what
:mod:`rampnet.control.step_controllers` promises of every controller (local laws, HERO,
METALINE, the MPCs, a trained policy, or one of your own)::

    from rampnet.control.conformance import check_step_controller

    report = check_step_controller(controller, scenario, build=lambda: make_it(scenario))

The checks, in order (a failure raises :class:`~rampnet.agents.conformance.ConformanceError`
naming the check, the step and the offending value):

``interface``
    The controller is a :class:`~rampnet.control.step_controllers.StepController`; its
    ``station_targets_pct`` is None or a finite array of shape (n,) in (0, 100) %.
``decision``
    Every step's :meth:`~rampnet.control.step_controllers.StepController.decide` returns a
    :class:`~rampnet.control.step_controllers.StepDecision` whose ``rates_veh_h`` is a float
    ndarray of shape (m,), finite and within the scenario's [r_min, r_max] veh/h; ``sources`` a
    tuple of m sources from :data:`rampnet.common.wire.protocol.SOURCES`; ``notes`` a tuple of
    (meter id of the scenario, non-empty str) pairs; ``solver`` a dict with str keys whose
    documented entries have their types (``status`` a non-empty str, ``message`` a str,
    ``solve_time_s`` a finite float >= 0 s, ``iterations`` an int >= 0, ``objective`` a float,
    ``x_pred`` a list of rows of floats).
``deterministic``
    A fresh build fed the same measurements decides the same: rates bit for bit, sources, notes
    and the solver record (its measured times aside: ``solve_time_s``, ``latency_s``, ``wall_s``,
    at any depth). With ``build`` the controller itself is
    compared with a fresh build; without it, two deep copies of the controller as passed in
    are compared with each other (a copy may lay its arrays out differently in memory, e.g. a
    broadcast view becomes a full array, which changes the rounding of matrix products, and an
    iterative solver warm started from its last answer carries such a difference on).

The measurements (:func:`synthetic_measurements`) are closed loop: each interval's applied
rates are the previous decision's (r_max, the dark burn-in's, before the first). They cycle
through free flow, near-critical flow, congestion (one station at 100 % occupancy, another at
0 % with no flow and no speed reading, queues past their storage, vehicles waiting to enter)
and an empty network, with seeded noise. The world never reports a NaN occupancy or queue, so
none is made up here (the local laws' handling of bad values is checked by
:func:`rampnet.agents.conformance.check_control_law`).

Fresh builds come from ``build`` or, without it, from deep copies of the controller taken before
its first step (so the controller passed in must then be fresh: just built).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from numbers import Integral, Real

import numpy as np

from rampnet.agents.conformance import ConformanceError, ConformanceReport
from rampnet.common.scenario import Scenario
from rampnet.common.wire.protocol import SOURCES
from rampnet.control.step_controllers import StepController, StepDecision
from rampnet.sim.measurement import IntervalMeasurement

__all__ = [
    "REGIMES",
    "STEP_CHECKS",
    "check_step_controller",
    "synthetic_measurement",
    "synthetic_measurements",
]

#: The checks of :func:`check_step_controller`, in the order they run.
STEP_CHECKS: tuple[str, ...] = ("interface", "decision", "deterministic")

#: Traffic states the synthetic measurements cycle through.
REGIMES: tuple[str, ...] = ("free", "critical", "congested", "empty")

#: Storage assumed for a meter without ``queue_limit_veh`` (veh).
_DEFAULT_STORAGE_VEH = 40.0


def synthetic_measurement(
    scenario: Scenario,
    k: int,
    rates_veh_h: np.ndarray,
    regime: str,
    rng: np.random.Generator,
) -> IntervalMeasurement:
    """A made-up but physical measurement of interval ``k`` of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
        Gives the stations (n, their lanes), meters (m, their storage), interval T (s) and
        burn-in.
    k : int
        Control step (>= 0): the interval [burn_in + k T, burn_in + (k + 1) T) s.
    rates_veh_h : ndarray, shape (m,)
        Rates applied during the interval (veh/h).
    regime : str
        One of :data:`REGIMES`: ``free`` (2-10 % occupancy, short queues), ``critical``
        (12-22 %, queues at a third to two thirds of storage), ``congested`` (40-95 %, the last
        station at 100 % and the first at 0 % with no flow and a NaN speed, queues at 1.2-1.5
        times storage with vehicles waiting to enter) or ``empty`` (nothing on the road).
    rng : numpy.random.Generator
        Source of the noise.

    Returns
    -------
    IntervalMeasurement
        Station arrays of shape (n,), meter arrays of shape (m,).
    """
    if regime not in REGIMES:
        raise ConformanceError(f"regime must be one of {REGIMES}, got {regime!r}")
    control = scenario.control
    interval = float(control.interval_s)
    n, m = len(scenario.stations), len(scenario.meters)
    lanes = np.array([len(s.loops) for s in scenario.stations], dtype=float)
    storage = np.array(
        [_DEFAULT_STORAGE_VEH if mt.queue_limit_veh is None else mt.queue_limit_veh
         for mt in scenario.meters]
    )  # fmt: skip
    rates = np.asarray(rates_veh_h, dtype=float)
    speed = np.full(n, 28.0)
    backlog = np.zeros(m)
    if regime == "free":
        occupancy = rng.uniform(2.0, 10.0, n)
        flow = lanes * rng.uniform(500.0, 1400.0, n)
        queue = rng.uniform(0.0, 3.0, m)
    elif regime == "critical":
        occupancy = rng.uniform(12.0, 22.0, n)
        flow = lanes * rng.uniform(1600.0, 2000.0, n)
        speed = rng.uniform(15.0, 24.0, n)
        queue = storage * rng.uniform(0.33, 0.67, m)
    elif regime == "congested":
        occupancy = rng.uniform(40.0, 95.0, n)
        occupancy[-1] = 100.0
        occupancy[0] = 0.0
        flow = lanes * rng.uniform(300.0, 1200.0, n)
        flow[0] = 0.0
        speed = rng.uniform(2.0, 10.0, n)
        speed[0] = np.nan
        queue = storage * rng.uniform(1.2, 1.5, m)
        backlog = np.floor(rng.uniform(1.0, 15.0, m))
    else:
        occupancy, flow, speed, queue = np.zeros(n), np.zeros(n), np.full(n, np.nan), np.zeros(m)
    queue = np.floor(queue)
    capacity = rates * interval / 3600.0
    discharged = np.floor(np.minimum(capacity * rng.uniform(0.6, 1.0, m), capacity))
    if regime == "empty":
        discharged = np.zeros(m)
    t_start = float(control.burn_in_s) + k * interval
    return IntervalMeasurement(
        k=k,
        t_start_s=t_start,
        t_end_s=t_start + interval,
        occupancy_pct=occupancy,
        flow_veh_h=flow,
        speed_m_s=speed,
        rate_veh_h=rates.copy(),
        dark=np.zeros(m, dtype=bool),
        green_share_pct=100.0 * rates / float(control.r_max_veh_h),
        queue_veh=queue,
        max_queue_veh=queue + np.floor(rng.uniform(0.0, 3.0, m)),
        backlog_veh=backlog,
        discharged_veh=discharged,
        ramp_time_veh_s=(queue + backlog) * interval,
        tts_veh_h=float(np.sum(occupancy) * interval / 3600.0),
        arrived_veh=int(np.sum(flow) * interval / 3600.0),
        running_veh=int(np.sum(occupancy) * 3),
        waiting_veh=int(np.sum(backlog)),
        teleports=0,
    )


def synthetic_measurements(
    scenario: Scenario,
    decide: Callable[[IntervalMeasurement], np.ndarray],
    steps: int,
    seed: int = 0,
) -> list[IntervalMeasurement]:
    """A closed-loop sequence of :func:`synthetic_measurement`: each interval applies the rates
    ``decide`` returned for the previous one (r_max before the first).

    Parameters
    ----------
    scenario : Scenario
    decide : callable (IntervalMeasurement) -> ndarray of shape (m,)
        The rates (veh/h) a controller sets from a measurement.
    steps : int
        Measurements to make (the regimes cycle through :data:`REGIMES`).
    seed : int
        Seed of the noise.

    Returns
    -------
    list of IntervalMeasurement, length ``steps``
    """
    rng = np.random.default_rng(seed)
    rates = np.full(len(scenario.meters), float(scenario.control.r_max_veh_h))
    out: list[IntervalMeasurement] = []
    for k in range(steps):
        measurement = synthetic_measurement(scenario, k, rates, REGIMES[k % len(REGIMES)], rng)
        out.append(measurement)
        rates = np.asarray(decide(measurement), dtype=float)
    return out


def check_step_controller(
    controller: StepController,
    scenario: Scenario,
    *,
    build: Callable[[], StepController] | None = None,
    measurements: Sequence[IntervalMeasurement] | None = None,
    steps: int = 8,
    seed: int = 0,
) -> ConformanceReport:
    """Check that ``controller`` keeps the :class:`StepController` contract on ``scenario``.

    See the module docstring for the checks.

    Parameters
    ----------
    controller : StepController
        The controller to check, built for ``scenario``; fresh unless ``build`` is given.
    scenario : Scenario
        Its scenario: the stations (n), meters (m), rate bounds (veh/h) and interval (s).
    build : callable () -> StepController, optional
        Builds a fresh controller like ``controller``; default: deep copies of ``controller``
        taken before its first step.
    measurements : sequence of IntervalMeasurement, optional
        Measurements to decide on, in order (open loop: their applied rates as given); default:
        ``steps`` closed-loop :func:`synthetic_measurements`.
    steps : int
        Number of synthetic measurements, >= 1 (unused with ``measurements``).
    seed : int
        Seed of the synthetic measurements.

    Returns
    -------
    ConformanceReport
        The checks passed (all of :data:`STEP_CHECKS`) and how many decisions were checked.

    Raises
    ------
    ConformanceError
        The first check that fails, naming the step and the value.
    """
    if not isinstance(controller, StepController):
        raise ConformanceError(f"interface: {controller!r} is not a StepController")
    if not isinstance(scenario, Scenario):
        raise ConformanceError(f"interface: {scenario!r} is not a Scenario")
    n = len(scenario.stations)
    _check_targets(controller, n)
    snapshot = copy.deepcopy(controller) if build is None else None
    decisions: list[StepDecision] = []

    def decide(measurement: IntervalMeasurement) -> np.ndarray:
        decision = _decide(controller, scenario, measurement, "decision")
        decisions.append(decision)
        return decision.rates_veh_h

    if measurements is None:
        if steps < 1:
            raise ConformanceError(f"check_step_controller needs steps >= 1, got {steps!r}")
        sequence = synthetic_measurements(scenario, decide, steps, seed)
    else:
        sequence = list(measurements)
        if not sequence:
            raise ConformanceError("check_step_controller needs at least one measurement")
        for measurement in sequence:
            decide(measurement)
    done = ["interface", "decision"]

    if build is not None:  # the controller itself against a fresh build
        reference, fresh = decisions, build()
    else:  # two deep copies of the controller as it came, one against the other
        assert snapshot is not None  # taken whenever no build is given
        first_copy = copy.deepcopy(snapshot)
        reference = [_decide(first_copy, scenario, m, "deterministic") for m in sequence]
        fresh = snapshot
    if not isinstance(fresh, StepController):
        raise ConformanceError(f"deterministic: build() returned {fresh!r}, not a StepController")
    for measurement, first in zip(sequence, reference, strict=True):
        again = _decide(fresh, scenario, measurement, "deterministic")
        difference = _difference(first, again)
        if difference is not None:
            raise ConformanceError(
                f"deterministic: a fresh build of {controller!r} decided differently at step "
                f"k={measurement.k}: {difference}"
            )
    done.append("deterministic")
    total = len(decisions) + len(reference) * (1 if build is not None else 2)
    return ConformanceReport(repr(controller), tuple(done), total)


def _check_targets(controller: StepController, n: int) -> None:
    """``station_targets_pct`` is None or a finite (n,) array in (0, 100) %."""
    targets = controller.station_targets_pct
    if targets is None:
        return
    if not isinstance(targets, np.ndarray) or targets.shape != (n,):
        raise ConformanceError(
            f"interface: station_targets_pct={targets!r} is not an ndarray of shape ({n},)"
        )
    bad = np.flatnonzero(~np.isfinite(targets) | (targets <= 0.0) | (targets >= 100.0))
    if bad.size:
        i = int(bad[0])
        raise ConformanceError(
            f"interface: station_targets_pct[{i}] = {float(targets[i])!r} % is not in (0, 100) %"
        )


def _decide(
    controller: StepController,
    scenario: Scenario,
    measurement: IntervalMeasurement,
    check: str,
) -> StepDecision:
    """``controller.decide(measurement)``, checked (:func:`_check_decision`); any exception a
    ConformanceError naming the step."""
    try:
        decision: object = controller.decide(measurement)
    except Exception as exc:  # noqa: BLE001 - any exception here breaks the contract
        raise ConformanceError(
            f"{check}: {controller!r}.decide(step k={measurement.k}) raised "
            f"{type(exc).__name__}: {exc}"
        ) from exc
    return _check_decision(scenario, decision, f"{check}: step k={measurement.k}")


def _check_decision(scenario: Scenario, decision: object, where: str) -> StepDecision:
    """``decision``, or a ConformanceError unless it is a StepDecision as documented."""
    if not isinstance(decision, StepDecision):
        raise ConformanceError(f"{where}: decide returned {decision!r}, not a StepDecision")
    control = scenario.control
    r_min, r_max = float(control.r_min_veh_h), float(control.r_max_veh_h)
    m = len(scenario.meters)
    rates = decision.rates_veh_h
    if not isinstance(rates, np.ndarray) or rates.shape != (m,):
        shape = getattr(rates, "shape", None)
        raise ConformanceError(
            f"{where}: rates_veh_h is {type(rates).__name__} of shape {shape}, not an ndarray "
            f"of shape ({m},)"
        )
    if not np.issubdtype(rates.dtype, np.floating):
        raise ConformanceError(f"{where}: rates_veh_h has dtype {rates.dtype}, not a float")
    for i, rate in enumerate(rates.tolist()):
        if not (math.isfinite(rate) and r_min <= rate <= r_max):
            raise ConformanceError(
                f"{where}: rates_veh_h[{i}] ({scenario.meters[i].id}) = {rate!r} veh/h is not "
                f"finite within [{r_min:g}, {r_max:g}] veh/h"
            )
    sources = decision.sources
    if not isinstance(sources, tuple) or len(sources) != m:
        raise ConformanceError(f"{where}: sources={sources!r} is not a tuple of {m} sources")
    for i, source in enumerate(sources):
        if source not in SOURCES:
            raise ConformanceError(
                f"{where}: sources[{i}] = {source!r} is not a source of the protocol {SOURCES}"
            )
    if not isinstance(decision.notes, tuple):
        raise ConformanceError(f"{where}: notes={decision.notes!r} is not a tuple")
    for item in decision.notes:
        if (
            not isinstance(item, tuple)
            or len(item) != 2
            or item[0] not in scenario.meter_ids
            or not isinstance(item[1], str)
            or not item[1]
        ):
            raise ConformanceError(
                f"{where}: note {item!r} is not a (meter id of the scenario, non-empty str) pair"
            )
    _check_solver(decision.solver, where)
    return decision


def _check_solver(solver: object, where: str) -> None:
    """The solver record is a dict with str keys and its documented entries typed."""
    if not isinstance(solver, dict) or not all(isinstance(key, str) for key in solver):
        raise ConformanceError(f"{where}: solver={solver!r} is not a dict with str keys")
    if not solver:
        return
    status = solver.get("status")
    if not isinstance(status, str) or not status:
        raise ConformanceError(f"{where}: solver['status'] = {status!r} is not a non-empty str")
    if "message" in solver and not isinstance(solver["message"], str):
        raise ConformanceError(f"{where}: solver['message'] = {solver['message']!r} is not a str")
    if "solve_time_s" in solver:
        value = solver["solve_time_s"]
        if not _real(value) or not (math.isfinite(float(value)) and float(value) >= 0.0):
            raise ConformanceError(
                f"{where}: solver['solve_time_s'] = {value!r} is not a finite float >= 0 s"
            )
    if "iterations" in solver:
        value = solver["iterations"]
        if isinstance(value, bool) or not isinstance(value, Integral) or int(value) < 0:
            raise ConformanceError(f"{where}: solver['iterations'] = {value!r} is not an int >= 0")
    if "objective" in solver and not _real(solver["objective"]):
        raise ConformanceError(
            f"{where}: solver['objective'] = {solver['objective']!r} is not a float"
        )
    if "x_pred" in solver:
        rows = solver["x_pred"]
        if not isinstance(rows, list) or not all(
            isinstance(row, list) and all(_real(v) for v in row) for row in rows
        ):
            raise ConformanceError(
                f"{where}: solver['x_pred'] is not a list of rows of floats: {rows!r}"
            )


def _real(value: object) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool)


def _difference(a: StepDecision, b: StepDecision) -> str | None:
    """What differs between two decisions (None: nothing but the solve time)."""
    if not _equal(a.rates_veh_h.tolist(), b.rates_veh_h.tolist()):
        return f"rates {a.rates_veh_h.tolist()!r} and {b.rates_veh_h.tolist()!r} veh/h"
    if a.sources != b.sources:
        return f"sources {a.sources!r} and {b.sources!r}"
    if a.notes != b.notes:
        return f"notes {a.notes!r} and {b.notes!r}"
    sa, sb = _without_times(a.solver), _without_times(b.solver)
    if not _equal(sa, sb):
        return f"solver records {sa!r} and {sb!r}"
    return None


#: Measured times in a solver record (s), at any depth (a district MPC reports its districts'):
#: the one thing two runs of the same decisions do not share.
_TIME_KEYS = frozenset({"solve_time_s", "latency_s", "wall_s"})


def _without_times(record: object) -> object:
    """``record`` without its measured times (:data:`_TIME_KEYS`), through nested dicts."""
    if isinstance(record, dict):
        return {k: _without_times(v) for k, v in record.items() if k not in _TIME_KEYS}
    return record


def _equal(a: object, b: object) -> bool:
    """``a == b`` through dicts, lists and tuples, NaN equal to NaN."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_equal(a[key], b[key]) for key in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)
