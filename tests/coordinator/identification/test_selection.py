"""Cross-validated threshold and rank: the folds, the scores, the rule that picks the value."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rampnet.common.errors import ConfigError
from rampnet.coordinator.identification.dmdc import DMDcConfig, DMDcModel
from rampnet.coordinator.identification.selection import (
    DEFAULT_THRESHOLDS,
    SelectionConfig,
    select_rank,
    select_threshold,
)
from rampnet.coordinator.identification.sindyc import SINDYcConfig, SINDYcModel
from rampnet.coordinator.identification.validation import ValidationConfig, validate
from tests.coordinator.helpers import known_dataset
from tests.markdown import has_row, markdown_tables


@pytest.fixture(scope="module")
def data():
    return known_dataset(seeds=range(1, 5), steps=20, noise_pct=0.3)


def _best_by_rule(rows):
    """The documented rule, written out: fits the data, most folds accepted, lowest score."""
    pool = [r for r in rows if r.fits_data and math.isfinite(r.score_pct)]
    most = max(r.folds_accepted for r in pool)
    return min(
        (r for r in pool if r.folds_accepted == most), key=lambda r: (r.score_pct, r.n_parameters)
    )


def test_threshold_cv_scores_are_leave_one_seed_out_validations(data) -> None:
    grid = SelectionConfig(thresholds=(0.05, 2.0, 50.0))
    model, selection = select_threshold(data, selection=grid)
    assert selection.parameter == "threshold" and selection.method == "cv"
    assert selection.folds == ((1,), (2,), (3,), (4,))
    assert [r.value for r in selection.rows] == [0.05, 2.0, 50.0]
    # the row of threshold 2, recomputed by hand from four fits and validations
    row = selection.rows[1]
    fold_scores, accepted = [], 0
    for seed in (1, 2, 3, 4):
        train, test = data.split_by_seed([seed])
        report = validate(SINDYcModel.fit(train, SINDYcConfig(threshold=2.0)), test)
        fold_scores.append(np.mean([report.mean_rmse(h) for h in (1, 4, 7)]))
        accepted += report.accepted
    assert row.score_pct == pytest.approx(np.mean(fold_scores), rel=1e-12)
    assert row.folds_accepted == accepted
    everything = SINDYcModel.fit(data, SINDYcConfig(threshold=2.0))
    assert row.n_parameters == everything.n_nonzero
    assert row.max_station_parameters == int(everything.parameter_counts().max())
    # the model is the fit on all the data with the chosen value
    assert selection.chosen == _best_by_rule(selection.rows).value
    assert model.config.threshold == selection.chosen
    refit = SINDYcModel.fit(data, SINDYcConfig(threshold=selection.chosen))
    np.testing.assert_array_equal(model.coefficients, refit.coefficients)
    assert selection.persistence_score_pct > row.score_pct
    doc = selection.to_dict()
    json.dumps(doc, allow_nan=False)
    assert doc["chosen"] == selection.chosen and len(doc["table"]) == 3
    table = selection.table()
    (rows,) = markdown_tables(table)  # one table: the header and a row per candidate
    assert len(rows) == 4 and table.count("\n") == 4
    assert [row[0] for row in rows[1:]] == [
        f"{r.value:g}{' **chosen**' if r.value == selection.chosen else ''}" for r in selection.rows
    ]
    chosen = next(r for r in selection.rows if r.value == selection.chosen)
    assert [f"{chosen.value:g} **chosen**", f"{chosen.score_pct:.3f}"] in [r[:2] for r in rows]


def test_a_value_the_data_cannot_carry_is_not_chosen(data) -> None:
    """76 samples: at most 7 terms per station at share 0.1, so only the sparse fits qualify."""
    strict = ValidationConfig(max_parameter_share=0.1)
    grid = SelectionConfig(thresholds=(0.0, 0.05, 0.5, 2.0, 5.0, 20.0))
    _, selection = select_threshold(data, selection=grid, validation=strict)
    rows = {r.value: r for r in selection.rows}
    assert not rows[0.0].fits_data and rows[0.0].max_station_parameters == 18
    assert any(r.fits_data for r in selection.rows)
    chosen = rows[selection.chosen]
    assert chosen.fits_data and chosen is _best_by_rule(selection.rows)
    assert chosen.max_station_parameters <= 7


def test_rank_cv_tries_every_rank_and_prefers_folds_accepted(data) -> None:
    model, selection = select_rank(data)
    assert [r.value for r in selection.rows] == [1, 2, 3, 4, 5, 6]  # n + m + 1 = 6
    assert selection.chosen == _best_by_rule(selection.rows).value
    assert isinstance(model, DMDcModel) and model.config.rank == selection.chosen
    assert model.fit_info["rank"] == selection.chosen
    for r in selection.rows:
        assert r.n_parameters == 3 * r.value and r.max_station_parameters == r.value
        assert math.isfinite(r.aic) and math.isfinite(r.bic)
    # BIC penalises each parameter by ln(76) instead of 2
    r = selection.rows[0]
    assert r.bic - r.aic == pytest.approx(r.n_parameters * (math.log(76) - 2))


def test_score_horizons_pick_what_is_averaged(data) -> None:
    grid = SelectionConfig(ranks=(3, 5), score_horizons=(4, 7))
    _, selection = select_rank(data, selection=grid)
    assert selection.horizons == (4, 7)
    for r in selection.rows:
        assert set(r.rmse_pct) == {1, 4, 7}
        assert r.score_pct == pytest.approx((r.rmse_pct[4] + r.rmse_pct[7]) / 2, rel=1e-12)
    assert has_row(selection.table(), "rank", "score 4/7 (%)", "RMSE 1/4/7 (%)")
    with pytest.raises(ConfigError, match="among the validation's horizons"):
        select_rank(data, selection=SelectionConfig(score_horizons=(2,)))


def test_one_fitting_seed_takes_the_configured_value() -> None:
    one = known_dataset(seeds=[7], steps=20)
    model, selection = select_threshold(one, SINDYcConfig(threshold=0.3))
    assert selection.method == "config" and selection.chosen == 0.3 and selection.rows == ()
    assert "at least 2 fitting seeds, got [7]" in selection.note
    assert model.config.threshold == 0.3
    model, selection = select_rank(one, DMDcConfig(rank=None))
    assert selection.chosen is None and "rank full from the configuration" in selection.note
    assert selection.table() == selection.note


def test_many_seeds_are_grouped_into_contiguous_folds() -> None:
    many = known_dataset(seeds=range(10, 17), steps=12)
    _, selection = select_rank(many, selection=SelectionConfig(ranks=(2, 4), max_folds=3))
    assert selection.folds == ((10, 11, 12), (13, 14), (15, 16))
    assert "leave-one-group-out cross-validation over 3 folds" in selection.note
    assert [r.value for r in selection.rows] == [2, 4]


def test_selection_config_is_checked() -> None:
    assert SelectionConfig().thresholds == DEFAULT_THRESHOLDS
    assert SelectionConfig(thresholds=(1, 0.5, 1)).thresholds == (0.5, 1.0)
    bad_values = [
        {"thresholds": ()},
        {"thresholds": (-1.0,)},
        {"thresholds": (math.nan,)},
        {"ranks": (0,)},
        {"ranks": (1.5,)},
        {"max_folds": 1},
        {"max_folds": True},
        {"score_horizons": (0,)},
    ]
    for bad in bad_values:
        with pytest.raises(ConfigError, match="SelectionConfig"):
            SelectionConfig(**bad)
