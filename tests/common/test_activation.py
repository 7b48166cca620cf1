"""Meters that run only when needed: the settings' checks, the hysteresis and the zones."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rampnet.common.activation import (
    ActivationSettings,
    MeterActivation,
    ZoneReading,
    zone_reading,
)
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


def test_zone_reading_is_the_largest_usable_reading_of_the_zone() -> None:
    occupancy = [10.9, 29.4, math.nan, -1.0, 50.0]
    flow = [4000.0, 3500.0, 6000.0, math.inf, 1000.0]
    assert zone_reading(occupancy, flow, [0]) == ZoneReading(10.9, 4000.0)  # its own alone
    assert zone_reading(occupancy, flow, [0, 1]) == ZoneReading(29.4, 4000.0)
    # NaN, negative and infinite readings are left out of the maximum, each quantity apart
    assert zone_reading(occupancy, flow, [0, 2, 3]) == ZoneReading(10.9, 6000.0)
    assert zone_reading(np.array(occupancy), np.array(flow), (np.int64(4), 0)) == (50.0, 4000.0)
    nothing = zone_reading(occupancy, flow, [2, 3])
    assert math.isnan(nothing.occupancy_pct) and nothing.flow_veh_h == 6000.0
    for bad, message in [
        ((occupancy, flow, []), "at least its own station"),
        ((occupancy, flow[:2], [0]), "5 occupancy readings but 2 flow readings"),
        ((occupancy, flow, [5]), r"station index 5 is not one of the 5 stations' \(0..4\)"),
        ((occupancy, flow, [True]), "station index True"),
        ((occupancy, flow, [1.0]), "station index 1.0"),
    ]:
        with pytest.raises(ConfigError, match=message):
            zone_reading(*bad)  # type: ignore[arg-type]


def test_the_zone_switches_a_meter_whose_own_station_is_low() -> None:
    """The wave from downstream: its own station at 10.9 %, the next one at 29.4 %."""
    meter = MeterActivation(ActivationSettings("occupancy", on=12.0, off=8.0))
    assert not meter.update_zone([10.9, 11.0], [0.0, 0.0], [0])  # its own station alone
    assert meter.update_zone([10.9, 29.4], [0.0, 0.0], [0, 1])
    assert meter.update_zone([5.0, 8.0], [0.0, 0.0], [0, 1])  # the zone not yet below off
    assert not meter.update_zone([5.0, 7.9], [0.0, 0.0], [0, 1])


def test_a_zone_with_no_usable_reading_keeps_the_meter_as_it_was() -> None:
    for active in (False, True):
        meter = MeterActivation(ActivationSettings("occupancy", on=12.0, off=8.0), active)
        assert meter.update_zone([math.nan, -3.0, 99.0], [0.0, 0.0, 0.0], [0, 1]) is active
    meter = MeterActivation(ActivationSettings("flow", on=4000.0, off=3000.0), active=True)
    assert meter.update_zone([0.0, 0.0], [math.nan, 2000.0], [0]) is True  # NaN: kept
    assert meter.update_zone([0.0, 0.0], [math.nan, 2000.0], [0, 1]) is False  # 2000 < off


def test_with_its_own_station_alone_update_zone_is_update() -> None:
    readings = [10.0, 17.9, 18.0, 15.0, 12.0, 11.9, 16.0, math.nan, 30.0, -1.0, 5.0]
    one = MeterActivation(ActivationSettings("occupancy", on=18.0, off=12.0))
    zone = MeterActivation(ActivationSettings("occupancy", on=18.0, off=12.0))
    for occ in readings:
        assert zone.update_zone([99.0, occ], [0.0, 0.0], [1]) == one.update(occ, 0.0)
