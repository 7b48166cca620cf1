"""A user's .sumocfg as a scenario's SUMO files: what is taken from it, and the errors it gets."""

from __future__ import annotations

from pathlib import Path

import pytest

from rampnet.common.errors import ScenarioError
from rampnet.common.scenario import load_scenario
from rampnet.common.sumocfg import read_sumo_config

SCENARIO = """
name = "t"
[sumo]
config = "cfg/my.sumocfg"
{extra}
[[stations]]
id = "S1"
loops = ["d0"]
[[meters]]
id = "M1"
tls = "T1"
lanes = ["ramp_0"]
queue_edges = ["ramp"]
station = "S1"
"""

CONFIG = """<?xml version="1.0"?>
<configuration>
    <input>
        <net-file value="../net/n.net.xml"/>
        <route-files value="a.rou.xml, b.rou.xml"/>
        <additional-files value="../net/d.add.xml"/>
        <junction-taz value="true"/>
    </input>
    <time>
        <begin value="0"/>
        <end value="3600"/>
        <step-length value="0.5"/>
    </time>
    <random_number><seed value="42"/><abs-rand value="true"/></random_number>
    <processing>
        <time-to-teleport value="300"/>
    </processing>
    <output>
        <summary-output value="out/summary.xml"/>
    </output>
</configuration>
"""


def _folder(tmp_path: Path, config: str = CONFIG, extra: str = "") -> Path:
    (tmp_path / "net").mkdir()
    (tmp_path / "cfg").mkdir()
    for name in ("net/n.net.xml", "net/d.add.xml", "cfg/a.rou.xml", "cfg/b.rou.xml"):
        (tmp_path / name).write_text("<x/>")
    (tmp_path / "cfg" / "my.sumocfg").write_text(config)
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO.format(extra=extra))
    return path


def test_files_and_options_come_from_the_config(tmp_path: Path) -> None:
    sumo = load_scenario(_folder(tmp_path)).sumo
    assert sumo.config == (tmp_path / "cfg" / "my.sumocfg").resolve()
    assert sumo.net == (tmp_path / "net" / "n.net.xml").resolve()
    assert sumo.routes == tuple(
        (tmp_path / "cfg" / n).resolve() for n in ("a.rou.xml", "b.rou.xml")
    )
    assert sumo.additional == ((tmp_path / "net" / "d.add.xml").resolve(),)
    assert sumo.step_length_s == 0.5
    # begin, end and seed are the world's per run; the rest goes on to SUMO as written
    assert sumo.config_options == (
        ("junction-taz", "true"),
        ("time-to-teleport", "300"),
        ("summary-output", "out/summary.xml"),
    )


def test_scenario_files_and_args_add_to_the_config(tmp_path: Path) -> None:
    path = _folder(
        tmp_path, extra='additional = ["more.add.xml"]\nextra_args = ["--lanechange.duration", "2"]'
    )
    (tmp_path / "more.add.xml").write_text("<x/>")
    sumo = load_scenario(path).sumo
    assert sumo.additional == (
        (tmp_path / "net" / "d.add.xml").resolve(),
        (tmp_path / "more.add.xml").resolve(),
    )
    assert sumo.extra_args == ("--lanechange.duration", "2")


@pytest.mark.parametrize(
    ("config", "extra", "message"),
    [
        ("", "", r"my.sumocfg' is not valid XML"),
        ("<configuration><input>", "", r"my.sumocfg' is not valid XML"),
        (CONFIG.replace("b.rou.xml", "gone.rou.xml"), "", r"route-files names 'gone.rou.xml'"),
        (CONFIG.replace("../net/n.net.xml", "../net/x.net.xml"), "",
         r"net-file names '../net/x.net.xml'"),
        (CONFIG.replace('<begin value="0"/>', '<begin value="7:00:00"/>'), "",
         r"begin = 7:00:00; rampnet runs"),
        (CONFIG.replace('"0.5"', '"fast"'), "", "step-length must be a number of seconds"),
        # SUMO reads no minutes:seconds, nor more than days:hours:minutes:seconds
        (CONFIG.replace('<begin value="0"/>', '<begin value="0:00"/>'), "",
         r"begin must be a number of seconds or \[days:\]hours:minutes:seconds, got '0:00'"),
        (CONFIG.replace('"0.5"', '"0:0:0:0:1"'), "", "step-length must be a number of seconds"),
        (CONFIG.replace('"0.5"', '"-1:00:00"'), "", "step-length must be a number of seconds"),
        (CONFIG.replace('"0.5"', '"triggered"'), "", "step-length must be a number of seconds"),
        (CONFIG.replace('<net-file value="../net/n.net.xml"/>', ""), "", "names no net-file"),
        (CONFIG.replace("<processing>", '<processing><time-to-teleport value="1"/>'),
         "", "sets option 'time-to-teleport' twice"),
        (CONFIG, 'net = "n.net.xml"', "not both"),
        (CONFIG, "step_length_s = 1.0", "differs from the config's step-length 0.5"),
    ],
)  # fmt: skip
def test_a_broken_config_is_named(tmp_path: Path, config: str, extra: str, message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        load_scenario(_folder(tmp_path, config, extra))


def test_a_missing_config_is_named(tmp_path: Path) -> None:
    path = _folder(tmp_path)
    (tmp_path / "cfg" / "my.sumocfg").unlink()
    with pytest.raises(ScenarioError, match=r"SUMO configuration '.*my.sumocfg' does not exist"):
        load_scenario(path)


def test_options_at_any_depth_and_short_value_attribute(tmp_path: Path) -> None:
    _folder(tmp_path)
    cfg = tmp_path / "cfg" / "flat.sumocfg"
    cfg.write_text(
        '<configuration><n v="../net/n.net.xml"/><routes value="a.rou.xml"/>'
        '<begin value="0:0:0:0"/><x><y><no-warnings value="true"/></y></x></configuration>'
    )
    config = read_sumo_config(cfg)
    assert config.net == (tmp_path / "net" / "n.net.xml").resolve()
    assert config.routes == ((tmp_path / "cfg" / "a.rou.xml").resolve(),)
    assert config.additional == () and config.step_length_s is None
    assert config.options == (("no-warnings", "true"),)
