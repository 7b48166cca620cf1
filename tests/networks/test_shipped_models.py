"""The models shipped for bundled scenarios fit their networks and pass their own validation.

``data/glendale_heldout/`` holds two recorded glendale runs the shipped models were not fitted
on: the trajectories of SUMO seeds 109 and 110 from ``rampnet compare --scenario glendale
--controllers alinea --seeds 101,102,...,110 --dither 150 --jobs 2`` (ALINEA with a ±150 veh/h
dither, 31 states at 120 s each); the shipped models are fitted on seeds 101-108 of that run.
Each model is validated on them afresh, with the acceptance rules stored in its file.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from rampnet import networks
from rampnet.coordinator.identification.dataset import load_dataset
from rampnet.coordinator.identification.model_io import load_model, read_model_file
from rampnet.coordinator.identification.validation import ValidationConfig, validate
from rampnet.networks import load_scenario

HELDOUT = Path(__file__).parent / "data" / "glendale_heldout"


@pytest.mark.parametrize("kind", ["sindyc", "dmdc"])
def test_glendale_models_load_against_the_network(kind) -> None:
    path = networks.bundled_model("glendale", kind)
    assert path is not None, f"networks/models/glendale_{kind}.json is missing"
    scenario = load_scenario("glendale")
    model = load_model(path, expect_stations=scenario.station_ids,
                       expect_meters=scenario.meter_ids, expect_kind=kind,
                       require_accepted=True)  # fmt: skip
    assert model.station_ids == scenario.station_ids
    saved = read_model_file(path)
    assert saved.targets is not None and len(saved.targets) == len(scenario.station_ids)


@pytest.mark.parametrize(
    "kind",
    [
        "sindyc",
        "dmdc",
    ],
)
def test_glendale_models_pass_validation_on_bundled_held_out_runs(kind) -> None:
    saved = read_model_file(networks.bundled_model("glendale", kind))
    held_out = load_dataset(sorted(HELDOUT.glob("*.npz")))
    assert held_out.seeds == (109, 110) and held_out.interval_s == saved.model.interval_s
    fitted_on = set(saved.provenance["fit"]["seeds"])
    assert fitted_on.isdisjoint(held_out.seeds), f"fitted on {sorted(fitted_on)}"
    rules = saved.validation["config"]
    config = ValidationConfig(
        horizons=tuple(rules["horizons"]),
        reject_horizon=rules["reject_horizon"],
        bounds_pct=tuple(rules["bounds_pct"]),
        bound_tolerance_pct=rules["bound_tolerance_pct"],
        min_improvement=rules["min_improvement"],
    )
    report = validate(saved.model, held_out, config)
    assert report.accepted, report.summary()
    assert report.n_windows[config.reject_horizon] == 2 * (31 - config.reject_horizon)


def test_no_model_for_scenarios_without_one() -> None:
    assert networks.bundled_model("single", "sindyc") is None
