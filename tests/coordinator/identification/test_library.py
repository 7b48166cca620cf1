"""Polynomial features from exponents: agree with pysindy, analytic Jacobians."""

from __future__ import annotations

import numpy as np
import pysindy as ps
import pytest

from rampnet.common.errors import ModelError
from rampnet.coordinator.identification.library import PolynomialTerms, sort_powers


@pytest.mark.parametrize("degree", [1, 2, 3])
def test_matches_pysindy_polynomial_library(degree: int, rng) -> None:
    z = rng.uniform(-2, 3, (20, 4))
    lib = ps.PolynomialLibrary(degree=degree).fit(z)
    terms = PolynomialTerms(lib.powers_)
    np.testing.assert_allclose(terms.evaluate(z), np.asarray(lib.transform(z)), rtol=1e-12)
    np.testing.assert_allclose(terms.evaluate(z[3]), np.asarray(lib.transform(z))[3], rtol=1e-12)
    names = ["a", "b", "c", "d"]
    assert list(terms.names(names)) == lib.get_feature_names(names)
    assert np.array_equal(sort_powers(lib.powers_), np.arange(lib.powers_.shape[0]))


@pytest.mark.parametrize("degree", [1, 2, 3])
def test_jacobian_matches_finite_differences(degree: int, rng) -> None:
    terms = PolynomialTerms(ps.PolynomialLibrary(degree=degree).fit(np.zeros((2, 5))).powers_)
    coef = rng.normal(size=(3, terms.n_features))
    for z in (rng.uniform(-1, 2, 5), np.array([0.0, 1.0, 0.0, -2.0, 0.5])):
        jac = terms.jacobian(coef, z)
        h = 1e-6
        fd = np.column_stack(
            [
                (coef @ terms.evaluate(z + h * e) - coef @ terms.evaluate(z - h * e)) / (2 * h)
                for e in np.eye(5)
            ]
        )
        np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-7)


def test_invalid_powers() -> None:
    with pytest.raises(ModelError, match="2-D"):
        PolynomialTerms(np.zeros(3))
    with pytest.raises(ModelError, match=">= 0"):
        PolynomialTerms(np.array([[0, -1]]))
    with pytest.raises(ModelError, match="twice"):
        PolynomialTerms(np.array([[1, 0], [1, 0]]))
    with pytest.raises(ModelError, match="integers"):
        PolynomialTerms(np.array([[0.5, 0.0]]))


@pytest.mark.parametrize("degree", [1, 2])
def test_linear_jacobian_operator(degree: int, rng) -> None:
    terms = PolynomialTerms(ps.PolynomialLibrary(degree=degree).fit(np.zeros((2, 4))).powers_)
    coef = rng.normal(size=(3, terms.n_features))
    coef[:, ::3] = 0.0
    h = terms.linear_jacobian(coef)
    assert h.shape == (12, 5)
    for z in (rng.uniform(-1, 2, 4), np.zeros(4)):
        np.testing.assert_allclose(
            (h @ np.append(z, 1.0)).reshape(3, 4), terms.jacobian(coef, z), rtol=1e-12, atol=1e-14
        )


def test_linear_jacobian_needs_degree_two() -> None:
    terms = PolynomialTerms(ps.PolynomialLibrary(degree=3).fit(np.zeros((2, 2))).powers_)
    with pytest.raises(ModelError, match="degree <= 2"):
        terms.linear_jacobian(np.ones((1, terms.n_features)))
