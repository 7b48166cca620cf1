"""The CLI: ``rampnet check`` and ``inspect`` on the bundled networks and on broken scenarios;
``rampnet identify`` options, cross-validated by default, numbers selectable (no SUMO)."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

from rampnet.cli.main import main
from rampnet.common.scenario import parse_scenario
from rampnet.coordinator.identification.dataset import save_trajectory
from rampnet.coordinator.identification.model_io import read_model_file
from rampnet.coordinator.identification.synthetic import CorridorConfig, corridor_dataset
from rampnet.networks.check import check_network
from tests.markdown import has_row
from tests.scenario_files import scenario_copy, sumocfg_scenario


@pytest.mark.parametrize("spec", ["single", "single:merge", "single:jam", "corridor:3", "glendale"])
def test_check_passes_on_bundled_scenarios(spec: str, capsys) -> None:
    assert main(["check", spec]) == 0
    out = capsys.readouterr().out
    assert f"scenario {spec!r}" in out and ": OK" in out


def test_check_a_sumocfg_scenario_lists_its_options(tmp_path: Path, capsys) -> None:
    path = sumocfg_scenario(tmp_path, options='<processing><time-to-teleport value="30"/>'
                                              "</processing>")  # fmt: skip
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "--junction-taz=true" in out and "--time-to-teleport=30" in out and "my.sumocfg" in out


def _meter(key, value):
    def edit(data):
        data["meters"][0][key] = value

    return edit


def _loops(data):
    data["stations"][0]["loops"] = ["S1_0", "S1_9"]


def _args(data):
    data["sumo"]["extra_args"] = ["--time-to-teleport", "30", "--colour", "red"]


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (_meter("tls", "nope"), "meter 'M1': traffic light 'nope' is not in the network"),
        (_meter("lanes", ["ramp_gone_0"]), "meter 'M1': lane 'ramp_gone_0' is not in the network"),
        (_meter("queue_edges", ["ramp_in", "x"]), "meter 'M1': queue edge 'x' is not in"),
        (_meter("lanes", ["main_0_0"]), "traffic light 'M1' controls no link from its lanes"),
        (_loops, "station 'S1': induction loop 'S1_9' is not declared"),
        (_args, r"\[sumo\] extra_args: 'colour' is not an option of SUMO"),
    ],
)
def test_check_names_what_is_wrong(tmp_path: Path, capsys, edit, message: str) -> None:
    path = scenario_copy(tmp_path, "single", edit)
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rampnet: error: ")
    assert re.search(message, err), err


def test_inspect_lists_lights_ramps_and_loops(capsys) -> None:
    assert main(["inspect", "single:merge"]) == 0
    out = capsys.readouterr().out
    assert "      0  ramp_meter_0 -> main_1_0" in out  # link index, incoming -> outgoing lane
    assert "ramp_meter (1 lane) joins main_0 into main_1" in out
    assert "queue edges: ramp_in, ramp_meter" in out
    assert "S1: S1_0, S1_1, S1_2 on edge main_2" in out


def test_inspect_toml_of_a_sumocfg_is_a_scenario(tmp_path: Path, capsys) -> None:
    sumocfg_scenario(tmp_path)
    cfg = tmp_path / "cfg" / "my.sumocfg"
    assert main(["inspect", str(cfg), "--toml"]) == 0
    text = capsys.readouterr().out
    draft = tmp_path / "cfg" / "draft.toml"
    draft.write_text(text)
    scenario = parse_scenario(tomllib.loads(text), draft)
    check_network(scenario)
    assert main(["check", str(draft)]) == 0
    assert [(m.tls, m.lanes) for m in scenario.meters] == [("M1", ("ramp_meter_0",))]


def test_inspect_a_missing_network_is_an_error(tmp_path: Path, capsys) -> None:
    assert main(["inspect", str(tmp_path / "gone.net.xml")]) == 2
    assert "gone.net.xml' does not exist" in capsys.readouterr().err


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("runs")
    for traj in corridor_dataset(CorridorConfig(n=3, steps=25), range(5)):
        save_trajectory(traj, root / f"alinea_seed{traj.seed}.npz")
    return root


def test_identify_cross_validates_by_default(data: Path, tmp_path: Path, capsys) -> None:
    code = main(["identify", "--data", str(data), "--out", str(tmp_path / "m.json"),
                 "--kind", "dmdc"])  # fmt: skip
    saved = read_model_file(_written(tmp_path / "m.json", code))
    assert saved.accepted == (code == 0)
    selection = saved.model.fit_info["selection"]
    assert selection["method"] == "cv" and selection["folds"] == [[0], [1], [2]]
    assert saved.provenance["holdout_seeds"] == [3, 4]
    out = capsys.readouterr().out
    assert f"rank {selection['chosen']} chosen by leave-one-seed-out cross-validation" in out
    assert has_row(out, "rank", "score 1/4/7 (%)")


def _written(out: Path, code: int) -> Path:
    """The model file ``identify --out OUT`` wrote: OUT when accepted (exit code 0), else
    OUT.rejected.json beside it, and never both."""
    rejected = out.with_name(out.stem + ".rejected.json")
    assert out.is_file() != rejected.is_file() and code == (0 if out.is_file() else 1)
    return out if code == 0 else rejected


def test_identify_takes_numbers(data: Path, tmp_path: Path) -> None:
    code = main(["identify", "--data", str(data), "--out", str(tmp_path / "d.json"),
                 "--kind", "dmdc", "--rank", "2"])  # fmt: skip
    assert read_model_file(_written(tmp_path / "d.json", code)).model.config.rank == 2
    code = main(["identify", "--data", str(data), "--out", str(tmp_path / "s.json"),
                 "--threshold", "0.5"])  # fmt: skip
    saved = read_model_file(_written(tmp_path / "s.json", code))
    assert saved.model.config.threshold == 0.5 and "selection" not in saved.model.fit_info
    with pytest.raises(SystemExit):
        main(["identify", "--data", str(data), "--out", str(tmp_path / "x.json"),
              "--threshold", "lots"])  # fmt: skip


def test_identify_holds_out_the_seeds_named(data: Path, tmp_path: Path, capsys) -> None:
    """``--holdout``: the validation seeds as given, also with two seeds only (the default needs
    three); the rest are fitted."""
    code = main(["identify", "--data", str(data), "--out", str(tmp_path / "h.json"),
                 "--kind", "dmdc", "--rank", "2", "--holdout", "1,4"])  # fmt: skip
    saved = read_model_file(_written(tmp_path / "h.json", code))
    assert saved.provenance["holdout_seeds"] == [1, 4]
    assert saved.provenance["fit"]["seeds"] == [0, 2, 3]
    two = tmp_path / "two"
    two.mkdir()
    for seed in (0, 1):
        (two / f"alinea_seed{seed}.npz").write_bytes((data / f"alinea_seed{seed}.npz").read_bytes())
    assert main(["identify", "--data", str(two), "--out", str(tmp_path / "t.json"),
                 "--kind", "dmdc", "--rank", "2"]) == 2  # fmt: skip
    assert "at least three seeds" in capsys.readouterr().err
    code = main(["identify", "--data", str(two), "--out", str(tmp_path / "t.json"),
                 "--kind", "dmdc", "--rank", "2", "--holdout", "1"])  # fmt: skip
    assert read_model_file(_written(tmp_path / "t.json", code)).provenance["holdout_seeds"] == [1]


def test_inspect_tells_a_configuration_from_its_root_element_not_its_name(
    tmp_path: Path, capsys
) -> None:
    sumocfg_scenario(tmp_path)
    cfg = tmp_path / "cfg" / "my.sumo.cfg"  # as many published SUMO models name theirs
    (tmp_path / "cfg" / "my.sumocfg").rename(cfg)
    assert main(["inspect", str(cfg)]) == 0
    assert "traffic lights (1)" in capsys.readouterr().out
    assert main(["inspect", str(cfg), "--toml"]) == 0
    text = capsys.readouterr().out
    assert 'config = "my.sumo.cfg"' in text and "EDIT-ME" not in text
    draft = tmp_path / "cfg" / "draft.toml"
    draft.write_text(text)
    assert main(["check", str(draft)]) == 0


def test_inspect_refuses_a_routes_file_saying_what_it_is(tmp_path: Path, capsys) -> None:
    sumocfg_scenario(tmp_path)
    routes = tmp_path / "cfg" / "junction.rou.xml"
    assert main(["inspect", str(routes)]) == 2
    err = capsys.readouterr().err
    assert (f"{str(routes)!r} is a SUMO routes file (<routes>), not a network or a "
            "configuration") in err, err  # fmt: skip
    assert main(["inspect", str(tmp_path / "cfg" / "my.sumocfg"), "--additional",
                 str(tmp_path / "cfg" / "my.sumocfg")]) == 2  # fmt: skip
    assert "is a SUMO configuration (<configuration>), not an additional file" in (
        capsys.readouterr().err
    )


def _config_as_net(data):
    data["sumo"] = {"net": data["sumo"]["config"], "routes": ["cfg/junction.rou.xml"]}


def _routes_as_config(data):
    data["sumo"] = {"config": "cfg/junction.rou.xml"}


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (_config_as_net, r"my.sumocfg' is a SUMO configuration \(<configuration>\), not a network"),
        (_routes_as_config,
         r"junction.rou.xml' is a SUMO routes file \(<routes>\), not a configuration"),
    ],
)  # fmt: skip
def test_check_names_a_sumo_file_of_the_wrong_kind(
    tmp_path: Path, capsys, edit, message: str
) -> None:
    path = sumocfg_scenario(tmp_path)
    data = tomllib.loads(path.read_text())
    edit(data)
    from tests.scenario_files import _dump_toml

    path.write_text(_dump_toml(data))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err), err


def test_check_given_a_sumo_configuration_points_to_inspect(tmp_path: Path, capsys) -> None:
    sumocfg_scenario(tmp_path)
    cfg = tmp_path / "cfg" / "my.sumocfg"
    assert main(["check", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "is a SUMO configuration (<configuration>), not a scenario file (TOML)" in err, err
    assert f"rampnet inspect {cfg} --toml" in err


def _window(burn_in_s: float, duration_s: float):
    def edit(data):
        data.setdefault("control", {}).update(burn_in_s=burn_in_s, duration_s=duration_s)

    return edit


def test_check_warns_of_a_window_that_outlasts_the_demand(tmp_path: Path, capsys) -> None:
    # a draft's default window, 1800 + 3600 s, over single's demand that ends at 2160 s
    path = scenario_copy(tmp_path, "single", _window(1800, 3600))
    assert main(["check", str(path)]) == 0
    captured = capsys.readouterr()
    assert ": OK" in captured.out
    assert captured.err.startswith("rampnet: warning: the demand ends before the analysis window")
    assert "at 2160 s, the window runs from 1800 s (end of the burn-in) to 5400 s" in captured.err
    assert main(["check", "single"]) == 0
    assert capsys.readouterr().err == ""


def test_compare_warns_of_a_window_that_outlasts_the_demand(tmp_path: Path, capsys) -> None:
    # single's demand ends at 2160 s; a 2400 s analysis window after 120 s runs past it
    out = tmp_path / "cmp"
    argv = ["compare", "--scenario", "single", "--controllers", "fixed:1800", "--seeds", "1",
            "--burn-in", "120", "--duration", "2400", "--out", str(out),
            "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "rampnet: warning: the demand ends before the analysis window" in err
    assert "at 2160 s" in err
