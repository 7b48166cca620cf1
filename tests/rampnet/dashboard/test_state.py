"""The run folded into steps: sources, holds, latency figures and alarms from real messages."""

from __future__ import annotations

import pytest

from rampnet.common.wire.protocol import (
    Applied,
    CoordinatorStatus,
    EndOfRun,
    Keys,
    Layout,
    NetworkState,
    Plan,
)
from rampnet.dashboard.state import RunState, percentile

KEYS = Keys()
METERS = ("M1", "M2")


def layout() -> Layout:
    return Layout(k=-1, t_s=0.0, sender="bridge", scenario="corridor:2", scenario_file="/x.toml",
                  station_ids=("S1", "S2"), target_occupancy_pct=(15.0, 15.0), meter_ids=METERS,
                  meter_stations=("S1", "S2"), storage_veh=(40.0, 0.0), interval_s=120.0,
                  first_k=-1, steps=8)  # fmt: skip


def state(k: int, occ: float = 10.0) -> NetworkState:
    return NetworkState(k=k, t_s=120.0 * (k + 4), sender="bridge", occupancy_pct=(occ, occ + 5),
                        flow_veh_h=(4000.0, 4200.0), speed_m_s=(25.0, None),
                        queue_veh=(3.0, 4.0), rate_veh_h=(900.0, 800.0), backlog_veh=(0.0, 1.0),
                        served_veh_h=(850.0, 780.0))  # fmt: skip


def plan(k: int) -> Plan:
    return Plan(k=k, t_s=0.0, sender="coordinator", incarnation="abc", seq=k + 1, status="ok",
                meter_ids=METERS, rates_veh_h=(700.0, 650.0), detail="solved",
                sources=("mpc", "mpc"))  # fmt: skip


def applied(k: int, meter: str, source: str = "mpc", note: str = "") -> Applied:
    return Applied(k=k, t_s=0.0, sender=f"agent:{meter}", meter=meter, rate_veh_h=700.0,
                   source=source, note=note, plan_wait_s=0.01)  # type: ignore[arg-type]  # fmt: skip


def running() -> RunState:
    run = RunState(KEYS, window_steps=3, stale_steps=2)
    run.set_layout(layout(), [[0, 1]])
    for role, ident in [("bridge", "world"), ("coordinator", "abc"), ("agent", "M1"),
                        ("agent", "M2")]:  # fmt: skip
        run.on_alive(KEYS.alive(role, ident), True)
    return run


def test_percentile_interpolates_and_is_none_when_empty() -> None:
    assert percentile([], 50) is None
    assert percentile([1.0, 2.0, 3.0, 4.0], 50) == pytest.approx(2.5)
    assert percentile([1.0, 2.0, 3.0, 4.0], 100) == 4.0


def test_steps_fold_into_rows_with_latency_sources_and_share() -> None:
    run = running()
    for k, latency in enumerate([0.010, 0.020, 0.030, 0.200]):
        run.on_message(state(k), 100.0 + k)
        run.on_message(plan(k), 100.0 + k + latency)
        run.on_message(applied(k, "M1"), 100.0 + k + latency)
        run.on_message(applied(k, "M2", "local" if k == 3 else "mpc"), 100.0 + k + latency)
    figures = run.figures()
    assert figures["steps"] == 4 and figures["last_k"] == 3
    # the window is the last 3 steps: 20, 30, 200 ms
    assert figures["latency_p50_s"] == pytest.approx(0.030)
    assert figures["latency_p99_s"] == pytest.approx(0.030 + 0.98 * 0.170)
    assert figures["share_on_plan"] == pytest.approx(7 / 8)
    assert figures["misses"] == {"M1": 0, "M2": 0}
    assert run.alarms() == []
    rows = run.rows_since(-1)
    assert [r["k"] for r in rows] == [0, 1, 2, 3]
    assert rows[3]["source"] == ["mpc", "local"] and rows[3]["queue_veh"] == [3.0, 4.0]


def test_a_meter_without_an_answer_is_holding_then_stale() -> None:
    run = running()
    run.on_message(state(0), 0.0)
    run.on_message(applied(0, "M1"), 0.1)
    run.on_message(applied(0, "M2"), 0.1)
    run.on_message(state(1), 1.0)
    run.on_message(applied(1, "M1"), 1.1)  # M2 does not answer step 1
    run.on_message(state(2), 2.0)
    assert run.rows[1].sources == {"M1": "mpc", "M2": "hold"}
    kinds = {(a.kind, a.subject) for a in run.alarms()}
    assert ("agent-holding", "M2") in kinds and ("agent-stale", "M2") not in kinds
    run.on_message(state(3), 3.0)
    assert ("agent-stale", "M2") in {(a.kind, a.subject) for a in run.alarms()}
    assert run.figures()["misses"]["M2"] == 2


def test_a_late_answer_replaces_the_hold() -> None:
    run = running()
    run.on_message(state(0), 0.0)
    run.on_message(state(1), 1.0)
    assert run.rows[0].sources == {"M1": "hold", "M2": "hold"}
    run.on_message(applied(0, "M1"), 1.1)
    assert run.rows[0].sources["M1"] == "mpc"


def test_alarms_for_the_coordinator_a_refused_plan_and_the_bridge() -> None:
    run = running()
    run.on_message(state(0), 0.0)
    run.on_message(plan(0), 0.1)
    run.on_message(state(1), 1.0)
    run.on_message(state(2), 2.0)
    assert [a.kind for a in run.alarms() if a.subject == "coordinator"] == ["coordinator-silent"]
    run.on_alive(KEYS.alive("coordinator", "abc"), False)
    gone = [a for a in run.alarms() if a.kind == "coordinator-gone"]
    assert gone and "since step 2" in gone[0].text
    note = "no plan before the deadline (refused a plan: range: plan rate 5000.0 veh/h is outside)"
    run.on_message(applied(2, "M1", "local", note), 2.5)
    refused = [a for a in run.alarms() if a.kind == "plan-refused"]
    assert refused and refused[0].subject == "M1" and "range: plan rate 5000.0" in refused[0].text
    run.on_alive(KEYS.alive("bridge", "world"), False)
    assert any(a.kind == "bridge-stopped" and "before the end" in a.text for a in run.alarms())
    run.on_message(EndOfRun(k=0, t_s=0.0, sender="bridge", reason="completed"), 3.0)
    assert [a.text for a in run.alarms()] == ["run ended: completed"]


def test_bad_messages_are_counted_and_shown() -> None:
    run = running()
    run.on_bad("signature")
    run.on_bad("signature")
    run.on_bad("value")
    assert run.live()["bad_messages"] == {"signature": 2, "value": 1}
    assert any("2 signature" in a.text for a in run.alarms() if a.kind == "bad-messages")


def test_the_coordinators_status_and_the_header_reach_the_page() -> None:
    run = running()
    run.on_message(CoordinatorStatus(k=4, t_s=0.0, sender="coordinator", incarnation="abc",
                                     phase="controlling", planner="mpc", model_version=2,
                                     refits_accepted=2, refits_rejected=1,
                                     note="step 4: accepted: better"), 0.0)  # fmt: skip
    live = run.live()
    assert live["coordinator"]["model_version"] == 2 and live["coordinator"]["refits_rejected"] == 1
    header = run.header()
    assert header["meters"] == ["M1", "M2"] and header["meter_stations"] == [0, 1]
    assert header["storage_veh"] == [40.0, None] and header["freeways"] == [[0, 1]]


def test_without_a_layout_the_meters_come_from_the_messages() -> None:
    run = RunState(KEYS)
    run.on_message(state(0), 0.0)
    run.on_message(applied(0, "M2"), 0.1)
    header = run.header()
    assert header["meters"] == ["M2"] and header["stations"] == ["#0", "#1"]
