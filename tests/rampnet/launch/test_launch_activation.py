"""Meters that run only when needed, on the bus: the agents answer ``dark`` while their station
(or their zone of stations) does not call for metering and the bridge shows green, as
in-process."""

from __future__ import annotations

import numpy as np
import pytest

from rampnet.control.episode import run_episode
from rampnet.control.specs import ControllerSpec
from rampnet.launch.config import LaunchConfig
from rampnet.launch.run import launch
from rampnet.networks import load_scenario
from tests.scenario_files import scenario_copy

pytestmark = pytest.mark.timeout(300)


def _activation(data: dict) -> None:
    # corridor:2's first station passes 15.9 % at k = 1 and 18 % at k = 2, its second hovers
    # at 14-15.5 %: M1 switches on, M2 switches on and off again
    data["control"].update(burn_in_s=360, duration_s=960, activation="occupancy",
                           activation_on=15.0, activation_off=14.5)  # fmt: skip


def test_activation_on_the_bus_matches_in_process(tmp_path) -> None:
    scenario = load_scenario(scenario_copy(tmp_path, "corridor:2", _activation))
    spec = ControllerSpec.parse("alinea")
    in_process = run_episode(scenario, spec, seed=3)
    out = launch(scenario, LaunchConfig(spec, seed=3, deadline_s=30.0), tmp_path / "run",
                 progress=False)  # fmt: skip
    dark = np.array([m.dark for m in out.result.measurements[1:]])
    np.testing.assert_array_equal(dark, [m.dark for m in in_process.measurements[1:]])
    np.testing.assert_array_equal(
        [m.rate_veh_h for m in out.result.measurements],
        [m.rate_veh_h for m in in_process.measurements],
    )
    assert out.result.sources == in_process.sources
    assert dark.any() and not dark.all()
    assert out.distributed["sources"]["dark"] == int(dark.sum())


def _zone(data: dict) -> None:
    _activation(data)
    data["meters"][0]["activation_stations"] = ["S2"]  # M1: its station S1 and S2 downstream


def test_a_zone_of_stations_on_the_bus_matches_in_process(tmp_path) -> None:
    """The bridge puts M1's zone reading (the larger of S1's and S2's) into its measurement and
    its agent switches by it, step for step as the in-process run."""
    scenario = load_scenario(scenario_copy(tmp_path, "corridor:2", _zone))
    assert scenario.activation_zones == ((0, 1), (1,))
    spec = ControllerSpec.parse("alinea")
    in_process = run_episode(scenario, spec, seed=3)
    out = launch(scenario, LaunchConfig(spec, seed=3, deadline_s=30.0), tmp_path / "run",
                 progress=False)  # fmt: skip
    dark = np.array([m.dark for m in out.result.measurements[1:]])
    np.testing.assert_array_equal(dark, [m.dark for m in in_process.measurements[1:]])
    np.testing.assert_array_equal(
        [m.rate_veh_h for m in out.result.measurements],
        [m.rate_veh_h for m in in_process.measurements],
    )
    assert out.result.sources == in_process.sources
    ms = in_process.measurements
    zone = [max(m.occupancy_pct[0], m.occupancy_pct[1]) for m in ms[:-1]]
    # dark[r] is the flag of the interval after reading r: where M1 switched on, reading r did it
    switched = [r for r in range(1, len(dark)) if dark[r - 1, 0] and not dark[r, 0]]
    assert all(zone[r] >= 15.0 for r in switched)
