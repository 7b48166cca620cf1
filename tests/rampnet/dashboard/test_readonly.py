"""The dashboard's session cannot publish: Zenoh's own access control drops its puts.

A router in another OS process subscribes to every key of the deployment and watches every
liveliness token; the dashboard's session (the very object the dashboard runs on) tries to
put a signed plan and an end of run, to delete, and to show a coordinator's token. None of it
reaches the other process, while an ordinary session's put on the same bus does, and the
dashboard's session still hears what the other process publishes.
"""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from rampnet.common.wire.bus import BusConfig, free_tcp_endpoint
from rampnet.common.wire.protocol import Codec, EndOfRun, Keys, Plan
from rampnet.dashboard.readonly import DENIED_MESSAGES, ReadOnlySession

pytestmark = pytest.mark.timeout(120)
KEY = bytes(range(32))
KEYS = Keys()

LISTENER = """
import sys, time, zenoh
from rampnet.common.wire.bus import BusConfig
from rampnet.common.wire.protocol import Codec, Keys, NetworkState
keys = Keys()
bus = BusConfig(mode="router", listen=(sys.argv[1],), multicast_scouting=False)
with bus.open() as s:
    s.declare_subscriber(keys.everything, lambda x: print("got", x.key_expr, flush=True))
    s.liveliness().declare_subscriber(
        keys.all_alive(), lambda x: print("token", x.key_expr, x.kind, flush=True), history=True)
    print("ready", flush=True)
    line = sys.stdin.readline()  # the test says when to publish
    state = NetworkState(k=0, t_s=120.0, sender="bridge", occupancy_pct=(10.0,),
                         flow_veh_h=(4000.0,), speed_m_s=(20.0,), queue_veh=(1.0,),
                         rate_veh_h=(900.0,), backlog_veh=(0.0,), served_veh_h=(850.0,))
    s.put(keys.state, Codec(bytes(range(32))).encode(state))
    sys.stdin.readline()  # the test says when to stop
    print("done", flush=True)
"""


def test_the_dashboards_session_cannot_publish_a_plan_or_an_end_of_run() -> None:
    endpoint = free_tcp_endpoint()
    listener = subprocess.Popen([sys.executable, "-c", LISTENER, endpoint], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert listener.stdout is not None and listener.stdin is not None
        assert listener.stdout.readline().strip() == "ready"
        bus = BusConfig(mode="client", connect=(endpoint,), multicast_scouting=False)
        dashboard = ReadOnlySession(bus)
        heard: list[str] = []
        dashboard.subscribe(KEYS.state, lambda s: heard.append(str(s.key_expr)))
        codec = Codec(KEY)
        plan = Plan(k=3, t_s=0.0, sender="coordinator", incarnation="rogue", seq=0, status="ok",
                    meter_ids=("M1",), rates_veh_h=(200.0,), sources=("mpc",))  # fmt: skip
        end = EndOfRun(k=0, t_s=0.0, sender="bridge", reason="completed")
        raw = dashboard.raw_for_tests  # past the class, at Zenoh itself
        raw.put(KEYS.plan, codec.encode(plan))
        raw.declare_publisher(KEYS.control).put(codec.encode(end))
        raw.delete(KEYS.plan)
        token = raw.liveliness().declare_token(KEYS.alive("coordinator", "rogue"))
        with bus.open() as ordinary:  # the same bus, a session without the dashboard's ACL
            time.sleep(0.5)
            ordinary.put(f"{KEYS.prefix}/check", b"reaches")
            listener.stdin.write("publish\n")
            listener.stdin.flush()
            time.sleep(1.5)
        listener.stdin.write("stop\n")
        listener.stdin.flush()
        out, _ = listener.communicate(timeout=30)
        token.undeclare()
        dashboard.close()
    finally:
        if listener.poll() is None:
            listener.kill()
    assert f"got {KEYS.prefix}/check" in out  # the listener hears the bus
    assert KEYS.plan not in out and KEYS.control not in out  # not the dashboard's plan or end
    assert "rogue" not in out  # nor its coordinator token
    assert heard == [KEYS.state]  # and the dashboard's session hears the bus


def test_the_session_class_has_no_way_to_publish() -> None:
    public = {name for name in dir(ReadOnlySession) if not name.startswith("_")}
    assert public == {"subscribe", "watch_liveliness", "ask", "on_the_bus", "close",
                      "raw_for_tests"}  # fmt: skip
    assert {"put", "delete", "reply", "liveliness_token"} <= set(DENIED_MESSAGES)
