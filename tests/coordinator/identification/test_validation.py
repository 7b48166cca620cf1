"""Validation on held-out data: accept a good model, reject bad ones with reasons."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rampnet.common.errors import ConfigError, ModelError
from rampnet.coordinator.identification.dmdc import DMDcConfig, DMDcModel
from rampnet.coordinator.identification.sindyc import SINDYcConfig, SINDYcModel
from rampnet.coordinator.identification.validation import (
    ValidationConfig,
    capacity_reason,
    closed_loop_error,
    plot_derivative_fit,
    validate,
)
from tests.coordinator.helpers import known_dataset, true_model


@pytest.fixture(scope="module")
def held_out():
    return known_dataset(seeds=range(100, 103), steps=30, noise_pct=0.05)


class _Persistence:
    """x(k+1) = x(k), through predict only (no predict_many)."""

    station_ids = ("S1", "S2", "S3")
    meter_ids = ("M1", "M2")

    def predict(self, x, u):
        return np.asarray(x, dtype=float).copy()

    def jacobians(self, x, u):
        return np.eye(3), np.zeros((3, 2))


def test_accepts_the_true_model(held_out) -> None:
    report = validate(true_model(), held_out)
    assert report.accepted, report.reasons
    assert report.reasons == []
    assert report.horizons == (1, 4, 7)
    for h in report.horizons:
        assert report.mean_rmse(h) < report.mean_persistence(h)
        assert report.n_windows[h] == 3 * (30 - h)
    assert report.skill(4) > 0.5
    rows = report.station_table()
    assert [r["station"] for r in rows] == ["S1", "S2", "S3"]
    assert set(rows[0]) == {
        "station",
        "rmse_1",
        "persistence_1",
        "rmse_4",
        "persistence_4",
        "rmse_7",
        "persistence_7",
    }
    json.dumps(report.to_dict(), allow_nan=False)
    assert "ACCEPTED" in report.summary()


def test_rejects_a_wrong_sign_model(held_out) -> None:
    report = validate(true_model(sign_flip=True), held_out)
    assert not report.accepted
    text = " ".join(report.reasons)
    assert "leave [0, 100] %" in text
    assert "does not beat persistence at 4 steps" in text
    doc = report.to_dict()
    json.dumps(doc, allow_nan=False)  # inf / NaN made JSON-safe
    assert doc["accepted"] is False


def test_rejects_non_finite_rollouts(held_out) -> None:
    model = true_model()
    exploding = type(model)(
        model.station_ids, model.meter_ids, model.coefficients * 1e6, model.powers, model.u_scale
    )
    report = validate(exploding, held_out)
    assert not report.accepted
    assert any("not finite" in r for r in report.reasons)
    json.dumps(report.to_dict(), allow_nan=False)


def test_persistence_itself_does_not_beat_persistence(held_out) -> None:
    report = validate(_Persistence(), held_out)
    assert not report.accepted
    assert report.reasons == [report.reasons[0]]
    assert "does not beat persistence" in report.reasons[0]
    np.testing.assert_allclose(report.rmse_pct[4], report.persistence_rmse_pct[4])


def test_improvement_margin_and_tolerance(held_out) -> None:
    strict = ValidationConfig(min_improvement=0.999)
    assert not validate(true_model(), held_out, strict).accepted
    with pytest.raises(ConfigError, match="reject_horizon"):
        ValidationConfig(horizons=(1, 7), reject_horizon=4)
    with pytest.raises(ConfigError, match="min_improvement"):
        ValidationConfig(min_improvement=1.0)


def test_short_trajectories_and_mismatch(held_out) -> None:
    short = known_dataset(seeds=[5], steps=3)
    report = validate(true_model(), short)
    assert not report.accepted
    assert any("no held-out window of 4 steps" in r for r in report.reasons)
    other = DMDcModel(("A", "B", "C"), ("M1", "M2"), np.eye(3), np.zeros((3, 2)), np.zeros(3))
    with pytest.raises(ModelError, match="do not match"):
        validate(other, held_out)


def test_derivative_fit_png(held_out, tmp_path: Path) -> None:
    path = plot_derivative_fit(true_model(), held_out[0], tmp_path / "fig" / "fit.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_refuses_more_terms_than_the_data_can_carry(held_out) -> None:
    """2 runs of 5 states: 8 samples; 3 stations x 18 library terms, none pruned at threshold 0."""
    tiny = known_dataset(seeds=[1, 2], steps=5, noise_pct=0.05)
    model = SINDYcModel.fit(tiny, SINDYcConfig(threshold=0.0))
    assert model.fit_info["n_samples"] == 8
    assert list(model.parameter_counts()) == [18, 18, 18]
    report = validate(model, held_out)
    assert not report.accepted
    assert report.reasons[0] == (
        "more terms than the data can carry: 54 nonzero coefficients from 24 data values "
        "(8 fitting samples x 3 stations); 3 of 3 stations have more than 4 (half of their 8 "
        "samples), most S1 with 18"
    )
    # the rule is the share of samples: 18 terms pass from 36 samples, and without the rule
    assert capacity_reason(model, ValidationConfig(max_parameter_share=None)) is None
    more = SINDYcModel.fit(known_dataset(seeds=range(1, 10), steps=5), SINDYcConfig(threshold=0))
    assert more.fit_info["n_samples"] == 36 and capacity_reason(more) is None
    with pytest.raises(ConfigError, match="max_parameter_share"):
        ValidationConfig(max_parameter_share=0.0)


def test_dmdc_counts_its_rank_as_parameters() -> None:
    data = known_dataset(seeds=[1, 2], steps=5)
    full = DMDcModel.fit(data)
    assert list(full.parameter_counts()) == [6, 6, 6]  # [A | B | c]: 3 + 2 + 1, rank 6
    assert "18 free parameters from 24 data values" in capacity_reason(full)
    assert list(DMDcModel.fit(data, DMDcConfig(rank=2)).parameter_counts()) == [2, 2, 2]
    assert capacity_reason(DMDcModel.fit(data, DMDcConfig(rank=4))) is None
    # a model without fit_info (built by hand) is not checked
    assert capacity_reason(true_model()) is None


def test_closed_loop_error_by_hand() -> None:
    x = np.array([[10.0, 20.0], [11.0, 19.0], [12.0, 18.0], [14.0, 18.0], [15.0, 17.0]])
    off = np.array([[1.0, -2.0], [3.0, 0.0]])  # prediction error at leads 1 and 2
    x_pred = [x[k + 1 : k + 3] + off[: len(x[k + 1 : k + 3])] for k in range(4)]
    x_pred[1] = None  # no plan at step 1 (local fallback)
    x_pred.append(np.full((2, 2), 15.0))  # last step: nothing left to score
    err = closed_loop_error(x, x_pred, ["A", "B"])
    assert err.horizon == 2
    # lead 1 scored at k = 0, 2, 3; lead 2 at k = 0, 2 (k = 3 reaches past the run)
    assert list(err.n_windows) == [3, 2]
    np.testing.assert_allclose(err.one_step_pct, [1.0, 2.0])
    np.testing.assert_allclose(err.n_step_pct, [3.0, 0.0])
    # persistence on the same windows: x(k+l) - x(k)
    p1 = np.sqrt(np.mean(np.array([[1.0, -1.0], [2.0, 0.0], [1.0, -1.0]]) ** 2, axis=0))
    p2 = np.sqrt(np.mean(np.array([[2.0, -2.0], [3.0, -1.0]]) ** 2, axis=0))
    np.testing.assert_allclose(err.persistence_rmse_pct, [p1, p2])
    doc = err.to_dict()
    json.dumps(doc, allow_nan=False)
    assert doc["rmse_pct"]["2"] == [3.0, 0.0] and doc["n_windows"] == {"1": 3, "2": 2}


def test_closed_loop_error_on_a_trajectory(held_out) -> None:
    """The true model's own one-step predictions along a noisy run: the error is the noise."""
    traj = held_out[0]
    model = true_model()
    x_pred = [model.predict(traj.x[k], traj.u[k])[None, :] for k in range(traj.n_pairs)]
    err = closed_loop_error(traj, x_pred)
    assert err.station_ids == traj.station_ids and err.horizon == 1
    assert err.n_windows[0] == traj.n_pairs
    assert np.all(err.one_step_pct < err.persistence_rmse_pct[0])
    expected = np.sqrt(np.mean((np.vstack(x_pred) - traj.x[1:]) ** 2, axis=0))
    np.testing.assert_allclose(err.one_step_pct, expected)


def test_closed_loop_error_rejects_bad_predictions() -> None:
    x = np.zeros((4, 2))
    with pytest.raises(ModelError, match=r"x_pred\[1\] has shape \(3,\)"):
        closed_loop_error(x, [np.zeros((2, 2)), np.zeros(3)])
    with pytest.raises(ModelError, match="non-finite"):
        closed_loop_error(x, [np.full((2, 2), np.nan)])
    with pytest.raises(ModelError, match="no prediction"):
        closed_loop_error(x, [None, None])
    with pytest.raises(ModelError, match="5 predictions for a run of 4"):
        closed_loop_error(x, [np.zeros((1, 2))] * 5)
