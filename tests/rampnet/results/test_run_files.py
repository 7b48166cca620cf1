"""Every run of ``rampnet compare`` keeps its own SUMO outputs and its own run file: parallel runs
cannot overwrite each other, nothing lands in the user's folder, ``--resume`` reruns only what
is missing, and the teleports in ``summary.csv`` are SUMO's."""

from __future__ import annotations

import os
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import pandas as pd
import pytest

from rampnet.cli.main import main
from rampnet.common.errors import ConfigError
from rampnet.common.scenario import load_scenario
from rampnet.results.run_records import read_run, run_path, sumo_dir
from rampnet.sim.runfiles import STATION_E1_FILE
from tests.markdown import markdown_rows
from tests.scenario_files import sumocfg_scenario

OPTIONS = """<processing><time-to-teleport value="20"/></processing>
    <output><summary-output value="summary.xml"/></output>"""
LABELS = ("none", "fixed:600")
SEEDS = (1, 2)


def _files(folder: Path) -> dict[Path, int]:
    return {p.relative_to(folder): p.stat().st_mtime_ns for p in folder.rglob("*")}


@pytest.fixture(scope="module")
def batch(tmp_path_factory: pytest.TempPathFactory):
    """``single:jam`` from a .sumocfg whose loops write ``file="out.xml"``, two controllers on
    two seeds with ``--jobs 2``, run from an empty working folder."""
    user = tmp_path_factory.mktemp("user")
    scenario = sumocfg_scenario(user, "single:jam", options=OPTIONS, detector_file="out.xml")
    before = _files(user)
    cwd = tmp_path_factory.mktemp("cwd")
    out = tmp_path_factory.mktemp("batch")
    old = os.getcwd()
    os.chdir(cwd)
    try:
        code = main(["compare", "--scenario", str(scenario), "--controllers", ",".join(LABELS),
                     "--seeds", ",".join(map(str, SEEDS)), "--duration", "600", "--burn-in",
                     "240", "--jobs", "2", "--out", str(out), "--no-progress"])  # fmt: skip
    finally:
        os.chdir(old)
    assert code == 0
    return scenario, user, before, cwd, out


def test_nothing_lands_in_the_users_folder_or_the_working_folder(batch) -> None:
    _, user, before, cwd, _ = batch
    assert _files(user) == before
    assert list(cwd.iterdir()) == []


def test_each_run_has_its_own_sumo_outputs(batch) -> None:
    *_, out = batch
    contents = set()
    for label in LABELS:
        for seed in SEEDS:
            folder = sumo_dir(out, label, seed)
            assert ":" not in folder.name
            e1 = ET.parse(folder / STATION_E1_FILE).getroot().findall("interval")
            assert len(e1) == 3 * (240 + 600) // 120  # three loops, every interval
            extra = ET.parse(folder / "00-out.xml").getroot().findall("interval")
            assert {e.get("id") for e in extra} == {"extra_0"} and len(extra) == 7
            contents.add((folder / STATION_E1_FILE).read_bytes())
            assert (folder / "summary.xml").stat().st_size > 0
            assert run_path(out, label, seed).is_file()
    assert len(contents) == len(LABELS) * len(SEEDS)  # no run wrote over another's


def test_teleports_and_backlog_are_sumos(batch) -> None:
    *_, out = batch
    summary = pd.read_csv(out / "summary.csv").set_index(["controller", "seed"])
    meters = pd.read_csv(out / "meters.csv").set_index(["controller", "seed"])
    assert summary["teleports"].sum() > 0
    for label in LABELS:
        for seed in SEEDS:
            rows = {float(s.get("time")): s for s in
                    ET.parse(sumo_dir(out, label, seed) / "summary.xml").getroot()}  # fmt: skip
            # SUMO's row of time t is written after the step from t to t + 1; window 240-840 s
            end, start = rows[839.0], rows[239.0]
            run = summary.loc[(label, seed)]
            assert run["teleports"] == int(end.get("teleports")) - int(start.get("teleports"))
            assert run["backlog_end_veh"] == int(end.get("waiting"))
            assert meters.loc[(label, seed), "backlog_end_veh"] <= run["backlog_end_veh"]
    tables = (out / "tables.md").read_text()
    last = ["teleports", "insertion backlog at end (veh)"]  # the totals' last two columns
    assert last in [row[-2:] for row in markdown_rows(tables)]


def test_resume_reruns_only_the_missing_run(batch, tmp_path: Path) -> None:
    scenario, *_, out = batch
    summary = (out / "summary.csv").read_text()
    gone = run_path(out, "fixed:600", 2)
    gone.unlink()
    before = {p: p.stat().st_mtime_ns for p in (out / "runs").iterdir()}
    sumo_before = _files(out / "sumo")
    code = main(["compare", "--scenario", str(scenario), "--controllers", ",".join(LABELS),
                 "--seeds", ",".join(map(str, SEEDS)), "--duration", "600", "--burn-in", "240",
                 "--jobs", "2", "--out", str(out), "--no-progress", "--resume"])  # fmt: skip
    assert code == 0
    assert gone.is_file()
    assert {p: p.stat().st_mtime_ns for p in before} == before  # the others were not rewritten
    sumo_after = _files(out / "sumo")
    rerun = sumo_dir(out, "fixed:600", 2).relative_to(out / "sumo")
    changed = {p for p in sumo_after if sumo_after[p] != sumo_before.get(p)}
    assert changed and all(p == rerun or rerun in p.parents for p in changed)  # SUMO ran once
    assert (out / "summary.csv").read_text() == summary


def test_resume_refuses_runs_of_other_settings(batch, capsys) -> None:
    scenario, *_, out = batch
    code = main(["compare", "--scenario", str(scenario), "--controllers", "none", "--seeds", "1",
                 "--duration", "480", "--burn-in", "240", "--out", str(out), "--no-progress",
                 "--resume"])  # fmt: skip
    assert code == 2
    assert "was written with other settings (control)" in capsys.readouterr().err


def test_resume_takes_runs_of_the_same_files_in_another_folder(batch, tmp_path: Path) -> None:
    """A bundled network rebuilt into another cache folder (its builders' source changed) holds
    the very same files: its runs resume; a folder with one file changed does not."""
    scenario, user, *_, out = batch
    label, seed = LABELS[0], SEEDS[0]
    moved = tmp_path / "moved"
    shutil.copytree(user, moved)
    loaded = load_scenario(moved / Path(scenario).name).with_control(
        duration_s=600.0, burn_in_s=240.0
    )
    assert read_run(out, loaded, label, seed, 0.0) is not None
    routes = loaded.sumo.routes[0]
    routes.write_text(routes.read_text() + "\n")
    with pytest.raises(ConfigError, match="other settings \\(scenario_file\\)"):
        read_run(out, loaded, label, seed, 0.0)
