"""Run files are named by a short, portable label; files named the old way still resume."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from rampnet.results.run_records import run_path, run_stem, short_label, sumo_dir


@pytest.mark.parametrize(
    ("label", "name"),
    [
        ("alinea", "alinea"),
        ("sindyc-mpc@study+q", "sindyc-mpc@study+q"),
        ("fixed:600", "fixed-600"),
        ("sindyc-mpc:networks/models/glendale_sindyc.json+learn",
         "sindyc-mpc-glendale_sindyc+learn-650ebf"),
        ("sindyc-mpc:/work/results/learn/models/round_0.json@rampnet",
         "sindyc-mpc-round_0@rampnet-"),
        ("sindyc-mpc:m.json@study+q+learn:quick.toml", "sindyc-mpc-m@study+q+learn-quick-"),
        ("policy:runs/a.zip", "policy-a-"),
        (r"dmd-mpc:C:\models\glendale.json", "dmd-mpc-glendale-"),
    ],
)  # fmt: skip
def test_short_labels_keep_the_law_the_model_file_and_the_suffixes(label, name) -> None:
    short = short_label(label)
    assert short.startswith(name)
    assert re.fullmatch(r"[\w.+@-]+", short), short  # no ':', '/', '\' or spaces
    assert re.fullmatch(r"[\w.+@-]+", sumo_dir(Path("out"), label, 1).name)


def test_model_files_of_one_name_in_two_folders_get_two_names() -> None:
    a, b = short_label("sindyc-mpc:a/model.json"), short_label("sindyc-mpc:b/model.json")
    assert a != b and a.startswith("sindyc-mpc-model-") and b.startswith("sindyc-mpc-model-")
    assert short_label("sindyc-mpc:a/model.json") == a  # the same on every call and machine


def test_a_run_file_named_the_old_way_is_still_found(tmp_path: Path) -> None:
    label = "sindyc-mpc:results/learn/model.json+learn"
    legacy = tmp_path / "runs" / "sindyc-mpc:results_learn_model.json+learn_seed3.json"
    assert run_path(tmp_path, label, 3) == tmp_path / "runs" / f"{run_stem(label, 3)}.json"
    legacy.parent.mkdir()
    legacy.write_text("{}")
    assert run_path(tmp_path, label, 3) == legacy
    current = tmp_path / "runs" / f"{run_stem(label, 3)}.json"
    current.write_text("{}")
    assert run_path(tmp_path, label, 3) == current
