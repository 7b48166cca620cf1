"""Polynomial feature sets given by their exponents: fast evaluation and analytic Jacobians.

A feature set over d variables z = (z_0, ..., z_{d-1}) is a powers matrix P of shape (F, d):
feature j is the monomial theta_j(z) = prod_k z_k ** P[j, k] (``P[j] == 0`` is the constant). It is
exactly what :attr:`pysindy.PolynomialLibrary.powers_` holds, so a fitted pysindy library can be
evaluated here with plain numpy, without calling pysindy at prediction time.

Internally each monomial is stored as a list of D factor indices (D = the largest degree), padded
with index d, which points at a constant 1 appended to z. Then

* theta(z) = prod over slots q of z_ext[factor[j, q]], and
* d theta_j / d z_k = sum over slots q with factor[j, q] == k of the product of the other slots,

so the Jacobian of a linear combination C @ theta(z) (C of shape (n, F)) costs O(n F D) with a
precomputed sparse slot-to-variable selection, never forming the (F, d) derivative matrix.

For degree <= 2 (the study's library) the Jacobian is affine in z, vec(J) = H [z, 1], and
:meth:`PolynomialTerms.linear_jacobian` precomputes the sparse H once for fixed coefficients:
each Jacobian is then one sparse matrix-vector product over about 2 nnz(C) entries.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from rampnet.common.errors import ModelError

__all__ = ["PolynomialTerms", "feature_name", "sort_powers"]


def feature_name(powers: Sequence[int], variables: Sequence[str]) -> str:
    """pysindy-style name of one monomial, e.g. ``"x0^2 u1"``; ``"1"`` for the constant."""
    parts = [
        name if p == 1 else f"{name}^{p}"
        for name, p in zip(variables, powers, strict=True)
        if p > 0
    ]
    return " ".join(parts) if parts else "1"


def sort_powers(powers: np.ndarray) -> np.ndarray:
    """Order of rows of a powers matrix as pysindy's PolynomialLibrary orders them.

    By total degree, then lexicographically by decreasing exponent of the first variable, the
    second, ... (``1, a, b, a^2, a b, b^2``).

    Returns
    -------
    ndarray of int, shape (F,)
        Row permutation.
    """
    powers = np.asarray(powers)
    if powers.shape[0] == 0:
        return np.zeros(0, dtype=np.intp)
    keys = [-powers[:, k] for k in range(powers.shape[1] - 1, -1, -1)]
    keys.append(powers.sum(axis=1))
    return np.lexsort(keys)


@dataclass(frozen=True, eq=False)
class PolynomialTerms:
    """Monomials over d variables, given by exponents.

    Parameters
    ----------
    powers : array-like of int, shape (F, d)
        Non-negative exponents; no repeated rows.

    Raises
    ------
    ModelError
        If ``powers`` is not a 2-D array of non-negative integers or repeats a monomial.
    """

    powers: np.ndarray
    _factors: np.ndarray = field(init=False, repr=False)
    _selector: sp.csr_matrix = field(init=False, repr=False)

    def __post_init__(self) -> None:
        raw = np.asarray(self.powers)
        if raw.ndim != 2:
            raise ModelError(
                f"powers must be a 2-D array (features, variables), got shape {raw.shape}"
            )
        if raw.size and (not np.all(np.isfinite(raw)) or np.any(raw != np.round(raw))):
            raise ModelError("powers must be integers")
        powers = raw.astype(np.int64)
        if np.any(powers < 0):
            raise ModelError("powers must be >= 0")
        if len({row.tobytes() for row in powers}) != powers.shape[0]:
            raise ModelError("powers lists a monomial twice")
        powers.setflags(write=False)
        object.__setattr__(self, "powers", powers)
        n_features, d = powers.shape
        degree = max(1, int(powers.sum(axis=1).max())) if n_features else 1
        factors = np.full((n_features, degree), d, dtype=np.intp)
        for j, row in enumerate(powers):
            idx = np.repeat(np.arange(d), row)
            factors[j, : idx.size] = idx
        factors.setflags(write=False)
        object.__setattr__(self, "_factors", factors)
        # Selection S of shape (d, F * D): S[k, q * F + j] = 1 where slot q of feature j is z_k.
        cols = np.arange(n_features * degree)
        rows = factors.T.ravel()  # slot-major: q * F + j
        keep = rows < d
        selector = sp.csr_matrix(
            (np.ones(int(keep.sum())), (rows[keep], cols[keep])), shape=(d, n_features * degree)
        )
        object.__setattr__(self, "_selector", selector)

    @property
    def n_features(self) -> int:
        """Number of monomials F."""
        return self.powers.shape[0]

    @property
    def n_variables(self) -> int:
        """Number of variables d."""
        return self.powers.shape[1]

    @property
    def degree(self) -> int:
        """Largest total degree."""
        return int(self.powers.sum(axis=1).max()) if self.n_features else 0

    def names(self, variables: Sequence[str]) -> tuple[str, ...]:
        """Feature names for the given variable names (length d)."""
        if len(variables) != self.n_variables:
            raise ModelError(f"need {self.n_variables} variable names, got {len(variables)}")
        return tuple(feature_name(row, variables) for row in self.powers)

    def subset(self, mask: np.ndarray) -> PolynomialTerms:
        """The monomials selected by a boolean mask or index array over features."""
        return PolynomialTerms(self.powers[np.asarray(mask)])

    def evaluate(self, z: np.ndarray) -> np.ndarray:
        """Feature values.

        Parameters
        ----------
        z : ndarray, shape (d,) or (K, d)

        Returns
        -------
        ndarray, shape (F,) or (K, F)
        """
        z = np.asarray(z, dtype=np.float64)
        one = np.ones(z.shape[:-1] + (1,))
        z_ext = np.concatenate([z, one], axis=-1)
        return z_ext[..., self._factors].prod(axis=-1)

    def linear_jacobian(self, coefficients: np.ndarray) -> sp.csr_matrix:
        """Sparse H with vec(J(z)) = H @ [z, 1] for J = d (coefficients @ theta) / d z.

        Only for degree <= 2, where every partial derivative is affine in z.

        Parameters
        ----------
        coefficients : ndarray, shape (n, F)

        Returns
        -------
        scipy.sparse.csr_matrix, shape (n * d, d + 1)
            Row ``i * d + k`` holds the affine form of dJ[i, k].
        """
        if self.degree > 2:
            raise ModelError("linear_jacobian needs a library of degree <= 2")
        coefficients = np.asarray(coefficients, dtype=np.float64)
        n, d = coefficients.shape[0], self.n_variables
        stations, features = np.nonzero(coefficients)
        values = coefficients[stations, features]
        factors = self._factors
        if factors.shape[1] == 1:  # degree-1 library: pad with the constant slot
            factors = np.hstack([factors, np.full((factors.shape[0], 1), d, dtype=np.intp)])
        rows, cols, vals = [], [], []
        for q in (0, 1):
            k = factors[features, q]
            other = factors[features, 1 - q]
            keep = k < d
            rows.append(stations[keep] * d + k[keep])
            cols.append(other[keep])
            vals.append(values[keep])
        h = sp.coo_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(n * d, d + 1),
        ).tocsr()
        h.sum_duplicates()
        return h

    def jacobian(self, coefficients: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Jacobian of ``coefficients @ theta(z)`` with respect to z.

        Parameters
        ----------
        coefficients : ndarray, shape (n, F)
        z : ndarray, shape (d,)

        Returns
        -------
        ndarray, shape (n, d)
        """
        z_ext = np.append(np.asarray(z, dtype=np.float64), 1.0)
        slots = z_ext[self._factors]  # (F, D)
        degree = slots.shape[1]
        if degree == 1:
            others = np.ones_like(slots)
        else:
            # product of the other slots, without division (z may contain zeros)
            left = np.ones_like(slots)
            right = np.ones_like(slots)
            for q in range(1, degree):
                left[:, q] = left[:, q - 1] * slots[:, q - 1]
                right[:, degree - 1 - q] = right[:, degree - q] * slots[:, degree - q]
            others = left * right
        weighted = coefficients[:, None, :] * others.T[None, :, :]  # (n, D, F)
        flat = weighted.reshape(coefficients.shape[0], -1)  # slot-major, like the selector
        return np.asarray(self._selector @ flat.T).T
