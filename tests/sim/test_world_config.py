"""A scenario made from a user's .sumocfg runs as the user has it, and SUMO's outputs go to the
run's own folder: checked against SUMO's own output files of the same run."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from rampnet.common.errors import ScenarioError
from rampnet.networks import load_scenario
from rampnet.sim.runfiles import STATION_E1_FILE
from rampnet.sim.world import World
from tests.scenario_files import JUNCTION_ROUTES, scenario_copy, sumocfg_scenario

#: Outputs the user's configuration asks for, under relative names (its own folder).
OUTPUTS = """<output>
        <summary-output value="summary.xml"/>
        <statistic-output value="../stats.xml"/>
    </output>
    <report><log value="run.log"/></report>"""


def _files(folder: Path) -> set[Path]:
    return {p.relative_to(folder) for p in folder.rglob("*")}


@pytest.fixture(scope="module")
def jam_run(tmp_path_factory: pytest.TempPathFactory):
    """``single:jam`` from a .sumocfg with trips between junctions and a short teleport time,
    every interval (burn-in included) stepped with the meter open."""
    user = tmp_path_factory.mktemp("user")
    path = sumocfg_scenario(
        user, "single:jam", options=OUTPUTS + '\n<time-to-teleport value="20"/>',
        control="burn_in_s = 360\nduration_s = 1080",
    )  # fmt: skip
    before = _files(user)
    out = tmp_path_factory.mktemp("out")
    scenario = load_scenario(path)
    measurements = []
    with World(scenario, output_dir=out) as world:
        measurements.append(world.reset(seed=2, burn_in="law"))
        while not world.done:
            measurements.append(world.step([scenario.control.r_max_veh_h]))
    return scenario, measurements, out, user, before


def test_it_runs_with_trips_between_junctions(jam_run) -> None:
    scenario, measurements, *_ = jam_run
    assert scenario.sumo.config is not None and ("junction-taz", "true") in (
        scenario.sumo.config_options
    )
    assert scenario.control.burn_in_steps + scenario.control.steps == len(measurements)
    assert sum(m.arrived_veh for m in measurements) > 500
    assert all(m.flow_veh_h[0] > 0 for m in measurements)


def test_outputs_land_in_the_run_folder_only(jam_run) -> None:
    _, measurements, out, user, before = jam_run
    assert _files(user) == before
    for name in ("summary.xml", "stats.xml", "run.log", STATION_E1_FILE, "00-out.xml"):
        assert (out / name).stat().st_size > 0, name
    extra = ET.parse(out / "00-out.xml").getroot().findall("interval")
    assert {e.get("id") for e in extra} == {"extra_0"} and len(extra) == len(measurements)


def test_teleports_and_backlog_agree_with_sumos_outputs(jam_run) -> None:
    _, measurements, out, *_ = jam_run
    stats = ET.parse(out / "stats.xml").getroot()
    total = int(stats.find("teleports").get("total"))
    assert total > 0  # the short teleport time set in the .sumocfg took effect
    assert sum(m.teleports for m in measurements) == total
    steps = {float(s.get("time")): s for s in ET.parse(out / "summary.xml").getroot()}
    for m in measurements:
        # SUMO's summary row of time t is written after the step from t to t + 1
        row = steps[m.t_end_s - 1]
        assert m.waiting_veh == int(row.get("waiting"))
        assert m.running_veh == int(row.get("running"))
    cumulative = np.array([int(steps[m.t_end_s - 1].get("teleports")) for m in measurements])
    np.testing.assert_array_equal(np.diff(cumulative), [m.teleports for m in measurements[1:]])


def test_junction_trips_need_junction_taz(tmp_path: Path) -> None:
    path = sumocfg_scenario(tmp_path)
    cfg = tmp_path / "cfg" / "my.sumocfg"
    cfg.write_text(cfg.read_text().replace('<junction-taz value="true"/>',
                                           '<junction-taz value="false"/>'))  # fmt: skip
    with pytest.raises(ScenarioError, match="junction-taz is 'false', but routes file"):
        World(path)


def test_a_broken_config_names_itself(tmp_path: Path) -> None:
    path = sumocfg_scenario(tmp_path)
    cfg = tmp_path / "cfg" / "my.sumocfg"
    cfg.write_text(cfg.read_text().replace("</configuration>", ""))
    with pytest.raises(ScenarioError, match=r"my.sumocfg' is not valid XML"):
        World(path)
    cfg.write_text(cfg.read_text() + "</configuration>")
    (tmp_path / "cfg" / "junction.rou.xml").unlink()
    with pytest.raises(ScenarioError, match=r"route-files names 'junction.rou.xml'"):
        World(path)


def test_a_plain_scenario_with_junction_trips_runs(tmp_path: Path) -> None:
    routes = tmp_path / "junction.rou.xml"
    routes.write_text(JUNCTION_ROUTES)

    def edit(data: dict) -> None:
        data["sumo"]["routes"] = [str(routes)]
        data["control"].update(burn_in_s=240, duration_s=240)

    with World(scenario_copy(tmp_path, "single", edit)) as world:
        assert [s.option.name for s in world.index.sumo_options] == ["junction-taz"]
        world.reset(seed=1)
        m = world.step([900.0])
    assert m.flow_veh_h[0] > 1000 and m.arrived_veh > 0
