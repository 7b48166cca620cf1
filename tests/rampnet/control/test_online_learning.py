"""``sindyc-mpc:MODEL+learn`` in-process: the learner's versions and verdicts in the run's
records, and a refit that raises never stops control."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rampnet.common.errors import ConfigError
from rampnet.control.episode import run_episode
from rampnet.control.specs import ControllerSpec
from rampnet.coordinator.identification import online
from rampnet.results.frames import timeseries_frame

#: Settings that judge candidates within the few steps of a short test run.
QUICK = """refit_every = 2
window_steps = 30
gate_steps = 2
gate_horizon = 1
min_fit_steps = 3
gate_margin = 0.0
"""


@pytest.fixture(scope="module")
def learning(single_models, tmp_path_factory):
    scenario, models, _ = single_models
    scenario = scenario.with_control(burn_in="alinea")
    model = json.loads((models / "runs.json").read_text())["models"]["dmd-mpc"]
    settings = tmp_path_factory.mktemp("online") / "quick.toml"
    settings.write_text(QUICK)
    return scenario, model, settings


def _events(result) -> list[dict]:
    return [s["model_event"] for s in result.solver if "model_event" in s]


def test_the_run_records_each_verdict_and_the_version_that_planned(learning) -> None:
    scenario, model, settings = learning
    result = run_episode(scenario, ControllerSpec.parse(f"dmd-mpc:{model}+learn:{settings}"), 2)
    events = _events(result)
    assert events, "no candidate was judged"
    for event in events:
        assert {"candidate_rmse_1_pct", "current_rmse_1_pct", "persistence_rmse_1_pct",
                "candidate_rmse_n_pct", "reason", "accepted"} <= set(event)  # fmt: skip
    versions = [s.get("model_version") for s in result.solver if "model_version" in s]
    assert versions == sorted(versions)  # a version only ever goes up, one per accepted swap
    assert versions[-1] == sum(e["accepted"] for e in events)
    ts = timeseries_frame([result])
    planned = ts[(ts.element == "meter") & (ts.k >= 0)]
    assert set(planned.model_version.dropna()) <= set(versions)


def test_a_refit_that_raises_keeps_control_on_the_model(learning, monkeypatch) -> None:
    scenario, model, settings = learning

    def broken(*args, **kwargs):
        raise RuntimeError("injected: the fit blew up")

    monkeypatch.setattr(online, "fit_correction", broken)
    learner = run_episode(scenario, ControllerSpec.parse(f"dmd-mpc:{model}+learn:{settings}"), 2)
    fixed = run_episode(scenario, ControllerSpec.parse(f"dmd-mpc:{model}"), 2)
    events = _events(learner)
    assert events and all(not e["accepted"] and "injected" in e["reason"] for e in events)
    np.testing.assert_array_equal([m.rate_veh_h for m in learner.measurements],
                                  [m.rate_veh_h for m in fixed.measurements])  # fmt: skip
    assert learner.sources == fixed.sources


def test_learn_needs_an_mpc_with_a_model_file(tmp_path) -> None:
    with pytest.raises(ConfigError, match="only an MPC takes"):
        ControllerSpec.parse("alinea+learn")
    with pytest.raises(ConfigError, match="starts from a model file"):
        ControllerSpec.parse("sindyc-mpc+learn")
    with pytest.raises(ConfigError, match="do not exist"):
        ControllerSpec.parse(f"sindyc-mpc+learn:{tmp_path / 'none.toml'}")
    bad = tmp_path / "bad.toml"
    bad.write_text("refit_every = 0\n")
    model = tmp_path / "m.json"
    model.write_text("{}")
    with pytest.raises(ConfigError, match="refit_every"):
        ControllerSpec.parse(f"dmd-mpc:{model}+learn:{bad}")
