"""Meters that run only when needed: the settings' checks and the hysteresis."""

from __future__ import annotations

import math

import pytest

from rampnet.common.activation import ActivationSettings, MeterActivation
from rampnet.common.errors import ConfigError, ScenarioError


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"mode": "sometimes"}, r"activation must be one of \['always', 'occupancy', 'flow'\]"),
        ({"mode": "occupancy", "on": 20.0}, "needs activation_off"),
        ({"mode": "flow", "on": -1.0, "off": 0.0}, "needs activation_on, a finite number >= 0"),
        ({"mode": "occupancy", "on": math.nan, "off": 5.0}, "activation_on"),
        ({"mode": "occupancy", "on": 10.0, "off": 12.0}, "activation_off = 12.0 must be below"),
        ({"mode": "occupancy", "on": 10.0, "off": 10.0}, "must be below activation_on = 10.0"),
        ({"mode": "occupancy", "on": 120.0, "off": 10.0}, "above 100 %"),
        ({"mode": "always", "on": 10.0}, "takes no thresholds"),
    ],
)
def test_bad_settings_are_named(kwargs: dict, message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        ActivationSettings(**kwargs)


def test_hysteresis_switches_on_at_on_and_off_below_off() -> None:
    meter = MeterActivation(ActivationSettings("occupancy", on=18.0, off=12.0))
    readings = [10.0, 17.9, 18.0, 15.0, 12.0, 11.9, 16.0, math.nan, 30.0, -1.0, 5.0]
    states = [meter.update(occ, 0.0) for occ in readings]
    assert states == [False, False, True, True, True, False, False, False, True, True, False]
    meter.reset(active=True)
    assert meter.active and MeterActivation(ActivationSettings()).update(math.nan, 0.0)


def test_flow_mode_reads_the_flow() -> None:
    meter = MeterActivation(ActivationSettings("flow", on=4000.0, off=3000.0))
    assert [meter.update(99.0, f) for f in (3500.0, 4000.0, 3100.0, 2999.0)] == [
        False, True, True, False,
    ]  # fmt: skip
    with pytest.raises(ConfigError, match="needs ActivationSettings"):
        MeterActivation("occupancy")  # type: ignore[arg-type]
