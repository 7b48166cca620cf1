"""The distributed path with a law burn-in: the agents meter from the burn-in's second interval,
as in-process, and the bridge's SUMO outputs go to ``OUT/bridge/sumo/``."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from networks import load_scenario
from rampnet.controllers import ControllerSpec
from rampnet.launch import launch
from rampnet.launch_config import LaunchConfig
from rampnet.runner import run_episode
from sim.runfiles import STATION_E1_FILE
from tests.scenario_files import scenario_copy

pytestmark = pytest.mark.timeout(300)


def _law(data: dict) -> None:
    data["control"].update(burn_in="law", burn_in_s=480, duration_s=480)


def test_law_burn_in_runs_the_agents_and_matches_in_process(tmp_path) -> None:
    scenario = load_scenario(scenario_copy(tmp_path, "corridor:2", _law))
    spec = ControllerSpec.parse("alinea")
    in_process = run_episode(scenario, spec, seed=3)
    out = launch(scenario, LaunchConfig(spec, seed=3, deadline_s=30.0), tmp_path / "run",
                 progress=False)  # fmt: skip
    ks = [m.k for m in out.result.measurements]
    assert ks == [m.k for m in in_process.measurements] == list(range(-4, 4))
    rates = np.array([m.rate_veh_h for m in out.result.measurements])
    np.testing.assert_array_equal(rates, [m.rate_veh_h for m in in_process.measurements])
    assert not np.all(rates[1:4] == scenario.control.r_max_veh_h)  # ALINEA metered the burn-in
    sources = out.distributed["sources"]
    assert sources["local"] == 7 * 2 and sum(sources.values()) == 7 * 2, sources
    e1 = ET.parse(tmp_path / "run" / "bridge" / "sumo" / STATION_E1_FILE).getroot()
    assert len(e1.findall("interval")) == 2 * 3 * 8  # two stations of three loops, 8 intervals
