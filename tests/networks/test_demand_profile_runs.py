"""Demand profiles built and run: SUMO inserts what a profile promises; ``glendale:day`` builds.

These start netconvert and SUMO; none runs the whole day (BENCHMARKS.md has one measured run).
"""

from __future__ import annotations

import math
import os
import subprocess
import tomllib
import xml.etree.ElementTree as ET
from collections import Counter
from pathlib import Path

import pytest

from rampnet import networks
from rampnet.networks import build, glendale, glendale_day, single
from rampnet.networks.check import check_network
from rampnet.networks.demand_profile import DemandProfile, apply_profile, ramp_origins

#: Two periods of 5 min (the run's 1 min burn-in inside the first): the mainline at 1.0 then
#: 0.5, the ramp at 0.5 then 1.25 (single: 3900 and 1400 veh/h, so 4600 then 3700 veh/h in
#: all, both below the 5050 veh/h the bottleneck carries: every vehicle enters when it is due).
SHORT = DemandProfile.from_rows(((300, 1.0, 0.5), (300, 0.5, 1.25)))


def _sumo(args: list[str], cwd: Path) -> None:
    import sumo

    env = dict(os.environ, SUMO_HOME=sumo.SUMO_HOME)
    binary = os.path.join(sumo.SUMO_HOME, "bin", "sumo")
    proc = subprocess.run(
        [binary, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=600, check=False
    )
    assert proc.returncode == 0, proc.stderr


def test_a_two_period_profile_inserts_what_it_promises(tmp_path):
    design = apply_profile(single.design(), SHORT, burn_in_s=60)
    assert design.control.burn_in_s + design.control.duration_s == 600
    build.materialize(design, tmp_path)
    _sumo(
        [
            "-n", "single.net.xml", "-r", "single.rou.xml", "-a", "single.det.add.xml",
            "--begin", "0", "--end", "600", "--seed", "7", "--no-step-log", "true",
            "--summary-output", "summary.xml",
            "--tripinfo-output", "tripinfo.xml", "--tripinfo-output.write-unfinished", "true",
        ],
        tmp_path,
    )  # fmt: skip
    flows = {f.id: f for f in design.flows}
    assert sorted(flows) == ["main_p0", "main_p1", "ramp_p0", "ramp_p1"]
    inserted: Counter[str] = Counter()
    delays = []
    for trip in ET.parse(tmp_path / "tripinfo.xml").getroot().iter("tripinfo"):
        flow = flows[trip.get("id").rsplit(".", 1)[0]]
        due = float(trip.get("depart")) - float(trip.get("departDelay"))
        # Each vehicle is due inside its own flow's period (exact, not statistical).
        assert flow.begin_s <= due < flow.end_s, (trip.get("id"), due)
        inserted[flow.id] += 1
        delays.append(float(trip.get("departDelay")))
    steps = list(ET.parse(tmp_path / "summary.xml").getroot().iter("step"))
    last = steps[-1]
    loaded, waiting = int(last.get("loaded")), int(last.get("waiting"))
    assert loaded == sum(inserted.values()) + waiting
    # Below capacity nothing piles up at the entries: a vehicle waits at most seconds for a gap
    # (a burst of Poisson arrivals on the single-lane ramp; seed 7: at most 9 s and 8 waiting).
    assert max(delays) <= 30.0 and waiting <= 20
    # Poisson arrivals: the count of each flow is Poisson with mean rate x length, so it lies
    # within 4 standard deviations of the mean but for a chance of about 6e-5 (the run is
    # deterministic per seed: this is the margin, not a flake rate). The four means (325,
    # 58.3, 162.5, 145.8 vehicles) are further apart than that where a factor changed.
    for flow_id, flow in flows.items():
        mean = flow.veh_per_h * (flow.end_s - flow.begin_s) / 3600.0
        # (those still waiting at the end are due but not inserted: at most ``waiting`` more)
        assert abs(inserted[flow_id] - mean) <= 4.0 * math.sqrt(mean) + waiting, (flow_id, mean)
    assert inserted["ramp_p1"] > inserted["ramp_p0"] + 40  # the ramp factor rose 0.5 -> 1.25
    assert inserted["main_p0"] > inserted["main_p1"] + 80  # the mainline's fell 1.0 -> 0.5
    total = sum(f.veh_per_h * (f.end_s - f.begin_s) / 3600.0 for f in flows.values())
    assert abs(loaded - total) <= 4.0 * math.sqrt(total)


def test_glendale_day_builds_with_flows_per_period(cache):
    path = networks.resolve("glendale:day")
    assert path.parent.name.startswith("glendale_day-")
    toml = tomllib.loads(path.read_text())
    assert toml["name"] == "glendale:day"
    control = toml["control"]
    assert control["burn_in_s"] == 1800 and control["duration_s"] >= 4 * 3600
    profile = glendale_day.DAY_PROFILE
    assert control["burn_in_s"] + control["duration_s"] == profile.total_s
    scenario = networks.load_scenario("glendale:day")
    check_network(scenario)  # stations, meters and queue edges exist on the built network
    assert scenario.meter_ids == networks.load_scenario("glendale").meter_ids
    routes = ET.parse(path.parent / toml["sumo"]["routes"][0]).getroot()
    written = {f.get("id"): f for f in routes.iter("flow")}
    base = glendale.design()
    ramps = ramp_origins(base)
    assert len(written) == len(base.flows) * len(profile.periods)
    begins = [float(f.get("begin")) for f in routes.iter("flow")]
    assert begins == sorted(begins)  # SUMO reads routes in departure order
    for k, (period, (begin, end)) in enumerate(zip(profile.periods, profile.bounds_s, strict=True)):
        for flow in base.flows:
            el = written[f"{flow.id}_p{k}"]
            factor = period.ramps if flow.from_edge in ramps else period.mainline
            assert (float(el.get("begin")), float(el.get("end"))) == (begin, end)
            assert (el.get("from"), el.get("to")) == (flow.from_edge, flow.to_edge)
            rate = float(el.get("period")[len("exp(") : -1]) * 3600.0
            assert rate == pytest.approx(flow.veh_per_h * factor, abs=0.01)
