"""``glendale:morning``: a free-flow hour rising into today's demand, meters dark until needed."""

from __future__ import annotations

import hashlib
import tomllib

import numpy as np
import pytest

from rampnet import networks
from rampnet.control.episode import run_episode
from rampnet.control.specs import ControllerSpec
from rampnet.networks import (
    glendale,
    glendale_day,
    glendale_morning,
    glendale_storage,
    tomlout,
)
from rampnet.networks.check import check_network

from .test_glendale_storage import GLENDALE_SHA256


def _next_station_by_position() -> dict[str, tuple[str, ...]]:
    """Each metered ramp's meter: the station of the next on-ramp downstream on its freeway,
    worked out here from glendale's ROADS (positions), or none for a freeway's last ramp."""
    out = {}
    for road in glendale.ROADS:
        for ramp in road.ramps:
            if ramp.metered:
                after = [r for r in road.ramps if r.pos_m > ramp.pos_m]
                nxt = min(after, key=lambda r: r.pos_m) if after else None
                out[f"{road.label} OR #{ramp.number}"] = (
                    () if nxt is None else (f"{road.label} #{nxt.number}",)
                )
    return out


def test_each_meter_is_switched_by_the_next_station_downstream_on_its_freeway(tmp_path):
    """Without netconvert: the design, its scenario file and that file parsed back."""
    expected = _next_station_by_position()
    assert expected["CA-2S OR #2"] == ("CA-2S #3",)  # the unmetered ramp's station sees the wave
    assert expected["CA-134E OR #3"] == expected["I-5N OR #2"] == ()  # last on their freeway
    design = glendale_morning.design()
    assert {m.id: m.activation_stations for m in design.meters} == expected
    for name in ("glendale.net.xml", "glendale.rou.xml", "glendale.det.add.xml"):
        (tmp_path / name).write_text("<x/>")  # placeholders: the scenario file is what is read
    path = tmp_path / "scenario.toml"
    path.write_text(tomlout.scenario_toml(design))
    written = tomllib.loads(path.read_text())["meters"]
    assert {m["id"]: tuple(m.get("activation_stations", ())) for m in written} == expected
    assert sum("activation_stations" in m for m in written) == 4  # none written where empty
    scenario = networks.load_scenario(str(path))
    assert {m.id: m.activation_stations for m in scenario.meters} == expected
    ids = scenario.station_ids
    for meter, zone in zip(scenario.meters, scenario.activation_zones, strict=True):
        assert [ids[i] for i in zone] == [meter.station, *expected[meter.id]]


def test_the_other_glendale_scenarios_declare_no_zones():
    designs = (glendale.design(), glendale.design(start="dark"), glendale_day.design(),
               glendale_storage.design())  # fmt: skip
    for design in designs:
        assert all(m.activation_stations == () for m in design.meters), design.name
        assert "activation_stations" not in tomlout.scenario_toml(design), design.name
    text = tomlout.scenario_toml(glendale.design())
    digest = hashlib.sha256(text.encode()).hexdigest()
    assert digest == GLENDALE_SHA256["scenario.toml"]  # the study's file, byte for byte


def test_morning_builds_with_its_profile_and_activation(cache):
    path = networks.resolve("glendale:morning")
    assert path.parent.name.startswith("glendale_morning-")
    control = tomllib.loads(path.read_text())["control"]
    profile = glendale_morning.MORNING_PROFILE
    assert control["burn_in_s"] == 1800 and control["duration_s"] == 2 * 3600
    assert control["burn_in_s"] + control["duration_s"] == profile.total_s
    assert (control["activation"], control["activation_on"], control["activation_off"]) == (
        "occupancy", 12.0, 8.0)  # fmt: skip
    base = tomllib.loads(networks.resolve("glendale").read_text())["control"]
    assert "activation" not in base  # the study's scenario file keeps its table
    scenario = networks.load_scenario("glendale:morning")
    check_network(scenario)
    assert scenario.meter_ids == networks.load_scenario("glendale").meter_ids
    settings = scenario.control.activation_settings
    assert settings.off < settings.on < scenario.control.target_occupancy_pct
    zones = {m.id: m.activation_stations for m in scenario.meters}
    assert zones == _next_station_by_position()


@pytest.fixture(scope="module")
def morning_alinea(tmp_path_factory):
    """ALINEA on the morning, seed 1 (one SUMO run shared by the slow tests below)."""
    cache = tmp_path_factory.mktemp("morning-cache")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("RAMPNET_CACHE", str(cache))
        scenario = networks.load_scenario("glendale:morning")
        return scenario, run_episode(scenario, ControllerSpec.parse("alinea"), seed=1)


def _switch_ons(scenario, result) -> list[tuple[str, int, float, float]]:
    """(meter, k, the zone's reading that switched it on, its own station's reading then (%))
    for every dark -> running change; the zone's reading is the largest over its stations."""
    metered = [m for m in result.measurements if m.k >= 0]
    by_k = {m.k: m for m in result.measurements}
    dark = np.array([m.dark for m in metered])
    out = []
    for j, (meter, zone) in enumerate(zip(scenario.meters, scenario.activation_zones, strict=True)):
        for row in range(1, len(metered)):
            if dark[row - 1, j] and not dark[row, j]:
                occupancy = by_k[metered[row].k - 1].occupancy_pct
                reading = max(occupancy[i] for i in zone)
                out.append((meter.id, metered[row].k, reading, occupancy[zone[0]]))
    return out


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_meters_are_dark_in_free_flow_and_switch_on_by_their_station(morning_alinea):
    """Every meter dark through the free-flow hour (the time series's ``dark`` and source), and
    switched on, when it is, by a reading of its zone (its station or the next one downstream)
    at or above ``activation_on``."""
    scenario, result = morning_alinea
    steps_per_hour = int(3600 / scenario.control.interval_s)
    metered = [m for m in result.measurements if m.k >= 0]
    dark = np.array([m.dark for m in metered])
    assert dark[:steps_per_hour].all(), "a meter ran in the free-flow hour"
    assert (np.array(result.sources)[:steps_per_hour] == "dark").all()
    ons = _switch_ons(scenario, result)
    assert len(ons) >= 1  # today's demand at the end calls for metering
    on = scenario.control.activation_settings.on
    assert all(reading >= on for _, _, reading, _ in ons), ons


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_every_meter_switches_on_before_its_station_passes_the_target(morning_alinea):
    """Was a strict xfail while each meter had its own station alone: CA-2S OR #2's station
    jumped from 10.9 % to 29.4 % in one interval (a queue arriving from downstream), so that meter
    switched on an interval late. The next station downstream sees the wave first."""
    scenario, result = morning_alinea
    target = scenario.control.target_occupancy_pct
    late = [on for on in _switch_ons(scenario, result) if on[3] >= target]
    assert not late, late
