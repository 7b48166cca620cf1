"""Checks of configuration numbers, in one place: finite reals, > 0, >= 0, integers, never a bool.

Each check returns the value as a float (an int for :func:`config_integer`) or raises ``error``
(default :class:`~rampnet.common.errors.ConfigError`; e.g.
:class:`~rampnet.common.errors.DatasetError` for a trajectory's fields) naming ``owner.name`` and
the value. NumPy scalars count as the numbers they are.
"""

from __future__ import annotations

import math
from numbers import Integral, Real

from rampnet.common.errors import ConfigError, RampnetError

__all__ = ["config_integer", "config_nonnegative", "config_positive", "config_real"]


def config_real(
    owner: str, name: str, value: object, *, error: type[RampnetError] = ConfigError
) -> float:
    """Return ``value`` as a finite float or raise ``error`` naming ``owner.name``."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise error(f"{owner}.{name} must be a real number, got {value!r}")
    result = float(value)
    if not math.isfinite(result):
        raise error(f"{owner}.{name} must be finite, got {result!r}")
    return result


def config_positive(
    owner: str, name: str, value: object, *, error: type[RampnetError] = ConfigError
) -> float:
    """Return ``value`` as a finite float > 0 or raise ``error``."""
    result = config_real(owner, name, value, error=error)
    if result <= 0.0:
        raise error(f"{owner}.{name} must be > 0, got {result!r}")
    return result


def config_nonnegative(
    owner: str, name: str, value: object, *, error: type[RampnetError] = ConfigError
) -> float:
    """Return ``value`` as a finite float >= 0 or raise ``error``."""
    result = config_real(owner, name, value, error=error)
    if result < 0.0:
        raise error(f"{owner}.{name} must be >= 0, got {result!r}")
    return result


def config_integer(
    owner: str,
    name: str,
    value: object,
    *,
    low: int | None = None,
    error: type[RampnetError] = ConfigError,
) -> int:
    """Return ``value`` as an int (>= ``low`` if given) or raise ``error``."""
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise error(f"{owner}.{name} must be an integer, got {value!r}")
    result = int(value)
    if low is not None and result < low:
        raise error(f"{owner}.{name} must be an integer >= {low}, got {result!r}")
    return result
