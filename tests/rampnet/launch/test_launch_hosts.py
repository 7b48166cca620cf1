"""``rampnet launch --agents-per-process N`` end to end: agent hosts on a loopback Zenoh bus with
the bridge's SUMO world (these tests start SUMO)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from rampnet.control.episode import run_episode
from rampnet.control.specs import ControllerSpec
from rampnet.launch.config import LaunchConfig
from rampnet.launch.fault_plan import FaultPlan
from rampnet.launch.run import launch
from rampnet.networks import load_scenario

pytestmark = pytest.mark.timeout(300)


def rates(result) -> np.ndarray:
    return np.array([m.rate_veh_h for m in result.measurements])


def test_hosted_agents_reproduce_the_in_process_run(tmp_path) -> None:
    """corridor:3 in two hosts (M1 and M2, then M3): the in-process run's rates, every meter
    answering every step, the results assembled as with one process per agent."""
    scenario = load_scenario("corridor:3").with_control(duration_s=960.0, burn_in_s=360.0)
    spec = ControllerSpec.parse("alinea")
    in_process = run_episode(scenario, spec, seed=4)
    config = LaunchConfig(spec, seed=4, deadline_s=30.0, agents_per_process=2)
    out = launch(scenario, config, tmp_path / "run", progress=False)
    np.testing.assert_array_equal(rates(out.result), rates(in_process))
    assert out.result.sources == in_process.sources
    assert out.result.metrics.tts_veh_h == in_process.metrics.tts_veh_h
    d = out.distributed
    assert d["sources"]["local"] == 8 * 3 and d["sources"]["hold"] == 0 and d["misses"] == {}
    assert d["exit_codes"] == {"host:0": 0, "host:1": 0, "bridge": 0}
    run = tmp_path / "run"
    for name in ("summary.csv", "meters.csv", "timeseries.parquet", "runs.json",
                 "distributed.json", "bridge/steps.jsonl", "config/agent-M1.json",
                 "config/host-0.json", "logs/host_0.log", "logs/agent_M3.log"):  # fmt: skip
        assert (run / name).is_file(), name
    for meter, host in (("M1", "host:0"), ("M2", "host:0"), ("M3", "host:1")):
        stats = json.loads((run / "agents" / f"{meter}.json").read_text())
        assert stats["steps"] == 8 and stats["sources"] == {"local": 8}
        assert stats["host"]["name"] == host and stats["exit_reason"].startswith("end of run")
        assert stats["max_rss_mib"] == pytest.approx(
            stats["host"]["max_rss_mib"] / stats["host"]["agents"]
        )
    hosts = {i: json.loads((run / "hosts" / f"host-{i}.json").read_text()) for i in (0, 1)}
    assert hosts[0]["failed"] == [] and sorted(hosts[0]["agents"]) == ["M1", "M2"]
    assert list(hosts[1]["agents"]) == ["M3"] and hosts[1]["max_rss_mib"] > 10
    assert d["agent_max_rss_mib"]["max"] < hosts[0]["max_rss_mib"]  # shares, not the host's


def test_hosted_agents_apply_the_coordinators_plans(tmp_path) -> None:
    """METALINE planned by the coordinator, three agents in one host: the in-process run's
    rates and sources, every step on plan."""
    scenario = load_scenario("corridor:3").with_control(duration_s=1200.0, burn_in_s=600.0)
    spec = ControllerSpec.parse("metaline")
    in_process = run_episode(scenario, spec, seed=1)
    config = LaunchConfig(spec, seed=1, plan_timeout_s=20.0, deadline_s=30.0,
                          agents_per_process=3)  # fmt: skip
    out = launch(scenario, config, tmp_path / "run", progress=False)
    np.testing.assert_array_equal(rates(out.result), rates(in_process))
    assert out.result.sources == in_process.sources
    d = out.distributed
    assert d["plan_share"] == 1.0 and d["misses"] == {}
    assert set(d["exit_codes"]) == {"coordinator", "host:0", "bridge"}
    assert set(d["exit_codes"].values()) == {0}


def test_a_hosted_agent_killed_holds_then_rejoins_beside_the_others(tmp_path) -> None:
    """kill-agent:M2@1 and restart-agent:M2@4 with M1 in the same host: M2's ramp holds, then
    M2 answers again from its host; M1 and M3 answer every step."""
    scenario = load_scenario("corridor:3").with_control(duration_s=1200.0, burn_in_s=240.0)
    plan = FaultPlan.parse(["kill-agent:M2@1", "restart-agent:M2@4"], scenario.meter_ids)
    config = LaunchConfig(ControllerSpec.parse("alinea"), seed=1, faults=plan, pace_s=1.5,
                          bridge_grace_s=2.0, agents_per_process=2)  # fmt: skip
    out = launch(scenario, config, tmp_path, progress=False)
    m2 = [s[1] for s in out.result.sources]
    assert "hold" in m2[2:5] and m2[-3:] == ["local"] * 3, m2
    assert {s[i] for s in out.result.sources for i in (0, 2)} == {"local"}
    assert out.distributed["misses"]["M2"] == m2.count("hold")
    assert out.distributed["exit_codes"]["host:0"] == 0  # a kill is no failure
    assert [e["host"] for e in out.distributed["events"]] == ["host:0", "host:0"]
    ts = pd.read_parquet(tmp_path / "timeseries.parquet")
    m2_rates = ts[(ts.element == "meter") & (ts.id == "M2") & (ts.k >= 0)].set_index("k")
    for k in m2_rates.index[m2_rates.source == "hold"]:
        assert m2_rates.rate_veh_h[k] == m2_rates.rate_veh_h[k - 1]  # held its last rate
    host = json.loads((tmp_path / "hosts" / "host-0.json").read_text())
    assert host["agents"]["M2"]["starts"] == 2 and host["failed"] == []
    report = json.loads((tmp_path / "fault_report.json").read_text())
    assert report["data_lost"] == 0
