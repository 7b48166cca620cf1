"""Scenario files: parsing and the errors a bad file gets, before any simulation starts."""

from __future__ import annotations

from pathlib import Path

import pytest

from rampnet.common.errors import ScenarioError
from rampnet.networks import load_scenario

GOOD = """
name = "t"
[sumo]
net = "n.net.xml"
routes = ["r.rou.xml"]
additional = ["d.add.xml"]
[control]
interval_s = 120
burn_in_s = 240
duration_s = 1200
[[stations]]
id = "S1"
loops = ["d0", "d1"]
[[stations]]
id = "S2"
loops = ["d2"]
[[meters]]
id = "M1"
tls = "T1"
lanes = ["ramp_0"]
queue_edges = ["ramp"]
station = "S1"
queue_limit_veh = 30
"""


def _write(tmp_path: Path, text: str) -> Path:
    for name in ("n.net.xml", "r.rou.xml", "d.add.xml"):
        (tmp_path / name).write_text("<x/>")
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


def test_good_file_parses(tmp_path: Path) -> None:
    scn = load_scenario(_write(tmp_path, GOOD))
    assert scn.station_ids == ("S1", "S2") and scn.meter_ids == ("M1",)
    assert scn.control.steps == 10 and scn.control.burn_in_steps == 2
    assert scn.sumo.net == (tmp_path / "n.net.xml").resolve()
    assert scn.meters[0].queue_limit_veh == 30.0
    assert scn.with_control(duration_s=600).control.steps == 5
    assert scn.wait_limits_s == (240.0,)  # a local ramp, the default limit


def test_wait_limits_by_class_and_meter(tmp_path: Path) -> None:
    text = GOOD.replace("[control]", "[control]\nmax_wait_s = 300\nmax_wait_freeway_s = 90")
    text += (
        '\n[[meters]]\nid = "M2"\ntls = "T2"\nlanes = ["r2_0"]\nqueue_edges = ["r2"]\n'
        'station = "S2"\nramp_class = "freeway"\n'
        '\n[[meters]]\nid = "M3"\ntls = "T3"\nlanes = ["r3_0"]\nqueue_edges = ["r3"]\n'
        'station = "S2"\nramp_class = "freeway"\nmax_wait_s = 150\n'
    )
    assert load_scenario(_write(tmp_path, text)).wait_limits_s == (300.0, 90.0, 150.0)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("interval_s = 120", "interval_s = -1", "interval_s must be > 0"),
        ("duration_s = 1200", "duration_s = 1000", "not a whole number of control intervals"),
        ("interval_s = 120", 'interval_s = "fast"', "interval_s must be a finite number"),
        ("[control]", "[control]\nr_min_veh_h = 1900", "r_min_veh_h .* must be below"),
        ("[control]", "[control]\nr_max_veh_h = 2000", "r_max_veh_h = 2000"),
        ("[control]", "[control]\ncolour = 1", r"unknown key\(s\) \['colour'\]"),
        ('station = "S1"', 'station = "S9"', "meter 'M1': station 'S9' is not one of"),
        (
            'loops = ["d2"]',
            'loops = ["d1"]',
            "stations 'S1' and 'S2' overlap: both claim loop 'd1'",
        ),
        ('id = "S2"', 'id = "S1"', "station id 'S1' is defined twice"),
        ('net = "n.net.xml"', 'net = "missing.net.xml"', "missing.net.xml' does not exist"),
        ("queue_limit_veh = 30", "queue_limit_veh = -3", "queue_limit_veh must be > 0"),
        ('lanes = ["ramp_0"]', "lanes = []", "lanes must be a non-empty list"),
        ('tls = "T1"', "", r"missing key\(s\) \['tls'\]"),
        (
            "[control]",
            "[control]\nmax_wait_s = 1.5",
            r"\[control\]: max_wait_s = 1.5 s is shorter than one metering cycle at r_max "
            r"\(1800 veh/h: 2 s\)",
        ),
        ("[control]", "[control]\nmax_wait_freeway_s = -60", "max_wait_freeway_s must be > 0"),
        (
            "queue_limit_veh = 30",
            "queue_limit_veh = 30\nmax_wait_s = 1",
            "meter 'M1': max_wait_s = 1.0 s is shorter than one metering cycle",
        ),
        (
            "[control]",
            '[control]\nactivation = "occupancy"\nactivation_on = 12\nactivation_off = 18',
            "activation_off = 18 must be below activation_on = 12",
        ),
        (
            "queue_limit_veh = 30",
            'queue_limit_veh = 30\nramp_class = "arterial"',
            r"meter 'M1': ramp_class must be one of \['local', 'freeway'\], got 'arterial'",
        ),
    ],
)
def test_bad_entries_are_named(tmp_path: Path, old: str, new: str, message: str) -> None:
    assert old in GOOD
    with pytest.raises(ScenarioError, match=message):
        load_scenario(_write(tmp_path, GOOD.replace(old, new, 1)))


def test_overlapping_meters_are_rejected(tmp_path: Path) -> None:
    text = (
        GOOD
        + '\n[[meters]]\nid = "M2"\ntls = "T2"\nlanes = ["ramp_0"]\n'
        + 'queue_edges = ["r2"]\nstation = "S2"\n'
    )
    with pytest.raises(
        ScenarioError, match="meters 'M1' and 'M2' overlap: both claim lane 'ramp_0'"
    ):
        load_scenario(_write(tmp_path, text))


def test_invalid_toml_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(_write(tmp_path, GOOD + "\n[[[broken"))
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(tmp_path / "nope.toml")


#: GOOD with meters that run only when needed.
OCCUPANCY = '[control]\nactivation = "occupancy"\nactivation_on = 12\nactivation_off = 8'


def _zoned(stations: str, control: str = OCCUPANCY) -> str:
    """GOOD with ``[control]`` replaced and M1's ``activation_stations = <stations>``."""
    text = GOOD.replace("[control]", control, 1)
    return text.replace('station = "S1"\n', f'station = "S1"\nactivation_stations = {stations}\n')


def test_activation_stations_make_a_meters_zone(tmp_path: Path) -> None:
    scn = load_scenario(_write(tmp_path, _zoned('["S2"]')))
    assert scn.meters[0].activation_stations == ("S2",)
    assert scn.activation_zones == ((0, 1),)  # its own station first
    # its own station may be listed: it is in the zone anyway, once
    assert load_scenario(_write(tmp_path, _zoned('["S2", "S1"]'))).activation_zones == ((0, 1),)
    assert load_scenario(_write(tmp_path, _zoned('["S1"]'))).activation_zones == ((0,),)
    assert load_scenario(_write(tmp_path, _zoned("[]"))).activation_zones == ((0,),)
    plain = load_scenario(_write(tmp_path, GOOD))
    assert plain.meters[0].activation_stations == () and plain.activation_zones == ((0,),)


@pytest.mark.parametrize(
    ("stations", "control", "message"),
    [
        (
            '["S9"]',
            OCCUPANCY,
            r"meter 'M1': activation_stations lists 'S9', which is not one of the scenario's "
            r"stations \['S1', 'S2'\]",
        ),
        ('["S2", "S2"]', OCCUPANCY, r"meter 'M1': activation_stations lists 'S2' twice"),
        (
            '["S2"]',
            "[control]",
            r"meter 'M1': activation_stations = \['S2'\] would do nothing with \[control\] "
            r'activation = "always"',
        ),
        (
            '"S2"',
            OCCUPANCY,
            "meter 'M1': activation_stations must be a list of station ids, got 'S2'",
        ),
        ('["S2", 3]', OCCUPANCY, "meter 'M1': activation_stations has an invalid station id 3"),
        ('[""]', OCCUPANCY, "meter 'M1': activation_stations has an invalid station id ''"),
    ],
)
def test_bad_activation_stations_are_named(
    tmp_path: Path, stations: str, control: str, message: str
) -> None:
    with pytest.raises(ScenarioError, match=message):
        load_scenario(_write(tmp_path, _zoned(stations, control)))


def test_switching_a_zoned_scenario_to_always_is_refused(tmp_path: Path) -> None:
    scn = load_scenario(_write(tmp_path, _zoned('["S2"]')))
    with pytest.raises(ScenarioError, match="would do nothing"):
        scn.with_control(activation="always", activation_on=None, activation_off=None)
    flow = scn.with_control(activation="flow", activation_on=4000.0, activation_off=3000.0)
    assert flow.activation_zones == ((0, 1),)
