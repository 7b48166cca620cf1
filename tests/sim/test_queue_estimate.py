"""The queue estimated from each ramp's two loops against the true count, on the bottleneck.

The runs: ALINEA at every meter of ``bottleneck`` (the meters dark through the burn-in), SUMO
seeds 401-405. Ramp 4 (short storage, the highest demand) fills to its entrance every peak and
ramp 3 often; ramps 1 and 2 keep short queues; the burn-in and the tail of the run are free flow.
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from rampnet.common.queue_estimate import QueueEstimateSettings
from rampnet.control.specs import ControllerSpec
from rampnet.networks import load_scenario
from rampnet.sim.queue_estimate import LoopCounts, QueueEstimator, count_balance, estimate_series
from rampnet.sim.runfiles import QUEUE_E1_FILE
from rampnet.sim.world import World

SEEDS = (401, 402, 403, 404, 405)


@dataclasses.dataclass
class Run:
    """One run: per interval (from the first, t = 0) every meter's estimator input, estimate,
    true vehicles between its loops and its end time (s); the loops' lengths (m); SUMO's E1
    file of the queue loops."""

    inputs: list[list[LoopCounts]]  # [interval][meter]
    estimate: np.ndarray  # (intervals, m)
    true: np.ndarray  # (intervals, m)
    end_s: np.ndarray  # (intervals,)
    length_m: list[float]
    loops: list[tuple[str, str]]
    e1: dict[tuple[str, float], dict[str, float]]


def _e1(path: Path) -> dict[tuple[str, float], dict[str, float]]:
    out = {}
    for el in ET.parse(path).getroot().iter("interval"):
        out[(el.get("id"), float(el.get("end")))] = {
            "occupancy": float(el.get("occupancy")),
            "count": float(el.get("nVehContrib")),
        }
    return out


def _run(seed: int, out: Path) -> Run:
    scenario = load_scenario("bottleneck")
    alinea = ControllerSpec.parse("alinea").build(scenario)
    inputs, estimate, true, end = [], [], [], []
    with World(scenario, output_dir=out) as world:

        def keep(m):
            inputs.append(list(world.last_queue_inputs))
            estimate.append(m.queue_estimate_veh)
            true.append(m.queue_between_loops_veh)
            end.append(m.t_end_s)

        m = world.reset(seed=seed, burn_in="law")  # every interval seen; dark until k = 0
        keep(m)
        while not world.done:
            dark = np.full(world.n_meters, world.first_step < 0)
            m = world.step(alinea.decide(m).rates_veh_h, dark)
            keep(m)
        length = [q.length_m for q in world.index.queue_loops]
    return Run(inputs, np.array(estimate), np.array(true), np.array(end), length,
               [m.queue_loops for m in scenario.meters], _e1(out / QUEUE_E1_FILE))  # fmt: skip


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> list[Run]:
    return [_run(seed, tmp_path_factory.mktemp(f"seed{seed}")) for seed in SEEDS]


def _storage(run: Run) -> np.ndarray:
    return np.array(run.length_m) / QueueEstimateSettings().jam_spacing_m


def test_the_loops_counts_and_occupancy_are_sumos_e1_output(runs) -> None:
    for run in runs:
        for inputs, t_end in zip(run.inputs, run.end_s, strict=True):
            for counts, (queue, passage) in zip(inputs, run.loops, strict=True):
                assert counts.count_in_veh == run.e1[(queue, t_end)]["count"]
                assert counts.count_out_veh == run.e1[(passage, t_end)]["count"]
                assert counts.occupancy_in_pct == pytest.approx(
                    run.e1[(queue, t_end)]["occupancy"], abs=0.1
                )


def test_the_true_count_changes_by_what_sumos_loops_counted_in_and_out(runs) -> None:
    """Conservation checks the true count against SUMO's E1 file: between two interval ends
    it changes by the entrance loop's count less the passage loop's (a vehicle crossing a loop
    in the interval's last step may fall on either side)."""
    total = exact = 0
    for run in runs:
        for k in range(1, len(run.end_s)):
            t = run.end_s[k]
            for i, (queue, passage) in enumerate(run.loops):
                balance = run.e1[(queue, t)]["count"] - run.e1[(passage, t)]["count"]
                change = run.true[k, i] - run.true[k - 1, i]
                assert abs(change - balance) <= 2, (t, queue)
                exact += change == balance
                total += 1
    assert exact >= 0.9 * total, (exact, total)


def test_estimate_p95_error_within_10_percent_of_storage_in_congestion_and_free_flow(
    runs,
) -> None:
    errors: dict[tuple[int, str], list[float]] = {}
    for run in runs:
        storage = _storage(run)
        for i in range(len(storage)):
            queued = run.true[:, i] >= 0.25 * storage[i]
            for name, where in (("congested", queued), ("free", ~queued)):
                errors.setdefault((i, name), []).extend(
                    (np.abs(run.estimate[where, i] - run.true[where, i]) / storage[i]).tolist()
                )
    for (i, name), share in errors.items():
        if not share:
            continue  # ramps 1 and 2 never queue a quarter of their long storage
        p95 = float(np.percentile(share, 95))
        assert p95 <= 0.10, f"ramp {i + 1} {name}: p95 error {100 * p95:.1f} % of storage"
    # both regimes are well represented on the congested ramps 3 and 4, and ramp 4 fills up
    for i, congested in ((2, 10), (3, 50)):
        assert len(errors[(i, "congested")]) >= congested, (i, len(errors[(i, "congested")]))
        assert len(errors[(i, "free")]) >= 50
    assert max(run.true[:, 3].max() for run in runs) >= 0.9 * _storage(runs[0])[3]


def _thinned(inputs: list[LoopCounts], loop: str, share: float, seed: int) -> list[LoopCounts]:
    """The counts with each vehicle missed by ``loop`` (``in`` or ``out``) with probability
    ``share``: a loop that misses vehicles, injected into the estimator's input."""
    rng = np.random.default_rng(seed)
    field = "count_in_veh" if loop == "in" else "count_out_veh"
    return [
        dataclasses.replace(c, **{field: float(rng.binomial(int(getattr(c, field)), 1 - share))})
        for c in inputs
    ]


@pytest.mark.parametrize("loop", ["in", "out"])
def test_with_a_loop_missing_5_percent_the_filter_beats_the_count_balance(runs, loop) -> None:
    settings = QueueEstimateSettings(count_error_share=0.05)  # the loops' known error
    filtered, balance = [], []
    for s, run in enumerate(runs):
        storage = _storage(run)
        for i in range(len(storage)):
            seq = _thinned([x[i] for x in run.inputs], loop, 0.05, seed=100 * s + i)
            est = estimate_series(seq, run.length_m[i], settings)
            bal = count_balance(seq, run.length_m[i], settings)
            filtered.append(np.percentile(np.abs(est - run.true[:, i]), 95) / storage[i])
            balance.append(np.percentile(np.abs(bal - run.true[:, i]), 95) / storage[i])
    filtered_a, balance_a = np.array(filtered), np.array(balance)
    # the balance drifts (on the busy ramp 4 by most of its storage); the filter holds on
    assert balance_a.max() >= 0.5, balance_a.round(2)
    assert np.all(filtered_a <= balance_a + 0.01), (filtered_a.round(2), balance_a.round(2))
    assert filtered_a.mean() <= 0.5 * balance_a.mean(), (filtered_a.mean(), balance_a.mean())
    assert np.median(filtered_a) <= 0.10


def test_the_world_estimate_is_the_estimator_on_its_inputs(runs) -> None:
    run = runs[0]
    for i, length in enumerate(run.length_m):
        again = estimate_series([x[i] for x in run.inputs], length, QueueEstimateSettings())
        np.testing.assert_allclose(again, run.estimate[:, i])


def test_regimes_and_bounds() -> None:
    """The estimator on hand-made intervals: the balance, the occupancy's pull both ways when
    the queue covers the entrance loop or ran out, only upwards in between, and [0, storage]."""
    settings = QueueEstimateSettings()
    est = QueueEstimator(160.0, settings)  # 20 vehicles of storage
    assert est.storage_veh == 20.0
    standing = LoopCounts(10.0, 2.0, 0.0, greens=2)  # no unused green: a queue may stand
    assert est.regime(standing) == "bound"
    assert est.update(standing) == 8.0  # y = 0 is below: the balance alone
    covered = LoopCounts(0.0, 0.0, 80.0, greens=5)
    assert est.regime(covered) == "queue"
    before = est.estimate_veh
    after = est.update(covered)
    assert before < after <= 20.0  # pulled towards y = 160 * 80 / 500 = 25.6, capped
    ran_out = LoopCounts(0.0, 3.0, 0.0, greens=6)
    assert est.regime(ran_out) == "free"
    assert est.update(ran_out) < after - 3.0  # pulled down towards 0 beyond the balance
    assert QueueEstimator(160.0, settings).update(LoopCounts(0.0, 5.0, 0.0, greens=None)) == 0.0
    dark_queue = LoopCounts(5.0, 5.0, 10.0, greens=None, passage_speed_m_s=2.0)
    assert est.regime(dark_queue) == "bound"
    assert est.regime(dataclasses.replace(dark_queue, passage_speed_m_s=15.0)) == "free"
