"""Model files: bit-for-bit round trips, and clear errors on bad or mismatched files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rampnet.common.errors import ModelError
from rampnet.coordinator.identification.dmdc import DMDcModel
from rampnet.coordinator.identification.model_io import load_model, read_model_file, save_model
from rampnet.coordinator.identification.sindyc import SINDYcConfig, SINDYcModel
from rampnet.coordinator.identification.synthetic import corridor_topology
from rampnet.coordinator.identification.targets import estimate_targets
from rampnet.coordinator.identification.validation import validate


@pytest.fixture(scope="module")
def models(corridor_data):
    train, _ = corridor_data
    return {
        "full": SINDYcModel.fit(train, SINDYcConfig()),
        "local": SINDYcModel.fit(train, SINDYcConfig(library="local"), corridor_topology(6)),
        "dmdc": DMDcModel.fit(train),
    }


@pytest.mark.parametrize("name", ["full", "local", "dmdc"])
def test_round_trip_is_bitwise(models, corridor_data, tmp_path: Path, name: str, rng) -> None:
    model = models[name]
    train, test = corridor_data
    targets = estimate_targets(train)
    report = validate(model, test)
    path = save_model(
        model,
        tmp_path / "m.json",
        targets=targets,
        validation=report,
        provenance=train.provenance(),
    )
    saved = read_model_file(
        path,
        expect_stations=model.station_ids,
        expect_meters=model.meter_ids,
        expect_kind=model.kind,
    )
    back = saved.model
    assert type(back) is type(model) and back.config == model.config
    assert back.station_ids == model.station_ids and back.interval_s == model.interval_s
    if name != "dmdc":
        assert np.array_equal(back.coefficients, model.coefficients)
        assert np.array_equal(back.powers, model.powers)
        assert back.feature_names == model.feature_names
    for _ in range(5):
        x, u = rng.uniform(0, 60, 6), rng.uniform(200, 1800, 6)
        assert np.array_equal(back.predict(x, u), model.predict(x, u))
        for got, want in zip(back.jacobians(x, u), model.jacobians(x, u), strict=True):
            assert np.array_equal(got, want)
    assert saved.targets == targets
    assert saved.validation["accepted"] == report.accepted
    assert saved.provenance["seeds"] == list(train.seeds)


def _doc(models, tmp_path: Path, name: str = "local") -> tuple[Path, dict]:
    path = save_model(models[name], tmp_path / "m.json")
    return path, json.loads(path.read_text())


def _write(path: Path, doc: dict) -> Path:
    path.write_text(json.dumps(doc))
    return path


def test_mismatched_stations_and_meters(models, tmp_path: Path) -> None:
    path, _ = _doc(models, tmp_path)
    ids = list(models["local"].station_ids)
    with pytest.raises(ModelError, match="field 'station_ids'.*caller expects"):
        load_model(path, expect_stations=ids[::-1])
    with pytest.raises(ModelError, match="field 'meter_ids'"):
        load_model(path, expect_meters=["M1"])
    with pytest.raises(ModelError, match="field 'kind' is 'sindyc', expected 'dmdc'"):
        load_model(path, expect_kind="dmdc")


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda d: d.pop("kind"), "missing field 'kind'"),
        (lambda d: d.update(kind="koopman"), "field 'kind' is 'koopman'"),
        (lambda d: d.update(schema_version=99), "field 'schema_version' is 99"),
        (lambda d: d.update(schema="x"), "field 'schema'"),
        (lambda d: d["sindyc"].pop("coefficients"), "missing field 'coefficients'"),
        (lambda d: d["sindyc"]["coefficients"].pop(), "coefficients has shape"),
        (lambda d: d["sindyc"]["features"][3].append([999, 1]), r"features\[3\]"),
        (lambda d: d.update(station_ids=d["station_ids"][:-1]), "coefficients has shape"),
        (lambda d: d["config"].update(threshold=-1), "field 'config' is invalid"),
        (lambda d: d["config"].update(bogus=1), "field 'config' is invalid"),
        (lambda d: d.pop("sindyc"), "missing field 'sindyc'"),
        (lambda d: d.update(targets=[{"station_id": "S1"}]), r"targets\[0\] is malformed"),
    ],
)
def test_bad_files_name_the_field(models, tmp_path: Path, edit, needle) -> None:
    path, doc = _doc(models, tmp_path)
    edit(doc)
    with pytest.raises(ModelError, match=needle):
        load_model(_write(path, doc))


def test_bad_dmdc_shapes(models, tmp_path: Path) -> None:
    path, doc = _doc(models, tmp_path, "dmdc")
    doc["dmdc"]["b"] = [row[:-1] for row in doc["dmdc"]["b"]]
    with pytest.raises(ModelError, match=r"field 'dmdc'.b has shape \(6, 5\), expected \(6, 6\)"):
        load_model(_write(path, doc))


def test_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="does not exist"):
        load_model(tmp_path / "none.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ModelError, match="not valid JSON"):
        load_model(bad)


def test_require_accepted(models, corridor_data, tmp_path: Path) -> None:
    _, test = corridor_data
    model = models["dmdc"]
    path = save_model(model, tmp_path / "m.json")
    with pytest.raises(ModelError, match="no validation in the file"):
        load_model(path, require_accepted=True)
    report = validate(model, test)
    report.accepted, report.reasons = False, ["made up"]
    save_model(model, path, validation=report)
    with pytest.raises(ModelError, match="made up"):
        load_model(path, require_accepted=True)


def test_interval_is_checked_against_the_callers(models, corridor_data, tmp_path: Path) -> None:
    model = models["dmdc"]
    assert model.interval_s == corridor_data[0].interval_s
    path = save_model(model, tmp_path / "m.json")
    step = model.interval_s
    assert load_model(path, expect_interval_s=step).interval_s == step
    with pytest.raises(ModelError) as info:
        load_model(path, expect_interval_s=step / 2)
    assert f"'interval_s' is {step!r} s" in str(info.value)
    assert f"control interval is {step / 2!r} s" in str(info.value)
    doc = json.loads(path.read_text())
    doc["interval_s"] = None  # a file that does not say: cannot be checked, so refused
    path.write_text(json.dumps(doc))
    with pytest.raises(ModelError, match="'interval_s' is None s"):
        read_model_file(path, expect_interval_s=step)
