"""SUMO options of a scenario against SUMO's own table: types, redirected outputs, refusals."""

from __future__ import annotations

from pathlib import Path

import pytest

from rampnet.common.errors import ScenarioError
from rampnet.common.scenario import SumoFiles
from rampnet.common.sumocfg import read_sumo_config
from rampnet.networks.sumo_options import (
    SET_BY_RAMPNET,
    command_line,
    parse_args,
    scenario_settings,
    sumo_option_table,
)


def test_the_table_is_sumos() -> None:
    table = sumo_option_table()
    assert table["summary"] is table["summary-output"]  # a synonym
    outputs = {"summary-output", "statistic-output", "tripinfo-output", "fcd-output",
               "netstate-dump", "log", "error-log", "device.rerouting.output", "device.ssm.file",
               "save-state.files"}  # fmt: skip
    assert all(table[name].writes_file for name in outputs)
    inputs = {"net-file", "route-files", "gui-settings-file", "weight-files",
              "fcd-output.filter-edges.input-file"}  # fmt: skip
    assert all(table[name].reads_file and not table[name].writes_file for name in inputs)
    assert table["time-to-teleport"].type == "TIME" and table["junction-taz"].type == "BOOL"
    # every output-section file option but the inputs among them is an output
    files = {o.name for o in table.values() if o.type == "FILE" and o.section == "output"}
    assert {n for n in files if not table[n].writes_file} == {
        "fcd-output.filter-edges.input-file",
        "device.ssm.filter-edges.input-file",
    }


def test_command_line_forms() -> None:
    settings = parse_args(
        ["--time-to-teleport", "-1", "--junction-taz", "--no-warnings", "false",
         "--summary=s.xml", "-W", "true"],
        "test",
    )  # fmt: skip
    assert [(s.option.name, s.value) for s in settings] == [
        ("time-to-teleport", "-1"),
        ("junction-taz", "true"),
        ("no-warnings", "false"),
        ("summary-output", "s.xml"),
        ("no-warnings", "true"),
    ]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--colour", "red"], "test: 'colour' is not an option of SUMO"),
        (["--seed", "3"], "seed is set by rampnet for every run"),
        (["-a", "x.add.xml"], "additional-files is set by rampnet"),
        (["--save-configuration", "x.sumocfg"], "makes SUMO write a file and exit"),
        (["--time-to-teleport"], "time-to-teleport needs a value"),
        (["--junction-taz", "--max-depart-delay", "ten"], "max-depart-delay must be a number"),
        (["300"], "expected a SUMO option, got '300'"),
    ],
)
def test_bad_options_are_named(args: list[str], message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        parse_args(args, "test")


def test_outputs_go_to_the_run_folder_and_the_last_setting_wins(tmp_path: Path) -> None:
    settings = parse_args(
        ["--summary-output", "/user/folder/summary.xml", "--tripinfo-output", "other/summary.xml",
         "--statistic-output", "stats.xml", "--output-prefix", "TIME", "--time-to-teleport", "10",
         "--time-to-teleport", "20", "--no-step-log", "false"],
        "test",
    )  # fmt: skip
    args = command_line(settings, tmp_path, defaults=[("no-step-log", "true"), ("end", "5")])
    assert args == [
        "--no-step-log=false",
        "--end=5",
        f"--summary-output={tmp_path / 'summary.xml'}",
        f"--tripinfo-output={tmp_path / 'tripinfo-output-summary.xml'}",
        f"--statistic-output={tmp_path / 'stats.xml'}",
        "--time-to-teleport=20",
    ]
    # no output folder: no output at all
    assert command_line(settings, None) == ["--time-to-teleport=20", "--no-step-log=false"]


def _files(tmp_path: Path, routes: str, **kw) -> SumoFiles:
    net = tmp_path / "n.net.xml"
    net.write_text("<net/>")
    rou = tmp_path / "r.rou.xml"
    rou.write_text(routes)
    return SumoFiles(net=net, routes=(rou,), **kw)


JUNCTION_FLOW = '<routes><flow id="f" fromJunction="a" toJunction="b" number="1"/></routes>'


def test_junction_trips_switch_junction_taz_on(tmp_path: Path) -> None:
    (setting,) = scenario_settings(_files(tmp_path, JUNCTION_FLOW))
    assert (setting.option.name, setting.value) == ("junction-taz", "true")
    assert "r.rou.xml" in setting.source
    assert scenario_settings(_files(tmp_path, '<routes><flow from="a" to="b"/></routes>')) == ()
    with pytest.raises(ScenarioError, match="junction-taz is 'false', but routes file"):
        scenario_settings(_files(tmp_path, JUNCTION_FLOW, extra_args=("--junction-taz", "false")))


def test_config_input_files_resolve_against_the_config(tmp_path: Path) -> None:
    cfg = tmp_path / "cfg" / "my.sumocfg"
    cfg.parent.mkdir()
    cfg.write_text("<configuration/>")
    files = _files(tmp_path, "<routes/>", config=cfg,
                   config_options=(("gui-settings-file", "gui.xml"),
                                   ("weight-files", "w1.xml, ../w2.xml"),
                                   ("time-to-teleport", "300")))  # fmt: skip
    settings = scenario_settings(files)
    assert [(s.option.name, s.value) for s in settings] == [
        ("gui-settings-file", str(tmp_path / "cfg" / "gui.xml")),
        ("weight-files", f"{tmp_path / 'cfg' / 'w1.xml'},{tmp_path / 'w2.xml'}"),
        ("time-to-teleport", "300"),
    ]
    assert all(str(cfg) in s.source for s in settings)
    bad = _files(tmp_path, "<routes/>", config=cfg, config_options=(("colour", "red"),))
    with pytest.raises(ScenarioError, match=r"SUMO configuration '.*my.sumocfg': 'colour' is not"):
        scenario_settings(bad)


def test_a_config_keeps_none_of_the_options_rampnet_sets(tmp_path: Path) -> None:
    """Every name and synonym SUMO has for them is used or dropped by ``read_sumo_config``."""
    (tmp_path / "f.xml").write_text("<x/>")
    values = {"FILE": "f.xml", "BOOL": "false", "TIME": "1"}
    table = sumo_option_table()
    for name in sorted(n for n, o in table.items() if o.name in SET_BY_RAMPNET):
        value = "0" if table[name].name == "begin" else values.get(table[name].type, "1")
        cfg = tmp_path / "c.sumocfg"
        cfg.write_text(f'<configuration><{name} value="{value}"/></configuration>')
        assert read_sumo_config(cfg).options == (), name
