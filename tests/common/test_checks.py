"""The number checks every config uses: finite reals, > 0, >= 0, integers, never a bool."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rampnet.common.checks import config_integer, config_nonnegative, config_positive, config_real
from rampnet.common.errors import ConfigError, DatasetError


def test_numbers_pass_as_floats_numpy_scalars_included() -> None:
    assert config_real("A", "x", -3) == -3.0 and isinstance(config_real("A", "x", -3), float)
    assert config_positive("A", "x", np.float32(0.5)) == 0.5
    assert config_nonnegative("A", "x", 0) == 0.0
    assert config_integer("A", "n", np.int64(4), low=1) == 4
    assert type(config_integer("A", "n", np.int64(4))) is int


@pytest.mark.parametrize(
    ("check", "value", "message"),
    [
        (config_real, True, "A.x must be a real number, got True"),
        (config_real, "1", "A.x must be a real number, got '1'"),
        (config_real, math.nan, "A.x must be finite, got nan"),
        (config_positive, -math.inf, "A.x must be finite, got -inf"),
        (config_positive, 0.0, "A.x must be > 0, got 0.0"),
        (config_nonnegative, -1e-12, "A.x must be >= 0, got -1e-12"),
        (config_integer, 2.0, "A.x must be an integer, got 2.0"),
        (config_integer, False, "A.x must be an integer, got False"),
    ],
)
def test_bad_values_are_named(check, value, message) -> None:
    with pytest.raises(ConfigError) as info:
        check("A", "x", value)
    assert str(info.value) == message


def test_lower_bound_and_error_class() -> None:
    with pytest.raises(ConfigError, match=r"^A\.n must be an integer >= 3, got 2$"):
        config_integer("A", "n", 2, low=3)
    with pytest.raises(DatasetError, match=r"A\.x must be > 0"):
        config_positive("A", "x", -2, error=DatasetError)
