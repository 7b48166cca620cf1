"""SINDYc: recovery of known sparse dynamics, the local library, Jacobians."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rampnet.common.errors import ConfigError, ModelError
from rampnet.coordinator.identification.dataset import Dataset
from rampnet.coordinator.identification.library import PolynomialTerms
from rampnet.coordinator.identification.sindyc import SINDYcConfig, SINDYcModel, differentiate
from rampnet.coordinator.identification.synthetic import corridor_topology
from rampnet.coordinator.identification.topology import Topology
from rampnet.coordinator.model import DynamicsModel
from tests.coordinator.helpers import (
    METERS,
    STATIONS,
    finite_difference_jacobians,
    known_dataset,
    true_model,
)

EXACT = SINDYcConfig.study(threshold=1e-4, alpha=1e-6)


def _assert_recovers(model: SINDYcModel, rtol: float, atol: float) -> None:
    truth = true_model()
    # compare on the union of features, by exponents
    est = {tuple(p): model.coefficients[:, j] for j, p in enumerate(model.powers)}
    ref = {tuple(p): truth.coefficients[:, j] for j, p in enumerate(truth.powers)}
    for key in set(est) | set(ref):
        got = est.get(key, np.zeros(3))
        want = ref.get(key, np.zeros(3))
        np.testing.assert_allclose(got, want, rtol=rtol, atol=atol, err_msg=str(key))
    support = {(i, k) for k, col in est.items() for i in np.flatnonzero(col)}
    true_support = {(i, k) for k, col in ref.items() for i in np.flatnonzero(col)}
    assert support == true_support


def test_recovers_known_sparse_dynamics(known_data) -> None:
    model = SINDYcModel.fit(known_data, EXACT)
    assert isinstance(model, DynamicsModel)
    _assert_recovers(model, rtol=1e-6, atol=1e-9)
    assert model.fit_info["n_samples"] == 6 * 39
    assert model.fit_info["n_candidate_terms"] == 3 * 21
    assert model.interval_s == 120.0 and model.scenario == "known"


def test_recovers_with_measurement_noise() -> None:
    noisy = known_dataset(seeds=range(20), steps=60, noise_pct=0.01)
    model = SINDYcModel.fit(noisy, dataclasses.replace(EXACT, threshold=2e-4))
    truth = true_model()
    est = {tuple(p): model.coefficients[:, j] for j, p in enumerate(model.powers)}
    for j, key in enumerate(map(tuple, truth.powers)):
        for i in np.flatnonzero(truth.coefficients[:, j]):
            assert est[key][i] == pytest.approx(truth.coefficients[i, j], rel=0.02), (i, key)
    for key, col in est.items():
        spurious = [
            i
            for i in np.flatnonzero(col)
            if key not in set(map(tuple, truth.powers))
            or truth.coefficients[i, [tuple(p) for p in truth.powers].index(key)] == 0
        ]
        assert all(abs(col[i]) < 1e-3 for i in spurious), (key, col)


def test_local_library_recovers_and_respects_neighbourhood(known_data) -> None:
    topo = Topology.chain(STATIONS, METERS)
    model = SINDYcModel.fit(
        known_data, dataclasses.replace(EXACT, library="local", neighbourhood=1), topo
    )
    _assert_recovers(model, rtol=1e-6, atol=1e-9)
    # station S3 may not use meter M1 (attached to S1, two hops away)
    hood = topo.neighbourhood(1)
    allowed = np.hstack([hood.stations, hood.meters])  # (n, n + m)
    uses = model.powers > 0  # (F, n + m)
    for i in range(3):
        for j in np.flatnonzero(model.coefficients[i]):
            assert np.all(allowed[i][uses[j]]), (i, model.feature_names[j])
    with pytest.raises(ConfigError, match="needs a Topology"):
        SINDYcModel.fit(known_data, dataclasses.replace(EXACT, library="local"))


@pytest.mark.parametrize(("hops", "sizes"), [(1, (6, 12)), (2, (12, 24))])
def test_local_library_grows_linearly(hops, sizes) -> None:
    from rampnet.coordinator.identification.synthetic import CorridorConfig, corridor_dataset

    counts = {}
    for n in sizes:
        data = corridor_dataset(CorridorConfig(n=n, steps=10), range(2))
        config = SINDYcConfig(library="local", neighbourhood=hops)
        local = SINDYcModel.fit(data, config, corridor_topology(n))
        counts[n] = local.fit_info["n_candidate_terms"]
    small, large = sizes
    assert counts[large] < 2.3 * counts[small]
    full_terms = {n: n * (2 * n + 1) * (2 * n + 2) // 2 for n in sizes}
    assert full_terms[large] > 7 * full_terms[small]


def test_trajectories_are_not_concatenated(known_data) -> None:
    # every run starts from a random state: a difference straddling two runs would spoil the
    # exact fit. The same runs glued into one trajectory do spoil it.
    _assert_recovers(SINDYcModel.fit(known_data, EXACT), rtol=1e-6, atol=1e-9)
    trajs = list(known_data)
    glued = dataclasses.replace(
        trajs[0],
        x=np.vstack([t.x for t in trajs]),
        u=np.vstack([np.vstack([t.u, t.u[-1:]]) for t in trajs])[:-1],
        flow=np.vstack([t.flow for t in trajs]),
    )
    wrong = SINDYcModel.fit(Dataset((glued,)), EXACT)
    with pytest.raises(AssertionError):
        _assert_recovers(wrong, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("library", ["full", "local"])
def test_jacobians_match_finite_differences(corridor_data, library: str, rng) -> None:
    train, _ = corridor_data
    model = SINDYcModel.fit(train, SINDYcConfig(library=library), corridor_topology(6))
    assert model.n_nonzero > 50
    for _ in range(3):
        x = rng.uniform(5, 40, 6)
        u = rng.uniform(200, 1800, 6)
        a, b = model.jacobians(x, u)
        assert a.shape == (6, 6) and b.shape == (6, 6)
        a_fd, b_fd = finite_difference_jacobians(model, x, u)
        np.testing.assert_allclose(a, a_fd, rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(b, b_fd, rtol=1e-5, atol=1e-9)


def test_predict_is_x_plus_derivative_and_batches(known_data) -> None:
    model = true_model()
    x, u = known_data[0].x[:-1], known_data[0].u
    np.testing.assert_allclose(model.predict_many(x, u), known_data[0].x[1:], rtol=1e-12)
    np.testing.assert_allclose(model.predict(x[3], u[3]), known_data[0].x[4], rtol=1e-12)
    with pytest.raises(ModelError, match="expected x of shape"):
        model.predict(np.zeros(2), np.zeros(2))
    with pytest.raises(ModelError, match="one point"):
        model.jacobians(x, u)


def test_feature_names_match_pysindy_order(known_data) -> None:
    model = SINDYcModel.fit(known_data, EXACT)
    names = model.feature_names
    assert names[:4] == ("1", "x[S1]", "x[S2]", "x[S3]")
    assert "x[S1] u[M1]" in names and "u[M2]^2" in names
    assert len(names) == model.coefficients.shape[1] == 21
    assert model.equations()[2].startswith("x[S3]' = ")


def test_differentiation_methods(known_data) -> None:
    x = known_data[0].x
    np.testing.assert_allclose(differentiate(x, "forward")[:-1], np.diff(x, axis=0))
    centred = differentiate(x, "centered")
    np.testing.assert_allclose(centred[1:-1], (x[2:] - x[:-2]) / 2)
    model = SINDYcModel.fit(known_data, SINDYcConfig(differentiation="centered"))
    assert model.config.differentiation == "centered"


@pytest.mark.parametrize(
    ("changes", "needle"),
    [
        ({"threshold": -1.0}, "threshold must be >= 0"),
        ({"degree": 0}, "degree must be an integer >= 1"),
        ({"u_scale": 0.0}, "u_scale must be > 0"),
        ({"library": "global"}, "library must be one of"),
        ({"differentiation": "spline"}, "differentiation must be one of"),
        ({"neighbourhood": -1}, "neighbourhood must be an integer >= 0"),
        ({"unbias": "yes"}, "unbias must be true or false"),
    ],
)
def test_config_errors(changes, needle) -> None:
    with pytest.raises(ConfigError) as info:
        SINDYcConfig(**changes)
    assert needle in str(info.value)


def test_model_checks_shapes() -> None:
    powers = PolynomialTerms(np.array([[0, 0], [1, 0]])).powers
    with pytest.raises(ModelError, match="expected n \\+ m = 3"):
        SINDYcModel(("S1", "S2"), ("M1",), np.zeros((2, 2)), powers, 0.1)
    with pytest.raises(ModelError, match="coefficients has shape"):
        SINDYcModel(("S1",), ("M1",), np.zeros((2, 2)), powers, 0.1)
    with pytest.raises(ModelError, match="non-finite"):
        SINDYcModel(("S1",), ("M1",), np.array([[np.nan, 0.0]]), powers, 0.1)


def test_cubic_library_jacobians(known_data, rng) -> None:
    model = SINDYcModel.fit(known_data, SINDYcConfig(degree=3, alpha=1e-3))
    assert model.powers.sum(axis=1).max() == 3
    x, u = rng.uniform(5, 30, 3), rng.uniform(200, 1800, 2)
    a, b = model.jacobians(x, u)
    a_fd, b_fd = finite_difference_jacobians(model, x, u)
    np.testing.assert_allclose(a, a_fd, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(b, b_fd, rtol=1e-5, atol=1e-9)


# ------------------------------------------------------------ pipeline options (tuning)
STUDY_EXACT = SINDYcConfig.study(threshold=0.0, alpha=0.0)


def test_study_settings_match_pysindy_sindy(known_data) -> None:
    """The study's pipeline is pysindy's SINDy(PolynomialLibrary(2), STLSQ) on forward
    differences, coefficient for coefficient."""
    import pysindy as ps

    config = SINDYcConfig.study()
    model = SINDYcModel.fit(known_data, config)
    reference = ps.SINDy(
        optimizer=ps.STLSQ(threshold=config.threshold, alpha=config.alpha),
        feature_library=ps.PolynomialLibrary(degree=2),
    )
    reference.fit(
        [t.x[:-1] for t in known_data],
        t=1.0,
        x_dot=[np.diff(t.x, axis=0) for t in known_data],
        u=[t.u * config.u_scale for t in known_data],
    )
    np.testing.assert_array_equal(model.coefficients, reference.coefficients())
    np.testing.assert_array_equal(model.powers, reference.feature_library.powers_)


@pytest.mark.parametrize("library", ["full", "local"])
@pytest.mark.parametrize(("center", "x_scale"), [(True, 1.0), (False, 0.01), (True, 0.01)])
def test_centred_and_scaled_fits_expand_back_to_the_true_model(
    known_data, library, center, x_scale
) -> None:
    config = dataclasses.replace(STUDY_EXACT, center=center, x_scale=x_scale, library=library)
    model = SINDYcModel.fit(known_data, config, Topology.chain(STATIONS, METERS))
    truth = true_model()
    est = {tuple(p): model.coefficients[:, j] for j, p in enumerate(model.powers)}
    for j, key in enumerate(map(tuple, truth.powers)):
        np.testing.assert_allclose(est[key], truth.coefficients[:, j], rtol=1e-6, atol=1e-8)
    x, u = known_data[0].x[:-1], known_data[0].u
    np.testing.assert_allclose(model.predict_many(x, u), known_data[0].x[1:], atol=1e-8)


@pytest.mark.parametrize("library", ["full", "local"])
def test_without_input_products(corridor_data, library) -> None:
    train, _ = corridor_data
    config = SINDYcConfig.study(input_products=False, library=library)
    model = SINDYcModel.fit(train, config, corridor_topology(6))
    n = model.n_stations
    u_degree = model.powers[:, n:].sum(axis=1)
    assert u_degree.max() == 1
    assert np.any(model.powers[:, :n].sum(axis=1) == 2)  # x x terms kept
    assert np.any((u_degree == 1) & (model.powers[:, :n].sum(axis=1) == 1))  # x u terms kept
    full = SINDYcModel.fit(train, SINDYcConfig.study(library=library), corridor_topology(6))
    assert model.fit_info["n_candidate_terms"] < full.fit_info["n_candidate_terms"]


def test_ensemble_is_reproducible_and_leaves_numpy_state(corridor_data) -> None:
    train, _ = corridor_data
    config = SINDYcConfig.study(ensemble=5, normalize_columns=True, unbias=False)
    np.random.seed(7)  # noqa: NPY002 - the global generator pysindy's bagging uses
    before = np.random.random()  # noqa: NPY002
    np.random.seed(7)  # noqa: NPY002
    first = SINDYcModel.fit(train, config)
    assert np.random.random() == before  # noqa: NPY002
    again = SINDYcModel.fit(train, config)
    np.testing.assert_array_equal(first.coefficients, again.coefficients)
    other = SINDYcModel.fit(train, dataclasses.replace(config, ensemble_seed=1))
    assert not np.array_equal(first.coefficients, other.coefficients)
    single = SINDYcModel.fit(train, dataclasses.replace(config, ensemble=0))
    assert not np.array_equal(first.coefficients, single.coefficients)


def test_smoothed_differentiation(known_data) -> None:
    from scipy.signal import savgol_filter

    x = known_data[0].x
    smooth = savgol_filter(x, 5, 2, axis=0)
    np.testing.assert_allclose(differentiate(x, "smoothed")[:-1], np.diff(smooth, axis=0))
    np.testing.assert_allclose(differentiate(x[:4], "smoothed"), differentiate(x[:4]))
    # On noisy data the fit regresses the smoothed derivative on the smoothed states: the same
    # model as forward differences on trajectories smoothed by hand, unlike forward on raw ones.
    noisy = known_dataset(range(6), noise_pct=0.5)
    model = SINDYcModel.fit(noisy, SINDYcConfig(differentiation="smoothed"))
    by_hand = Dataset(
        tuple(dataclasses.replace(t, x=savgol_filter(t.x, 5, 2, axis=0)) for t in noisy)
    )
    forward = SINDYcModel.fit(by_hand, SINDYcConfig(differentiation="forward"))
    raw = SINDYcModel.fit(noisy, SINDYcConfig(differentiation="forward"))
    probe_x, probe_u = np.array([20.0, 15.0, 10.0]), np.array([900.0, 700.0])
    np.testing.assert_allclose(model.predict(probe_x, probe_u), forward.predict(probe_x, probe_u))
    assert not np.allclose(model.predict(probe_x, probe_u), raw.predict(probe_x, probe_u))
    with pytest.raises(ConfigError, match="smoothing_window must be odd"):
        SINDYcConfig(smoothing_window=4)


def test_config_round_trip_and_older_files() -> None:
    config = SINDYcConfig(center=True, ensemble=3)
    assert SINDYcConfig.from_dict(config.to_dict()) == config
    # a file written before the pipeline options existed: the missing ones are the study's
    old = {
        k: v
        for k, v in SINDYcConfig.study().to_dict().items()
        if k
        in (
            "degree",
            "threshold",
            "alpha",
            "u_scale",
            "differentiation",
            "library",
            "neighbourhood",
            "max_iter",
            "normalize_columns",
            "unbias",
        )
    }
    assert SINDYcConfig.from_dict(old) == SINDYcConfig.study()
    with pytest.raises(ConfigError, match="unknown key"):
        SINDYcConfig.from_dict({"lambda": 1.0})
