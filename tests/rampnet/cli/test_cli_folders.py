"""``rampnet compare --out`` on a folder an earlier batch wrote: refused (exit 2, saying what it
holds) unless ``--resume`` continues it or ``--force`` clears it first; an empty or new folder is
fine. The ``--force`` test runs one short SUMO run on ``single``; the others none."""

from __future__ import annotations

import json
from pathlib import Path

from rampnet.cli.main import main
from rampnet.results.folder import earlier_batch

SHORT = ["--duration", "240", "--burn-in", "120", "--no-progress", "--jobs", "1"]


def _stale(out: Path, runs_json: bool = True) -> None:
    """What a finished (or, without runs.json, an interrupted) batch of none, alinea on seeds
    1, 2 of `single` left behind."""
    (out / "runs").mkdir(parents=True)
    for controller in ("none", "alinea"):
        for seed in (1, 2):
            record = {"format": 1, "controller": controller, "seed": seed, "scenario": "single"}
            (out / "runs" / f"{controller}_seed{seed}.json").write_text(json.dumps(record))
    (out / "sumo" / "none_seed1").mkdir(parents=True)
    (out / "sumo" / "none_seed1" / "e1.xml").write_text("<detector/>")
    if runs_json:
        record = {"scenario": "single", "controllers": ["none", "alinea"], "seeds": [1, 2]}
        (out / "runs.json").write_text(json.dumps(record))


def test_a_folder_of_another_batch_is_refused_saying_what_it_holds(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    _stale(out)
    argv = ["compare", "--scenario", "single", "--controllers", "fixed:600", "--seeds", "3",
            "--out", str(out), *SHORT]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("rampnet: error: results folder")
    assert ("holds an earlier batch (runs.json of scenario 'single': controllers none, alinea on "
            "seeds 1, 2; 4 run files in runs/)") in err, err  # fmt: skip
    assert "pass --resume to continue it" in err and "--force to clear its runs/, sumo/" in err
    assert len(list((out / "runs").iterdir())) == 4 and (out / "sumo" / "none_seed1").is_dir()
    assert main([*argv, "--resume", "--force"]) == 2
    assert "not both" in capsys.readouterr().err


def test_an_interrupted_batch_is_named_from_its_run_files(tmp_path: Path) -> None:
    out = tmp_path / "out"
    _stale(out, runs_json=False)
    assert earlier_batch(out) == (
        "an unfinished batch (no runs.json) of scenario single: controllers alinea, none on seeds "
        "1, 2; 4 run files in runs/"
    )
    for name in ("runs", "sumo"):
        for path in sorted((out / name).rglob("*"), reverse=True):
            path.unlink() if path.is_file() else path.rmdir()
    assert earlier_batch(out) is None  # empty folders: nothing left
    assert earlier_batch(tmp_path / "new") is None


def test_force_clears_the_earlier_batch_first(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    _stale(out)
    (out / "trajectories").mkdir()
    (out / "trajectories" / "alinea_seed2.npz").write_bytes(b"old")
    argv = ["compare", "--scenario", "single", "--controllers", "fixed:600", "--seeds", "3",
            "--out", str(out), "--force", *SHORT]  # fmt: skip
    assert main(argv) == 0, capsys.readouterr().err
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["fixed-600_seed3.json"]
    assert sorted(p.name for p in (out / "sumo").iterdir()) == ["fixed-600_seed3"]
    assert sorted(p.name for p in (out / "trajectories").iterdir()) == ["fixed-600_seed3.npz"]
    runs = json.loads((out / "runs.json").read_text())
    assert (runs["controllers"], runs["seeds"]) == (["fixed:600"], [3])
