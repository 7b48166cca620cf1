"""Admissible metering rates."""

from __future__ import annotations

import math

import pytest

from rampnet.common.errors import ConfigError
from rampnet.common.rates import RateBounds

BOUNDS = RateBounds()


class TestRateBounds:
    def test_defaults(self) -> None:
        assert (BOUNDS.r_min_veh_h, BOUNDS.r_max_veh_h) == (200.0, 1800.0)

    @pytest.mark.parametrize(
        ("lo", "hi"),
        [
            (0.0, 1800.0),
            (-10.0, 1800.0),
            (900.0, 900.0),
            (1000.0, 900.0),
            (float("nan"), 1800.0),
            (200.0, float("inf")),
            (200.0, "1800"),
            (True, 1800.0),
        ],
    )
    def test_invalid_rejected(self, lo: object, hi: object) -> None:
        with pytest.raises(ConfigError):
            RateBounds(lo, hi)  # type: ignore[arg-type]

    def test_config_error_is_value_error(self) -> None:
        with pytest.raises(ValueError, match="r_min_veh_h"):
            RateBounds(0.0, 1800.0)

    def test_clip_and_contains(self) -> None:
        b = RateBounds(300.0, 1500.0)
        assert b.clip(100.0) == 300.0
        assert b.clip(2000.0) == 1500.0
        assert b.clip(-math.inf) == 300.0
        assert b.clip(750.5) == 750.5
        assert b.contains(300.0) and b.contains(1500.0)
        assert not b.contains(299.9) and not b.contains(math.nan)

    def test_frozen(self) -> None:
        with pytest.raises(AttributeError):
            BOUNDS.r_min_veh_h = 100.0  # type: ignore[misc]
