"""The distributed path with a metered burn-in (the controller's law, or ALINEA: the study's
start): the agents meter from the burn-in's second interval, as in-process, and the bridge's
SUMO outputs go to ``OUT/bridge/sumo/``."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd
import pytest

from rampnet.agents.agent_process import BURN_IN_NOTE
from rampnet.control.episode import run_episode
from rampnet.control.specs import ControllerSpec
from rampnet.launch.config import LaunchConfig
from rampnet.launch.run import launch
from rampnet.networks import load_scenario
from rampnet.sim.runfiles import STATION_E1_FILE
from tests.scenario_files import scenario_copy

pytestmark = pytest.mark.timeout(300)


def _law(data: dict) -> None:
    data["control"].update(burn_in="law", burn_in_s=480, duration_s=480)


def test_law_burn_in_runs_the_agents_and_matches_in_process(tmp_path) -> None:
    scenario = load_scenario(scenario_copy(tmp_path, "corridor:2", _law))
    spec = ControllerSpec.parse("alinea")
    in_process = run_episode(scenario, spec, seed=3)
    out = launch(scenario, LaunchConfig(spec, seed=3, deadline_s=30.0), tmp_path / "run",
                 progress=False)  # fmt: skip
    ks = [m.k for m in out.result.measurements]
    assert ks == [m.k for m in in_process.measurements] == list(range(-4, 4))
    rates = np.array([m.rate_veh_h for m in out.result.measurements])
    np.testing.assert_array_equal(rates, [m.rate_veh_h for m in in_process.measurements])
    assert not np.all(rates[1:4] == scenario.control.r_max_veh_h)  # ALINEA metered the burn-in
    sources = out.distributed["sources"]
    assert sources["local"] == 7 * 2 and sum(sources.values()) == 7 * 2, sources
    e1 = ET.parse(tmp_path / "run" / "bridge" / "sumo" / STATION_E1_FILE).getroot()
    assert len(e1.findall("interval")) == 2 * 3 * 8  # two stations of three loops, 8 intervals


def _meter_sources(result) -> list[tuple[int, tuple[str, ...]]]:
    return [(m.k, s) for m, s in zip(result.measurements[1:], result.sources, strict=True)]


def test_alinea_burn_in_distributed_matches_in_process_mpc(tmp_path, single_models) -> None:
    """The study's start on the bus: the agents meter the burn-in with ALINEA while the
    coordinator records and answers ``burn-in``; the MPC plans from k = 0, as in-process."""
    scenario, models, _ = single_models
    scenario = scenario.with_control(burn_in="alinea")
    model = json.loads((models / "runs.json").read_text())["models"]["dmd-mpc"]
    spec = ControllerSpec.parse(f"dmd-mpc:{model}")
    in_process = run_episode(scenario, spec, seed=2)
    config = LaunchConfig(spec, seed=2, plan_timeout_s=20.0, deadline_s=30.0)
    out = launch(scenario, config, tmp_path / "run", progress=False)
    assert _meter_sources(out.result) == _meter_sources(in_process)
    assert {s for k, s in _meter_sources(in_process) if k < 0} == {("local",)}
    assert ("mpc",) in {s for k, s in _meter_sources(in_process) if k >= 0}
    np.testing.assert_allclose([m.rate_veh_h for m in out.result.measurements],
                               [m.rate_veh_h for m in in_process.measurements],
                               rtol=1e-6, atol=1e-3)  # fmt: skip
    log = pd.read_csv(tmp_path / "run" / "coordinator" / "solve_log.csv")
    assert list(log[log.k < -1].status) == ["burn-in"] * 2  # state k plans interval k + 1
    assert set(log[log.k >= 0].phase) == {"controlling"}
    notes = [note for k, _, note in out.result.notes if k < 0]  # k: the interval the rate ran
    assert notes and all(BURN_IN_NOTE in note for note in notes)


def test_alinea_burn_in_distributed_policy_ignores_states_in_the_burn_in(tmp_path) -> None:
    """A policy agent answers the burn-in with ALINEA and takes the network state from k = 0,
    refusing nothing."""
    pytest.importorskip("stable_baselines3")
    from rampnet.control.policies.controller import PolicySettings, settings_path
    from rampnet.sim.observation import agent_observation_space
    from tests.rampnet.policy_files import save_policy

    policy = save_policy(tmp_path / "policy.zip", agent_observation_space("neighbours"))
    PolicySettings("residual", 400.0, "neighbours").write(settings_path(policy))
    scenario = load_scenario("corridor:2").with_control(
        duration_s=480.0, burn_in_s=480.0, burn_in="alinea"
    )
    spec = ControllerSpec.parse(f"policy:{policy}")
    in_process = run_episode(scenario, spec, seed=4)
    out = launch(scenario, LaunchConfig(spec, seed=4, plan_timeout_s=20.0, deadline_s=30.0),
                 tmp_path / "run", progress=False)  # fmt: skip
    np.testing.assert_array_equal([m.rate_veh_h for m in out.result.measurements],
                                  [m.rate_veh_h for m in in_process.measurements])  # fmt: skip
    assert _meter_sources(out.result) == _meter_sources(in_process)
    counted = {source: n for source, n in out.distributed["sources"].items() if n}
    assert counted == {"local": 3 * 2, "policy": 4 * 2}, counted
    for meter in scenario.meter_ids:
        stats = json.loads((tmp_path / "run" / "agents" / f"{meter}.json").read_text())
        assert stats["rejected"] == {}, stats


def test_online_learning_distributed_matches_in_process(tmp_path, single_models) -> None:
    """``+learn`` is one mechanism: the coordinator process swaps the same model versions at the
    same steps as the in-process run, and logs each verdict in ``model_events.jsonl``."""
    from tests.rampnet.control.test_online_learning import QUICK

    scenario, models, _ = single_models
    scenario = scenario.with_control(burn_in="alinea")
    settings = tmp_path / "quick.toml"
    settings.write_text(QUICK)
    model = json.loads((models / "runs.json").read_text())["models"]["dmd-mpc"]
    spec = ControllerSpec.parse(f"dmd-mpc:{model}+learn:{settings}")
    in_process = run_episode(scenario, spec, seed=2)
    config = LaunchConfig(spec, seed=2, plan_timeout_s=20.0, deadline_s=30.0)
    out = launch(scenario, config, tmp_path / "run", progress=False)
    assert _meter_sources(out.result) == _meter_sources(in_process)
    np.testing.assert_allclose([m.rate_veh_h for m in out.result.measurements],
                               [m.rate_veh_h for m in in_process.measurements],
                               rtol=1e-6, atol=1e-3)  # fmt: skip
    here = [(s["model_event"]["k"], s["model_event"]["accepted"])
            for s in in_process.solver if "model_event" in s]  # fmt: skip
    lines = (tmp_path / "run" / "coordinator" / "model_events.jsonl").read_text().splitlines()
    there = [(e["k"], e["accepted"]) for e in map(json.loads, lines)]
    assert here and here == there
    log = pd.read_csv(tmp_path / "run" / "coordinator" / "solve_log.csv")
    assert list(log.model_version) == [
        s["model_version"] for s in in_process.solver if "model_version" in s
    ]
    assert list(log[log.k < -1].status) == ["burn-in"] * 2  # state k plans interval k + 1
