"""The bridge's measurements for the agents, built from a made-up interval (no SUMO, no bus)."""

from __future__ import annotations

import numpy as np

from rampnet.common.wire.protocol import Codec
from rampnet.sim.bridge import ramp_measurements
from tests.scenario_files import toy_measurement, toy_scenario

#: Meters that run only when needed.
OCCUPANCY = {"activation": "occupancy", "activation_on": 12.0, "activation_off": 8.0}


def test_each_meter_gets_its_own_station_and_its_zones_largest_readings(tmp_path) -> None:
    # occupancy 10, 30, 20, 15 %; flow 1500, 3000, 1800, 1700 veh/h (S1..S4)
    scenario = toy_scenario(tmp_path, {"M1": ["S2"], "M2": ["S4", "S1"]}, **OCCUPANCY)
    m1, m2, m3 = ramp_measurements(scenario, toy_measurement())
    assert (m1.meter, m1.occupancy_pct, m1.flow_veh_h) == ("M1", 10.0, 1500.0)
    assert (m1.activation_occupancy_pct, m1.activation_flow_veh_h) == (30.0, 3000.0)
    assert (m2.occupancy_pct, m2.activation_occupancy_pct) == (20.0, 20.0)  # S3 the largest
    assert (m2.flow_veh_h, m2.activation_flow_veh_h) == (1800.0, 1800.0)
    # no activation_stations: the zone is its own station
    assert (m3.activation_occupancy_pct, m3.activation_flow_veh_h) == (15.0, 1700.0)
    assert (m1.k, m1.t_s, m1.queue_veh, m1.rate_veh_h) == (4, 840.0, 6.0, 1800.0)
    assert [Codec().decode(Codec().encode(m)) for m in (m1, m2, m3)] == [m1, m2, m3]


def test_a_zone_station_without_a_usable_reading_is_left_out(tmp_path) -> None:
    scenario = toy_scenario(tmp_path, {"M1": ["S2"]}, **OCCUPANCY)
    interval = toy_measurement(occupancy_pct=np.array([10.0, np.nan, 20.0, 15.0]))
    m1 = ramp_measurements(scenario, interval)[0]
    assert (m1.occupancy_pct, m1.activation_occupancy_pct) == (10.0, 10.0)
    assert m1.activation_flow_veh_h == 3000.0


def test_without_activation_stations_the_zone_readings_are_the_stations(tmp_path) -> None:
    scenario = toy_scenario(tmp_path)
    for m in ramp_measurements(scenario, toy_measurement()):
        assert (m.activation_occupancy_pct, m.activation_flow_veh_h) == (
            m.occupancy_pct, m.flow_veh_h)  # fmt: skip
