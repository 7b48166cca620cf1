"""``rampnet compare`` refuses evaluation seeds a model file was fitted or validated on: the
seeds its provenance records (fit, held-out, every round of a lineage), unless
``allow_seed_overlap``, which ``runs.json`` records with the shared seeds."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rampnet.common.errors import ConfigError, ModelError
from rampnet.compare.run import run_comparison
from rampnet.control.preflight import (
    ModelSeeds,
    SeedOverlap,
    model_seeds,
    provenance_seeds,
    seed_overlap,
)
from rampnet.control.specs import ControllerSpec

GLENDALE = Path(__file__).resolve().parents[3] / "networks" / "models" / "glendale_sindyc.json"


def _dmdc(single_models) -> Path:
    _, out, _ = single_models
    return Path(json.loads((out / "runs.json").read_text())["models"]["dmd-mpc"])


def test_the_shipped_glendale_model_records_its_fit_and_validation_seeds() -> None:
    seeds = model_seeds(GLENDALE)
    assert seeds == ModelSeeds(fit=tuple(range(101, 109)), validation=(109, 110), lineage=())
    assert seeds.all == tuple(range(101, 111))


def test_evaluating_the_glendale_model_on_its_seeds_is_refused_naming_them() -> None:
    spec = ControllerSpec.parse(f"sindyc-mpc:{GLENDALE}")
    with pytest.raises(ConfigError) as caught:
        seed_overlap([ControllerSpec.parse("alinea"), spec], [1, 105, 110])
    message = str(caught.value)
    assert f"controller {spec.label!r}" in message and str(GLENDALE) in message
    assert "[105, 110]" in message and "--allow-seed-overlap" in message
    allowed = seed_overlap([spec], [1, 105, 110], allow_seed_overlap=True)
    assert allowed == {spec.label: SeedOverlap(str(GLENDALE), (105, 110))}
    assert allowed[spec.label].to_dict() == {"model": str(GLENDALE), "seeds": [105, 110]}
    assert seed_overlap([spec], [1, 2, 3]) == {}


def test_every_round_of_a_lineage_counts(tmp_path: Path) -> None:
    doc = json.loads(GLENDALE.read_text())
    doc["provenance"]["lineage"] = [
        {"seeds": [7], "k": 30},
        {"seeds": [8, 9]},
        {"round": 2, "fit_seeds": [11], "holdout_seeds": [12]},
    ]
    path = tmp_path / "learnt.json"
    path.write_text(json.dumps(doc))
    assert model_seeds(path).lineage == (7, 8, 9, 11, 12)
    with pytest.raises(ConfigError, match=r"evaluation seed\(s\) \[8\]"):
        seed_overlap([ControllerSpec.parse(f"dmd-mpc:{path}")], [1, 8])
    for lineage, field in (({"seeds": [7]}, "lineage must be a list"),
                           ([{"k": 3}], r"lineage\[0\] must be an object with 'seeds'"),
                           ([{"seeds": [1]}, 5], r"lineage\[1\] must be an object"),
                           ([{"seeds": ["7"]}], r"lineage\[0\]\.seeds must be a list of integer"),
                           ):  # fmt: skip
        with pytest.raises(ModelError, match=field):
            provenance_seeds({"lineage": lineage})


def test_a_model_without_recorded_seeds_overlaps_nothing() -> None:
    assert provenance_seeds({}) == ModelSeeds((), (), ())


def test_run_comparison_refuses_a_models_own_seed_before_anything_starts(
    single_models, tmp_path: Path
) -> None:
    scenario, _, _ = single_models
    model = _dmdc(single_models)
    assert 101 in model_seeds(model).all  # fitted on seed 101
    spec = ControllerSpec.parse(f"dmd-mpc:{model}")
    out = tmp_path / "refused"
    with pytest.raises(ConfigError, match=r"seed\(s\) \[101\].*--allow-seed-overlap"):
        run_comparison(scenario, [spec], [101], out, progress=False)
    assert not out.exists()


@pytest.mark.parametrize(("seeds", "allow", "shared"), [([101], True, [101]), ([7], False, None)])
def test_run_comparison_records_the_choice_in_runs_json(
    single_models, tmp_path: Path, seeds: list[int], allow: bool, shared: list[int] | None
) -> None:
    scenario, _, _ = single_models
    model = _dmdc(single_models)
    spec = ControllerSpec.parse(f"dmd-mpc:{model}")
    short = scenario.with_control(duration_s=240.0, burn_in_s=120.0)
    output = run_comparison(short, [spec], seeds, tmp_path / "out", progress=False,
                            allow_seed_overlap=allow)  # fmt: skip
    assert not output.failures and len(output.results) == 1
    runs = json.loads((tmp_path / "out" / "runs.json").read_text())
    assert runs["allow_seed_overlap"] is allow
    expected = {} if shared is None else {spec.label: {"model": str(model), "seeds": shared}}
    assert runs["seed_overlap"] == expected
