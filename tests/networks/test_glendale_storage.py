"""``glendale:storage``: glendale unchanged, the variant's ramp demands in range, SUMO runs it."""

from __future__ import annotations

import hashlib
import math
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from rampnet import networks
from rampnet.common.errors import ConfigError
from rampnet.networks import glendale, glendale_storage
from rampnet.networks.geometry import scenario_geometry

from .conftest import probe

#: SHA-256 of the study's ``glendale`` files as /work/main's builder wrote them before
#: ``glendale:storage`` existed (eclipse-sumo's netconvert makes the .net.xml, so it is not pinned).
GLENDALE_SHA256 = {
    "glendale.rou.xml": "3d5e769ab5c00bc2a25e759d9d095837bfa948dfc37249ef12eb9268cc65c34b",
    "scenario.toml": "b1df99c06dc9f858ace48887253b199d065f7f3a06b522376a4a82d2d3f32332",
}
#: Storage (veh) of every glendale ramp: 400 m storage edge + 50 m approach at 7.5 m per vehicle,
#: and its queue limit, 60 % of that.
STORAGE_VEH, QUEUE_LIMIT_VEH = 60.0, 36


def _flows(path: Path) -> dict[str, ET.Element]:
    toml = tomllib.loads(path.read_text())
    routes = ET.parse(path.parent / toml["sumo"]["routes"][0]).getroot()
    return {f.get("id"): f for f in routes.iter("flow")}


def _veh_h(flow: ET.Element) -> float:
    return float(flow.get("period")[len("exp(") : -1]) * 3600.0


def test_study_glendale_is_byte_for_byte_unchanged(cache):
    path = networks.resolve("glendale")
    for name, digest in GLENDALE_SHA256.items():
        assert hashlib.sha256((path.parent / name).read_bytes()).hexdigest() == digest, name
    ramps = glendale_storage.ramp_demand_veh_h(glendale.design())
    assert len(ramps) == 8 and set(ramps.values()) == {2000.0}


def test_storage_variant_builds_with_the_configured_ramp_flows(cache):
    path = networks.resolve("glendale:storage")
    assert path.parent.name.startswith("glendale_storage-")
    base_path = networks.resolve("glendale")
    assert path.parent != base_path.parent
    toml = tomllib.loads(path.read_text())
    base = tomllib.loads(base_path.read_text())
    assert toml["name"] == "glendale:storage" and toml["description"] != base["description"]
    assert toml["control"] == base["control"]  # the study's start, burn-in and window
    assert toml["control"]["burn_in"] == "alinea"
    assert toml["stations"] == base["stations"] and toml["meters"] == base["meters"]
    written, study = _flows(path), _flows(base_path)
    assert written.keys() == study.keys()
    demand = {ramp: 0.0 for ramp in glendale_storage.RAMP_VEH_H}
    for fid, flow in written.items():
        origin = flow.get("from")
        if origin.startswith("ramp_"):
            ramp = origin.removesuffix("_in")
            demand[ramp] += _veh_h(flow)
            # its share of the ramp's demand (half stays, half takes the connector) as glendale's
            share = _veh_h(study[fid]) / glendale.RAMP_VEH_H
            assert _veh_h(flow) == pytest.approx(
                glendale_storage.RAMP_VEH_H[ramp] * share, abs=0.01
            )
            rest = {k: v for k, v in flow.attrib.items() if k != "period"}
            assert rest == {k: v for k, v in study[fid].attrib.items() if k != "period"}
        else:  # mainline flows as in glendale, attribute for attribute
            assert flow.attrib == study[fid].attrib
    for ramp, veh_h in glendale_storage.RAMP_VEH_H.items():
        assert demand[ramp] == pytest.approx(veh_h, abs=0.01), ramp
    control = toml["control"]
    assert all(control["r_min_veh_h"] <= v < control["r_max_veh_h"] for v in demand.values())
    metered = {m["tls"].removeprefix("meter_") for m in toml["meters"]}
    for ramp, veh_h in demand.items():  # r_max clears a full queue in one wait limit (240 s)
        if ramp.removeprefix("ramp_") in metered:
            assert QUEUE_LIMIT_VEH * 3600.0 / (control["r_max_veh_h"] - veh_h) <= 240.0, ramp


def test_every_meter_has_a_physical_storage_and_its_queue_limit(cache):
    scenario = networks.load_scenario("glendale:storage")
    assert len(scenario.meters) == 6
    assert [m.queue_limit_veh for m in scenario.meters] == [QUEUE_LIMIT_VEH] * 6
    storage = scenario_geometry(scenario).storage_veh
    assert storage == pytest.approx([STORAGE_VEH] * 6)
    assert all(m.queue_limit_veh <= s for m, s in zip(scenario.meters, storage, strict=True))


@pytest.mark.parametrize(
    ("change", "named"),
    [
        ({"ramp_2S_1": 1800.0}, "1800.0"),  # r_max: no margin to clear the queue
        ({"ramp_2S_1": 150.0}, "150.0"),
        ({"ramp_2S_1": math.nan}, "nan"),
        ({"ramp_2S_1": "fast"}, "'fast'"),
        ({"ramp_9X_1": 900.0}, "ramp_9X_1"),
    ],
)
def test_bad_ramp_demands_raise_config_error_naming_the_value(change, named):
    with pytest.raises(ConfigError, match="ramp_veh_h") as info:
        glendale_storage.design({**glendale_storage.RAMP_VEH_H, **change})
    assert named in str(info.value)
    missing = dict(glendale_storage.RAMP_VEH_H)
    del missing["ramp_5N_2"]
    with pytest.raises(ConfigError, match="every on-ramp"):
        glendale_storage.design(missing)


def test_sumo_loads_and_inserts_the_variant(cache):
    """netconvert built it; 300 s of raw libsumo with the meters dark insert its demand."""
    path = networks.resolve("glendale:storage")
    out = probe(path, "--mode", "dark", "--end", "300", timeout=300.0)
    entering = sum(_veh_h(f) for f in _flows(path).values()) * 300.0 / 3600.0
    # Poisson: within 4 standard deviations; the network starts empty, nothing queues yet
    assert abs(out["departed"] - entering) <= 4.0 * math.sqrt(entering)


@pytest.mark.slow
def test_storage_binds_under_alinea(cache):
    """ALINEA alone lets a ramp's queue pass its storage: 50 simulated minutes (~2.5 min wall).

    The study's 30 min burn-in (ALINEA from its second interval) and 20 min of the analysis
    window, seed 401: CA-134E OR #3's queue passes its limit from the window's ninth interval.
    """
    from rampnet.control import ControllerSpec, run_episode
    from rampnet.sim.metrics import run_metrics

    scenario = networks.load_scenario("glendale:storage").with_control(duration_s=1200)
    result = run_episode(scenario, ControllerSpec.parse("alinea"), seed=401)
    metrics = run_metrics(
        result.measurements, scenario.station_ids, scenario.meter_ids, 15.0, scenario.wait_limits_s
    )
    limits = {m.id: m.queue_limit_veh for m in scenario.meters}
    over = {
        meter: peak
        for meter, peak in zip(scenario.meter_ids, metrics.max_queue_incl_backlog_veh, strict=True)
        if peak >= limits[meter]
    }
    assert "CA-134E OR #3" in over, metrics.max_queue_incl_backlog_veh
    # where ALINEA stays at r_max the ramp holds only the vehicles driving through it
    assert min(metrics.max_queue_incl_backlog_veh) < QUEUE_LIMIT_VEH
