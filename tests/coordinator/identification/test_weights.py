"""Weighted fits: per-sample weights in SINDYc (STLSQ's sample_weight) and DMDc (rows scaled by
sqrt(w)), and per-trajectory weights through ``identify``. No weights is today's fit, and
weights of 1 change nothing (DMDc bit for bit, SINDYc to 1e-12)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rampnet.common.errors import DatasetError
from rampnet.coordinator.identification.dataset import Dataset, save_trajectory
from rampnet.coordinator.identification.dmdc import DMDcConfig, DMDcModel
from rampnet.coordinator.identification.identify import identify
from rampnet.coordinator.identification.model_io import read_model_file, update_provenance
from rampnet.coordinator.identification.sindyc import SINDYcConfig, SINDYcModel
from rampnet.coordinator.identification.synthetic import (
    CorridorConfig,
    corridor_dataset,
    corridor_topology,
)
from tests.coordinator.helpers import known_dataset

_CONFIGS = {
    "full": SINDYcConfig(),
    "local": SINDYcConfig(library="local", neighbourhood=1),
    "study": SINDYcConfig.study(),
    "centred": SINDYcConfig(center=True, x_scale=0.01, normalize_columns=False),
    "ensemble": SINDYcConfig(ensemble=5, ensemble_seed=3),
}


@pytest.fixture(scope="module")
def noisy() -> Dataset:
    return known_dataset(range(5), steps=30, noise_pct=0.3)


@pytest.fixture(scope="module")
def corridor() -> Dataset:
    return corridor_dataset(CorridorConfig(n=4, steps=30), range(6))


@pytest.mark.parametrize("rank", [None, 3])
def test_dmdc_weights_of_one_are_the_unweighted_fit_bit_for_bit(noisy: Dataset, rank) -> None:
    config = DMDcConfig(rank=rank)
    plain = DMDcModel.fit(noisy, config)
    ones = DMDcModel.fit(noisy, config, sample_weight=np.ones(noisy.n_pairs))
    for name in ("a", "b", "c"):
        np.testing.assert_array_equal(getattr(ones, name), getattr(plain, name))
    assert plain.fit_info["rank"] == ones.fit_info["rank"]
    assert "sample_weight" not in plain.fit_info
    assert ones.fit_info["sample_weight"] == {"min": 1.0, "max": 1.0, "mean": 1.0}


@pytest.mark.parametrize("name", list(_CONFIGS))
def test_sindyc_weights_of_one_are_the_unweighted_fit(corridor: Dataset, name: str) -> None:
    config, topology = _CONFIGS[name], corridor_topology(4)
    plain = SINDYcModel.fit(corridor, config, topology)
    ones = SINDYcModel.fit(corridor, config, topology, sample_weight=np.ones(corridor.n_pairs))
    np.testing.assert_array_equal(ones.powers, plain.powers)
    np.testing.assert_allclose(ones.coefficients, plain.coefficients, rtol=0, atol=1e-12)
    assert ones.n_nonzero == plain.n_nonzero


def test_dmdc_weights_solve_the_weighted_least_squares(noisy: Dataset) -> None:
    weights = noisy.sample_weights([0.2, 1.0, 3.0, 0.5, 2.0])
    model = DMDcModel.fit(noisy, DMDcConfig(u_scale=1.0), sample_weight=weights)
    omega = np.vstack([np.hstack([t.x[:-1], t.u, np.ones((t.n_pairs, 1))]) for t in noisy])
    target = np.vstack([t.x[1:] for t in noisy])
    root = np.sqrt(weights)[:, None]
    g = np.linalg.lstsq(omega * root, target * root, rcond=None)[0].T
    np.testing.assert_allclose(np.hstack([model.a, model.b, model.c[:, None]]), g, atol=1e-9)
    assert not np.allclose(model.a, DMDcModel.fit(noisy, DMDcConfig(u_scale=1.0)).a, atol=1e-6)


@pytest.mark.parametrize("kind", ["sindyc", "dmdc"])
def test_an_integer_weight_is_the_trajectory_repeated(noisy: Dataset, kind: str) -> None:
    """Weights 1, 2, 1, 0, 1 fit as the data with trajectory 1 twice and trajectory 3 left out."""
    weights = noisy.sample_weights([1.0, 2.0, 1.0, 0.0, 1.0])
    same = Dataset((noisy[0], noisy[1], noisy[1], noisy[2], noisy[4]))
    if kind == "dmdc":
        weighted, repeated = DMDcModel.fit(noisy, sample_weight=weights), DMDcModel.fit(same)
        for name in ("a", "b", "c"):
            np.testing.assert_allclose(getattr(weighted, name), getattr(repeated, name),
                                       rtol=1e-9, atol=1e-12)  # fmt: skip
    else:
        config = SINDYcConfig(threshold=0.0)
        weighted_s = SINDYcModel.fit(noisy, config, sample_weight=weights)
        repeated_s = SINDYcModel.fit(same, config)
        np.testing.assert_allclose(weighted_s.coefficients, repeated_s.coefficients,
                                   rtol=1e-7, atol=1e-10)  # fmt: skip


def test_bad_sample_weights_are_refused(noisy: Dataset) -> None:
    n = noisy.n_pairs
    cases = [
        (np.ones(n - 1), r"shape \(144,\), expected \(145,\)"),
        (np.r_[np.ones(n - 1), -1.0], r"sample_weight\[144\] = -1.0 must be finite and >= 0"),
        (np.r_[np.nan, np.ones(n - 1)], r"sample_weight\[0\] = nan must be finite"),
        (np.zeros(n), "every sample_weight is zero"),
        (["a"] * n, "not a numeric array"),
    ]
    for fit in (DMDcModel.fit, SINDYcModel.fit):
        for weights, message in cases:
            with pytest.raises(DatasetError, match=message.replace("144", str(n - 1))
                               .replace("145", str(n))):  # fmt: skip
                fit(noisy, sample_weight=weights)
    with pytest.raises(DatasetError, match="4 trajectory weights for 5 trajectories"):
        noisy.sample_weights([1.0] * 4)


# ------------------------------------------------------------------ identify(..., weights=...)
@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    root = tmp_path_factory.mktemp("weights")
    data = corridor_dataset(CorridorConfig(n=4, steps=30), range(8))
    return [save_trajectory(t, root / "trajectories" / f"alinea_seed{t.seed}.npz") for t in data]


def _body(path: Path) -> dict:
    doc = json.loads(path.read_text())
    return {key: doc[key] for key in ("kind", doc["kind"], "targets")}


@pytest.mark.parametrize(("kind", "exact"), [("dmdc", True), ("sindyc", False)])
def test_identify_with_weights_of_one_is_identify_without(
    files: list[Path], tmp_path: Path, kind: str, exact: bool
) -> None:
    plain = identify(files, tmp_path / "plain.json", kind=kind, holdout_seeds=[6, 7])
    ones = identify(files, tmp_path / "ones.json", kind=kind, holdout_seeds=[6, 7],
                    weights={f: 1.0 for f in files})  # fmt: skip
    by_seed = identify(files, tmp_path / "seeds.json", kind=kind, holdout_seeds=[6, 7],
                       weights=dict.fromkeys(range(6), 1.0))  # fmt: skip
    for other in (ones, by_seed):
        if exact:
            assert _body(other.model_path) == _body(plain.model_path)
        else:
            np.testing.assert_allclose(other.model.coefficients, plain.model.coefficients,
                                       rtol=0, atol=1e-12)  # fmt: skip
    saved = read_model_file(ones.model_path)
    assert saved.provenance["weights"] == {str(f.resolve()): 1.0 for f in files[:6]}
    assert "weights" not in read_model_file(plain.model_path).provenance


@pytest.mark.parametrize("kind", ["dmdc", "sindyc"])
def test_identify_weights_change_the_fit_not_the_scale(
    files: list[Path], tmp_path: Path, kind: str
) -> None:
    """Decaying weights change the coefficients; scaling every weight by 4 does not (they are
    brought to mean 1 over the fitting samples)."""
    decay = {f: 0.5 ** (5 - i) for i, f in enumerate(files)}
    first = identify(files, tmp_path / "a.json", kind=kind, holdout_seeds=[6, 7], weights=decay)
    scaled = identify(files, tmp_path / "b.json", kind=kind, holdout_seeds=[6, 7],
                      weights={f: 4 * w for f, w in decay.items()})  # fmt: skip
    equal = identify(files, tmp_path / "c.json", kind=kind, holdout_seeds=[6, 7],
                     weights=dict.fromkeys(files, 0.3))  # fmt: skip

    def coefficients(result) -> np.ndarray:
        m = result.model
        return m.coefficients if kind == "sindyc" else np.hstack([m.a, m.b])

    assert not np.allclose(coefficients(first), coefficients(equal), atol=1e-9)
    np.testing.assert_allclose(coefficients(scaled), coefficients(first), rtol=1e-9, atol=1e-12)
    assert first.model.fit_info["sample_weight"]["mean"] == pytest.approx(1.0)
    # the threshold / rank is cross-validated on the unweighted data: the same for all three
    assert first.selection.chosen == equal.selection.chosen == scaled.selection.chosen


def test_identify_refuses_incomplete_or_unknown_weights(files: list[Path], tmp_path: Path) -> None:
    out = tmp_path / "m.json"
    with pytest.raises(DatasetError, match=r"no weight for the fitting trajectory .*seed5"):
        identify(files, out, kind="dmdc", holdout_seeds=[6, 7], weights={f: 1.0 for f in files[:5]})
    with pytest.raises(DatasetError, match=r"weights name \[99\], which are not trajectories"):
        identify(files, out, kind="dmdc", holdout_seeds=[6, 7],
                 weights={**dict.fromkeys(range(8), 1.0), 99: 1.0})  # fmt: skip
    with pytest.raises(DatasetError, match="must be finite and >= 0"):
        identify(files, out, kind="dmdc", holdout_seeds=[6, 7],
                 weights={**dict.fromkeys(range(8), 1.0), 2: float("nan")})  # fmt: skip
    with pytest.raises(DatasetError, match="every sample_weight is zero"):
        identify(files, out, kind="dmdc", holdout_seeds=[6, 7], weights=dict.fromkeys(range(8), 0))
    assert not out.exists()


def test_update_provenance_keeps_the_model(files: list[Path], tmp_path: Path) -> None:
    result = identify(files, tmp_path / "m.json", kind="sindyc", holdout_seeds=[6, 7])
    before = read_model_file(result.model_path)
    update_provenance(result.model_path, {"lineage": [{"round": 0, "x": float("nan")}]})
    after = read_model_file(result.model_path)
    np.testing.assert_array_equal(after.model.coefficients, before.model.coefficients)
    assert after.provenance["lineage"] == [{"round": 0, "x": None}]
    assert after.provenance["fit"] == before.provenance["fit"]
    with pytest.raises(Exception, match="does not exist"):
        update_provenance(tmp_path / "nothing.json", {})
