"""Learning in the loop: the correction fit, the gate, failures that never stop control."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from rampnet.common.errors import ConfigError
from rampnet.coordinator.identification.online import (
    CorrectedModel,
    OnlineConfig,
    OnlineLearner,
    fit_correction,
    gate_figures,
    gate_verdict,
)
from rampnet.coordinator.model import DynamicsModel


@dataclass(frozen=True)
class Affine:
    """x(k+1) = A x + B u + c on 2 stations and 1 meter (% and veh/h)."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    station_ids: tuple[str, ...] = ("S1", "S2")
    meter_ids: tuple[str, ...] = ("M1",)

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.a @ np.asarray(x, dtype=float) + self.b @ np.asarray(u, dtype=float) + self.c

    def jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.a, self.b


TRUE = Affine(
    np.array([[0.6, 0.1], [0.2, 0.5]]), np.array([[0.004], [0.002]]), np.array([3.0, 4.0])
)
#: The starting model: the true one with its gain on the rate and its offset wrong.
WRONG = Affine(TRUE.a, np.array([[0.0], [0.0]]), np.array([6.0, 1.0]))


def _trajectory(model: DynamicsModel, steps: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    u = rng.uniform(200.0, 1800.0, size=(steps, 1))
    x = np.empty((steps + 1, 2))
    x[0] = (12.0, 15.0)
    for k in range(steps):
        x[k + 1] = model.predict(x[k], u[k]) + rng.normal(0.0, 0.05, size=2)
    return x, u


def test_corrected_model_is_base_plus_affine_correction() -> None:
    corr = CorrectedModel(WRONG, np.eye(2) * 0.1, np.array([[0.001], [0.0]]), np.array([1.0, -1.0]))
    x, u = np.array([10.0, 20.0]), np.array([900.0])
    expected = WRONG.predict(x, u) + 0.1 * x + np.array([0.9, 0.0]) + np.array([1.0, -1.0])
    np.testing.assert_allclose(corr.predict(x, u), expected)
    a, b = corr.jacobians(x, u)
    np.testing.assert_allclose(a, TRUE.a + np.eye(2) * 0.1)
    np.testing.assert_allclose(b, [[0.001], [0.0]])
    assert isinstance(corr, DynamicsModel)
    assert corr.station_ids == WRONG.station_ids and corr.meter_ids == WRONG.meter_ids


def test_fit_correction_recovers_what_the_base_model_misses() -> None:
    x, u = _trajectory(TRUE, 60)
    fitted = fit_correction(WRONG, x, u, np.ones(60), ridge=1e-3)
    np.testing.assert_allclose(fitted.b + WRONG.b, TRUE.b, atol=2e-4)
    x_test, u_test = _trajectory(TRUE, 20, seed=1)
    errors = gate_figures(fitted, WRONG, x_test, u_test, horizon=3)
    assert errors["candidate_rmse_1_pct"] < 0.2 < errors["current_rmse_1_pct"]


def _run(learner: OnlineLearner, x: np.ndarray, u: np.ndarray) -> list:
    events = []
    for k in range(len(x)):
        learner.observe(k, x[k], u[k - 1] if k else None)
        event = learner.take(k)
        if event is not None:
            events.append(event)
        learner.start_if_due(k)
    return events


def test_the_gate_swaps_in_a_better_model_and_logs_its_figures() -> None:
    config = OnlineConfig(refit_every=4, window_steps=40, gate_steps=5, min_fit_steps=8,
                          ridge=1e-2)  # fmt: skip
    learner = OnlineLearner(WRONG, config, wait_s=None)
    x, u = _trajectory(TRUE, 30)
    events = _run(learner, x, u)
    assert events and events[0].accepted, events
    first = events[0]
    assert first.version == 1 and learner.version >= 1
    assert first.figures["candidate_rmse_1_pct"] < first.figures["current_rmse_1_pct"]
    assert first.figures["candidate_rmse_n_pct"] < first.figures["current_rmse_n_pct"]
    assert first.figures["fit_steps"] >= 8 and first.figures["gate_steps"] == 5
    assert isinstance(learner.model, CorrectedModel)
    # every candidate was judged on steps its fit had not seen: it started one step earlier
    assert all(e.figures["started_k"] == e.k - 1 for e in events)


def test_a_candidate_no_better_than_the_true_model_is_rejected() -> None:
    config = OnlineConfig(refit_every=4, window_steps=40, gate_steps=5, min_fit_steps=8,
                          ridge=1e3)  # fmt: skip
    learner = OnlineLearner(TRUE, config, wait_s=None)
    x, u = _trajectory(TRUE, 30)
    events = _run(learner, x, u)
    assert events and not any(e.accepted for e in events)
    assert learner.version == 0 and learner.model is TRUE
    assert all("not below" in e.reason for e in events)


def test_a_fit_that_raises_keeps_the_model_and_says_why() -> None:
    config = OnlineConfig(refit_every=4, window_steps=40, gate_steps=5, min_fit_steps=8)
    learner = OnlineLearner(WRONG, config, wait_s=None)
    learner.inject_failure = RuntimeError("injected: the solver ran out of memory")
    x, u = _trajectory(TRUE, 20)
    events = _run(learner, x, u)
    assert events and all(not e.accepted for e in events)
    assert "fit failed" in events[0].reason and "injected" in events[0].reason
    assert learner.model is WRONG and learner.version == 0


def test_nan_in_recorded_data_breaks_the_chain_and_is_not_fitted() -> None:
    config = OnlineConfig(refit_every=1, window_steps=40, gate_steps=2, gate_horizon=1,
                          min_fit_steps=3)  # fmt: skip
    learner = OnlineLearner(WRONG, config, wait_s=None)
    x, u = _trajectory(TRUE, 10)
    for k in range(4):
        learner.observe(k, x[k], u[k - 1] if k else None)
    assert learner.steps == 3
    learner.observe(4, np.array([np.nan, 10.0]), u[3])
    assert learner.steps == 3  # nothing recorded
    learner.observe(5, x[5], u[4])
    assert learner.steps == 0  # a new chain starts from the next finite state
    learner.observe(6, x[6], u[5])
    assert learner.steps == 1


def test_a_bounded_wait_takes_a_slow_fit_at_a_later_step() -> None:
    config = OnlineConfig(refit_every=4, window_steps=40, gate_steps=5, min_fit_steps=8)
    learner = OnlineLearner(WRONG, config, wait_s=0.0)
    x, u = _trajectory(TRUE, 14)
    for k in range(len(x)):
        learner.observe(k, x[k], u[k - 1] if k else None)
    assert learner.start_if_due(13)
    learner._fit.join()  # type: ignore[union-attr]
    assert learner.take(14) is not None  # done by now: taken without waiting


def _figures(candidate: tuple[float, float], current: tuple[float, float],
             persistence: tuple[float, float]) -> dict[str, float]:  # fmt: skip
    """Gate figures (1-step, N-step RMSE in %) of the three forecasts."""
    return {f"{who}_rmse_{h}_pct": value
            for who, pair in (("candidate", candidate), ("current", current),
                              ("persistence", persistence))
            for h, value in zip(("1", "n"), pair, strict=True)}  # fmt: skip


def test_a_candidate_better_than_the_model_but_worse_than_persistence_is_rejected() -> None:
    # the measured glendale case: the current model is worse than persistence, the candidate
    # better than it but still worse than persistence (one step, then N steps ahead)
    one_step = _figures(candidate=(5.0, 8.0), current=(10.0, 12.0), persistence=(4.0, 9.0))
    n_step = _figures(candidate=(3.0, 8.0), current=(10.0, 12.0), persistence=(4.0, 6.0))
    accepted, reason = gate_verdict(one_step, 0.1)
    assert not accepted and "not below persistence's 4.000 %" in reason
    accepted, reason = gate_verdict(n_step, 0.1)
    assert not accepted and "N-step 8.000 % not below persistence's 6.000 %" in reason
    # the first rule let both in, since the current model does not beat persistence either
    assert gate_verdict(one_step, 0.1, must_beat_persistence=False)[0]
    assert gate_verdict(n_step, 0.1, must_beat_persistence=False)[0]
    better = _figures(candidate=(3.0, 5.0), current=(10.0, 12.0), persistence=(4.0, 6.0))
    assert gate_verdict(better, 0.1) == (
        True, "1-step 3.000 < 10.000 %, N-step 5.000 < 12.000 %, persistence 4.000 / 6.000 %"
    )  # fmt: skip


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"refit_every": 0}, "refit_every must be an integer >= 1"),
        ({"forgetting": 1.5}, r"forgetting must be in \(0, 1\]"),
        ({"ridge": 0.0}, "ridge must be a finite number > 0"),
        ({"gate_horizon": 9}, "gate_horizon"),
        ({"window_steps": 10}, "window_steps"),
        ({"must_beat_persistence": "yes"}, "must_beat_persistence must be true or false"),
    ],
)
def test_settings_are_checked(changes, match) -> None:
    with pytest.raises(ConfigError, match=match):
        OnlineConfig(**changes)
