"""Fault injection: the fallback proven with real processes on a loopback bus (issue 7).

Each test runs the launcher on `single` or `corridor:3` with one kind of fault and checks what
the agents applied step by step against the local law and the fault-free run. Plan timeouts,
deadlines, slow-downs and paces derive from the step and start-up times measured on this machine
(``bus_timing``), so they hold as well on a loaded 2-core machine as on an idle one.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rampnet.agents.laws import LocalMeasurement
from rampnet.common.errors import BusError
from rampnet.common.wire.bus import free_tcp_endpoint
from rampnet.control.specs import ControllerSpec
from rampnet.launch.config import LaunchConfig
from rampnet.launch.fault_plan import FaultPlan
from rampnet.launch.run import launch
from rampnet.networks import load_scenario
from rampnet.sim.bridge import read_steps

pytestmark = pytest.mark.timeout(300)
ROOT = Path(__file__).resolve().parents[3]


def dmd(single_models) -> ControllerSpec:
    _, models, _ = single_models
    return ControllerSpec.parse(f"dmd-mpc:{models / 'models' / 'dmdc.json'}")


def run(scenario, spec, out, timing, *faults, **changes):
    plan = FaultPlan.parse(list(faults), scenario.meter_ids)
    changes.setdefault("plan_timeout_s", timing.plan_timeout_s())
    changes.setdefault("deadline_s", changes["plan_timeout_s"] + timing.margin_s)
    config = LaunchConfig(spec, seed=1, faults=plan, bridge_grace_s=2.0, **changes)
    return launch(scenario, config, out, progress=False)


def meter_series(out: Path) -> pd.DataFrame:
    ts = pd.read_parquet(out / "timeseries.parquet")
    return ts[(ts.element == "meter") & (ts.k >= 0)].sort_values(["id", "k"])


def assert_local_steps_are_alinea(out: Path, scenario) -> None:
    """Every local step's rate is ALINEA from the rate applied before it (bumpless)."""
    ts = pd.read_parquet(out / "timeseries.parquet")
    for meter in scenario.meters:
        rates = ts[(ts.element == "meter") & (ts.id == meter.id)].set_index("k")
        occ = ts[(ts.element == "station") & (ts.id == meter.station)].set_index("k")
        for k in rates.index[rates.source == "local"]:
            expected = np.clip(rates.rate_veh_h[k - 1] + 70.0 * (15.0 - occ.occupancy_pct[k - 1]),
                               200.0, 1800.0)  # fmt: skip
            assert rates.rate_veh_h[k] == pytest.approx(expected), (meter.id, k)


def test_coordinator_killed_every_agent_falls_back(tmp_path, single_models, bus_timing) -> None:
    scenario, _, _ = single_models
    out = run(scenario, dmd(single_models), tmp_path, bus_timing, "kill-coordinator@2")
    sources = [s[0] for s in out.result.sources]
    assert len(sources) == scenario.control.steps  # the run completed
    assert "hold" not in sources  # no step of any meter without an applied rate
    assert sources[:3] == ["mpc"] * 3  # steps answering k = -1, 0, 1
    assert sources[4:] == ["local"] * (len(sources) - 4)  # from the step after the kill on
    assert_local_steps_are_alinea(tmp_path, scenario)
    report = json.loads((tmp_path / "fault_report.json").read_text())
    assert report["data_lost"] == 0 and report["misses"] == {"M1": 0}
    assert report["exit_codes"]["coordinator"] == -9


def test_coordinator_killed_hero_falls_back_to_each_agents_law(tmp_path, bus_timing) -> None:
    """Without HERO's plans each agent applies its own ``alinea+q`` (HERO's per-ramp layer),
    from the rate applied before, as it computed it every step."""
    scenario = load_scenario("corridor:3").with_control(duration_s=1200.0, burn_in_s=600.0)
    out = run(scenario, ControllerSpec.parse("hero"), tmp_path, bus_timing, "kill-coordinator@3")
    steps = out.result.sources
    assert len(steps) == scenario.control.steps and not any("hold" in s for s in steps)
    assert all(s.startswith("hero") for step in steps[:4] for s in step)  # answering k = -1..2
    assert all(step == ("local",) * 3 for step in steps[5:]), steps
    ts = pd.read_parquet(tmp_path / "timeseries.parquet")
    checked = 0
    for i, meter in enumerate(scenario.meters):
        law = ControllerSpec.parse("hero").local_law.build(scenario, i)
        rates = ts[(ts.element == "meter") & (ts.id == meter.id)].set_index("k")
        station = ts[(ts.element == "station") & (ts.id == meter.station)].set_index("k")
        for k in range(-1, scenario.control.steps - 1):
            seen = LocalMeasurement(station.occupancy_pct[k], station.flow_veh_h[k],
                                    rates.queue_veh[k])  # fmt: skip
            local = law.decide(seen, rates.rate_veh_h[k])
            if rates.source[k + 1] == "local":
                assert rates.rate_veh_h[k + 1] == pytest.approx(local.rate_veh_h), (meter.id, k)
                checked += 1
    assert checked >= 3 * 5
    report = out.distributed["fault_report"]
    assert report["data_lost"] == 0 and report["exit_codes"]["coordinator"] == -9
    assert set(report["misses"].values()) == {0}


def test_coordinator_restarted_resumes_within_two_steps(
    tmp_path, single_models, bus_timing
) -> None:
    scenario, _, _ = single_models
    out = run(scenario, dmd(single_models), tmp_path, bus_timing, "kill-coordinator@1",
              "restart-coordinator@3", pace_s=bus_timing.restart_pace_s(2.0))  # fmt: skip
    sources = [s[0] for s in out.result.sources]
    # step j answers measurement k = j - 1: the restart at k = 3 is back by step 6 (k = 5)
    assert "mpc" in sources[5:7], sources
    assert sources[-1] == "mpc" and "hold" not in sources
    assert_local_steps_are_alinea(tmp_path, scenario)
    log = pd.read_csv(tmp_path / "coordinator" / "solve_log.csv")
    assert set(log.phase) == {"controlling"}  # resumed from its persisted model at once
    assert len(list((tmp_path / "coordinator" / "data").glob("segment_*.npz"))) == 2
    assert out.distributed["fault_report"]["data_lost"] == 0


def test_slow_coordinator_late_plans_are_discarded(tmp_path, single_models, bus_timing) -> None:
    scenario, _, _ = single_models
    # the plans of steps 1-2 come one timeout (>= 20 worst steps) after the agents gave up on
    # them, and before the bridge's deadline; the coordinator is back on time before the end
    timeout = bus_timing.plan_timeout_s(0.8)
    out = run(scenario, dmd(single_models), tmp_path, bus_timing,
              f"slow-coordinator:{2 * timeout:.3f}s@1-2", plan_timeout_s=timeout,
              deadline_s=3 * timeout)  # fmt: skip
    sources = [s[0] for s in out.result.sources]
    assert sources[2:4] == ["local", "local"], sources  # steps answering k = 1, 2
    assert sources[0] == "mpc" and sources[-1] == "mpc"
    assert_local_steps_are_alinea(tmp_path, scenario)
    report = out.distributed["fault_report"]
    assert report["late_plans"] >= 1 and report["rejected"]["agents"].get("stale", 0) >= 1


def test_lossy_bus_each_missed_plan_is_a_local_step(tmp_path, single_models, bus_timing) -> None:
    scenario, _, _ = single_models
    # the 0.1 s delay on top of the timeout: a plan that is not dropped is never late
    out = run(scenario, dmd(single_models), tmp_path, bus_timing, "drop=0.4,delay=0.1s,seed=3",
              plan_timeout_s=0.1 + bus_timing.plan_timeout_s())  # fmt: skip
    dropped = json.loads((tmp_path / "coordinator" / "coordinator.json").read_text())["dropped"]
    sources = [s[0] for s in out.result.sources]
    assert sources.count("local") == dropped.get("plan", 0) > 0
    assert sources.count("mpc") == len(sources) - dropped["plan"] and "hold" not in sources
    assert_local_steps_are_alinea(tmp_path, scenario)


def test_agent_killed_holds_then_rejoins(tmp_path, bus_timing) -> None:
    scenario = load_scenario("corridor:3").with_control(duration_s=1200.0, burn_in_s=240.0)
    out = run(scenario, ControllerSpec.parse("alinea"), tmp_path, bus_timing, "kill-agent:M2@1",
              "restart-agent:M2@4", pace_s=bus_timing.restart_pace_s(1.5))  # fmt: skip
    m2 = [s[1] for s in out.result.sources]
    assert "hold" in m2[2:5] and m2[-1] == "local" and m2[-3:] == ["local"] * 3, m2
    others = [s[i] for s in out.result.sources for i in (0, 2)]
    assert set(others) == {"local"}
    assert out.distributed["misses"]["M2"] == m2.count("hold")
    series = meter_series(tmp_path)
    m2_rates = series[series.id == "M2"].set_index("k")
    for k in m2_rates.index[m2_rates.source == "hold"]:
        assert m2_rates.rate_veh_h[k] == m2_rates.rate_veh_h[k - 1]  # held its last rate


def test_the_only_agent_killed_and_restarted_rejoins(tmp_path, single_models, bus_timing) -> None:
    # With no agent left the bridge must still notice one coming back.
    scenario, _, _ = single_models
    out = run(scenario, dmd(single_models), tmp_path, bus_timing, "kill-agent:M1@1",
              "restart-agent:M1@3", pace_s=bus_timing.restart_pace_s(1.5))  # fmt: skip
    sources = [s[0] for s in out.result.sources]
    assert "hold" in sources[2:5] and sources[-2:] == ["mpc", "mpc"], sources


def test_bridge_killed_agents_and_coordinator_exit_cleanly(
    tmp_path, single_models, bus_timing
) -> None:
    scenario, _, _ = single_models
    # the launcher kills the bridge within two steps of seeing step 3: a step of >= 20 worst
    # message latencies (its reaction is one message and a signal)
    pace = max(0.5, 20.0 * bus_timing.step_s)
    with pytest.raises(BusError, match="bridge exited"):
        run(scenario, dmd(single_models), tmp_path, bus_timing, "kill-bridge@3", pace_s=pace)
    report = json.loads((tmp_path / "fault_report.json").read_text())
    assert not report["completed"] and 3 <= report["steps_run"] <= 5
    assert report["data_lost"] == 0
    codes = report["exit_codes"]
    assert codes["bridge"] == -9
    assert codes["coordinator"] == 0 and codes["agent:M1"] == 0  # left by themselves
    assert report["agent_exit_reasons"]["M1"] == "bridge gone"
    assert len(read_steps(tmp_path / "bridge" / "steps.jsonl")) == report["steps_run"] + 1


def test_garbage_and_a_rogue_publisher_change_nothing(tmp_path, single_models, bus_timing) -> None:
    scenario, _, runs = single_models
    endpoint = free_tcp_endpoint()
    rogue = subprocess.Popen(
        [sys.executable, str(ROOT / "examples" / "rogue_publisher.py"), "--connect", endpoint,
         "--meters", "M1", "--seconds", "240"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    try:
        out = run(scenario, dmd(single_models), tmp_path / "run", bus_timing, listen=(endpoint,))
    finally:
        stdout, stderr = rogue.communicate(timeout=60)
    sent = json.loads(stdout.decode().strip().splitlines()[-1])
    assert rogue.returncode == 0, stderr.decode()
    assert sent["unsigned low plan"] >= 5 and sent["replayed genuine plan"] >= 5
    # Not one rate differs from the undisturbed in-process run; no process crashed.
    expected = np.array([m.rate_veh_h for m in runs["dmd-mpc"].measurements])
    got = np.array([m.rate_veh_h for m in out.result.measurements])
    np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-3)
    assert out.result.sources == runs["dmd-mpc"].sources
    assert set(out.distributed["exit_codes"].values()) == {0}
    rejected = out.distributed["rejected_by_agents"]["M1"]
    # With a deployment key the signature is checked first, so unsigned garbage of any kind
    # (wrong schema, NaN, …) counts as "signature"; random bytes are "malformed".
    for reason in ("signature", "malformed", "replay"):
        assert rejected.get(reason, 0) > 0, (reason, rejected)
    assert out.distributed["rejected_by_bridge"].get("signature", 0) > 0
