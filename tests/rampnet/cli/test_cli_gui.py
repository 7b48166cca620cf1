"""``rampnet compare --gui``: one run in sumo-gui (under the session's Xvfb) writes what the same
run without it writes; a batch of more than one run, or a delay without ``--gui``, is refused."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pandas as pd
import pytest

from rampnet.cli.main import main
from rampnet.sim.gui import SETTINGS_FILE

pytestmark = pytest.mark.timeout(300)

SHORT = ["--scenario", "single", "--duration", "240", "--burn-in", "120", "--no-progress"]


def _files(folder: Path) -> set[str]:
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}


def test_compare_gui_writes_the_same_results_as_without_it(display, tmp_path: Path, capsys) -> None:
    gui, plain = tmp_path / "gui", tmp_path / "plain"
    run = ["compare", *SHORT, "--controllers", "alinea", "--seeds", "3"]
    assert main([*run, "--out", str(gui), "--gui", "--gui-delay", "1"]) == 0
    assert main([*run, "--out", str(plain)]) == 0
    capsys.readouterr()
    # SUMO is deterministic across sumo and sumo-gui: the same numbers, to the last digit.
    for name in ("summary.csv", "stations.csv", "meters.csv"):
        pd.testing.assert_frame_equal(pd.read_csv(gui / name), pd.read_csv(plain / name),
                                      check_exact=True)  # fmt: skip
    pd.testing.assert_frame_equal(pd.read_parquet(gui / "timeseries.parquet"),
                                  pd.read_parquet(plain / "timeseries.parquet"),
                                  check_exact=True)  # fmt: skip
    assert len(pd.read_csv(gui / "summary.csv")) == 1
    # The same files, plus the GUI's settings in the run's SUMO folder.
    sumo = "sumo/alinea_seed3"
    assert _files(gui) == _files(plain) | {f"{sumo}/{SETTINGS_FILE}"}
    settings = (gui / sumo / SETTINGS_FILE).read_text()
    assert 'showLinkRules="true"' in settings and '<delay value="1"/>' in settings
    # In this process over TraCI (a server SUMO started), not on libsumo in a worker.
    assert "Starting server on port" in (gui / sumo / "sumo.log").read_text()
    assert "Starting server on port" not in (plain / sumo / "sumo.log").read_text()
    recorded = json.loads((gui / "runs.json").read_text())
    assert recorded["gui"] == {"delay_ms": 1.0, "window_size": None}
    assert recorded["executor"] == "in-process" and recorded["jobs"] == 1
    assert json.loads((plain / "runs.json").read_text())["gui"] is None


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--controllers", "alinea", "--seeds", "1,2"],
         r"--gui shows exactly one run \(one controller, one seed, no training runs\); got 1 "
         r"controller\(s\) \(alinea\) x 2 seed\(s\) \(1, 2\) = 2 run\(s\)"),
        (["--controllers", "none,alinea", "--seeds", "4"],
         r"got 2 controller\(s\) \(none, alinea\) x 1 seed\(s\) \(4\) = 2 run\(s\)"),
        (["--controllers", "dmd-mpc", "--seeds", "4", "--train-seeds", "101,102,103"],
         r"= 1 run\(s\), and 3 training runs \(alinea, for the model of dmd-mpc: give it a "
         r"model file, dmd-mpc:MODEL.json\)"),
        (["--controllers", "alinea", "--executor", "ray"],
         "--gui runs its one run in this process; it takes no --executor ray"),
    ],
)  # fmt: skip
def test_compare_gui_refuses_a_batch_of_more_than_one_run(
    tmp_path: Path, capsys, args, message
) -> None:
    out = tmp_path / "out"
    assert main(["compare", *SHORT, *args, "--out", str(out), "--gui"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rampnet: error: ")
    assert re.search(message, err), err
    assert not out.exists()


def test_compare_gui_without_a_display_is_refused(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    out = tmp_path / "out"
    assert main(["compare", *SHORT, "--controllers", "alinea", "--out", str(out), "--gui"]) == 2
    assert "--gui (sumo-gui) needs a display and $DISPLAY is not set" in capsys.readouterr().err
    assert not out.exists()


def test_a_gui_delay_needs_the_gui_and_a_range(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert main(["compare", *SHORT, "--out", str(out), "--gui-delay", "5"]) == 2
    assert "--gui-delay 5 needs --gui" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["compare", *SHORT, "--out", str(out), "--gui", "--gui-delay", "-3"])
    assert exc.value.code == 2
    assert "argument --gui-delay: expected a delay in [0, 10000] ms, got '-3'" in (
        capsys.readouterr().err
    )
    assert not out.exists()
