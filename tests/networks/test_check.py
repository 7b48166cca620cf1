"""``check_network`` on a meter's queue and passage loops: bad ids fail before any run."""

from __future__ import annotations

from pathlib import Path

import pytest

from rampnet.common.errors import ScenarioError
from rampnet.common.scenario import load_scenario
from rampnet.networks import load_scenario as load_bundled
from rampnet.networks.check import check_network
from tests.scenario_files import scenario_copy


def _with_loops(tmp_path: Path, queue: str | None, passage: str | None, extra: str = "") -> Path:
    """``single`` with its meter's loops replaced, plus an additional file of ``extra`` loops."""
    more = tmp_path / "more.add.xml"
    more.write_text(f"<additional>{extra}</additional>")

    def edit(data):
        data["sumo"]["additional"].append(str(more))
        (meter,) = data["meters"]
        for key, value in (("queue_detector", queue), ("passage_detector", passage)):
            meter.pop(key, None)
            if value is not None:
                meter[key] = value

    return scenario_copy(tmp_path, "single", edit)


def test_the_bundled_loops_lay_out_the_ramp_between_them() -> None:
    (loops,) = check_network(load_bundled("single")).queue_loops
    assert loops is not None
    assert (loops.queue_loop.id, loops.passage_loop.id) == ("M1_queue", "M1_passage")
    assert loops.edges == ("ramp_in", "ramp_meter")
    # 400 m storage edge from 8 m on, and the 50 m approach to 1 m before the stop line
    assert loops.length_m == pytest.approx(392.0 + 49.0, abs=0.01)


def test_a_loop_id_no_additional_file_declares(tmp_path: Path) -> None:
    scenario = load_scenario(_with_loops(tmp_path, "nowhere", "M1_passage"))
    expected = r"meter 'M1': queue_detector 'nowhere' is not declared in the additional files"
    with pytest.raises(ScenarioError, match=expected):
        check_network(scenario)


def test_a_queue_loop_off_the_ramp(tmp_path: Path) -> None:
    off = '<inductionLoop id="off" lane="main_0_0" pos="100" period="120" file="NUL"/>'
    scenario = load_scenario(_with_loops(tmp_path, "off", "M1_passage", off))
    expected = r"meter 'M1': queue_detector 'off' sits on lane 'main_0_0' .* not one of the"
    with pytest.raises(ScenarioError, match=expected):
        check_network(scenario)


def test_a_passage_loop_away_from_the_meter(tmp_path: Path) -> None:
    off = '<inductionLoop id="far" lane="main_4_0" pos="100" period="120" file="NUL"/>'
    scenario = load_scenario(_with_loops(tmp_path, "M1_queue", "far", off))
    expected = r"meter 'M1': passage_detector 'far' sits on lane 'main_4_0'.*at the meter"
    with pytest.raises(ScenarioError, match=expected):
        check_network(scenario)


def test_a_passage_loop_upstream_of_the_queue_loop(tmp_path: Path) -> None:
    up = '<inductionLoop id="up" lane="ramp_in_0" pos="2" period="120" file="NUL"/>'
    scenario = load_scenario(_with_loops(tmp_path, "M1_queue", "up", up))
    with pytest.raises(ScenarioError, match=r"passage_detector 'up' .* is not downstream of"):
        check_network(scenario)


def test_one_loop_without_the_other_and_a_station_loop(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"give both loops or neither"):
        load_scenario(_with_loops(tmp_path, "M1_queue", None))
    with pytest.raises(ScenarioError, match=r"queue loop 'S1_0' is a loop of station 'S1'"):
        load_scenario(_with_loops(tmp_path, "S1_0", "M1_passage"))
    with pytest.raises(ScenarioError, match=r"are the same loop 'M1_queue'"):
        load_scenario(_with_loops(tmp_path, "M1_queue", "M1_queue"))


def test_queue_estimate_settings_name_the_bad_value(tmp_path: Path) -> None:
    def edit(data):
        data["queue_estimate"] = {"queue_occupancy_pct": 120.0}

    with pytest.raises(ScenarioError, match=r"queue_occupancy_pct must be below 100 %, got 120"):
        load_scenario(scenario_copy(tmp_path, "single", edit))

    def unknown(data):
        data["queue_estimate"] = {"gain": 1.0}

    with pytest.raises(ScenarioError, match=r"\[queue_estimate\]: unknown key\(s\) \['gain'\]"):
        load_scenario(scenario_copy(tmp_path, "single", unknown))
