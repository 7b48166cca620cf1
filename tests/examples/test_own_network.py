"""README "Bring your own network", step by step on examples/own_network (a config named
``*.sumo.cfg``): inspect --toml, check (and its warning), the edit, compare and report."""

from __future__ import annotations

import shutil
from pathlib import Path

from rampnet.cli.main import main

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "own_network"


def test_the_walk_through_from_a_sumo_cfg_to_a_report(tmp_path: Path, capsys) -> None:
    folder = tmp_path / "own_network"
    shutil.copytree(EXAMPLE, folder)
    config = folder / "ramp.sumo.cfg"

    assert main(["inspect", str(config), "--toml"]) == 0
    draft = capsys.readouterr().out
    assert 'config = "ramp.sumo.cfg"' in draft and 'tls = "M1"' in draft
    scenario = folder / "ramp.toml"
    scenario.write_text(draft)

    assert main(["check", str(scenario)]) == 0
    checked = capsys.readouterr()
    assert "demand: 2 route file entries (vehicles, trips and flows; a flow is one entry)" in (
        checked.out
    )  # the two flows, not "2 vehicles"
    warned = checked.err
    assert "warning" in warned and "2160" in warned  # the routes end at 2160 s, the window later

    # the README's edit: a window inside the demand
    scenario.write_text(draft.replace("burn_in_s = 1800.0", "burn_in_s = 360.0")
                        .replace("duration_s = 3600.0", "duration_s = 1800.0"))  # fmt: skip
    assert main(["check", str(scenario)]) == 0
    assert "warning" not in capsys.readouterr().err

    out = tmp_path / "results" / "own"
    assert main(["compare", "--scenario", str(scenario), "--controllers", "none,alinea,alinea+q",
                 "--seeds", "1", "--duration", "240", "--burn-in", "120", "--out", str(out),
                 "--no-progress"]) == 0  # fmt: skip
    assert main(["report", str(out)]) == 0
    assert (out / "report.html").is_file() and (out / "summary.csv").is_file()
    assert {p.name for p in (folder).iterdir()} == {p.name for p in EXAMPLE.iterdir()} | {
        "ramp.toml"
    }  # nothing written beside the user's files but the scenario they saved
