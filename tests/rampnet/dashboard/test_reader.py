"""The bus reader on a real Zenoh bus: garbage is counted and shown, never fatal; the layout
comes from a query; messages fold into the state."""

from __future__ import annotations

import threading
import time

import pytest

from rampnet.common.wire.bus import BusConfig, free_tcp_endpoint
from rampnet.common.wire.protocol import Codec, Keys
from rampnet.dashboard.reader import BusReader
from rampnet.dashboard.readonly import ReadOnlySession
from rampnet.dashboard.state import RunState

from .test_state import applied, layout, state

pytestmark = pytest.mark.timeout(60)
KEY = bytes(range(32))
KEYS = Keys()


def _until(check, timeout_s: float = 10.0) -> None:
    end = time.monotonic() + timeout_s
    while not check():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.05)


def test_garbage_is_counted_and_the_reader_goes_on() -> None:
    endpoint = free_tcp_endpoint()
    codec = Codec(KEY)
    host = BusConfig(mode="router", listen=(endpoint,), multicast_scouting=False)
    with host.open() as bus:
        payload = codec.encode(layout())
        queryable = bus.declare_queryable(KEYS.layout, lambda q: q.reply(q.key_expr, payload))
        session = ReadOnlySession(BusConfig(mode="client", connect=(endpoint,),
                                            multicast_scouting=False))  # fmt: skip
        run, lock = RunState(KEYS), threading.Lock()
        reader = BusReader(session, KEYS, codec, run, lock)
        reader.start()
        try:
            _until(lambda: run.layout is not None)
            time.sleep(0.3)
            bus.put(KEYS.state, b"\xff not json")
            bus.put(KEYS.state, Codec(b"another key 0123456789").encode(state(0)))  # forged
            bus.put(KEYS.state, Codec().encode(state(0)))  # unsigned
            bus.put(KEYS.plan, codec.encode(state(0)))  # a state on the plan key
            bus.put(KEYS.applied("M2"), codec.encode(applied(0, "M1")))  # on another's key
            bus.put(KEYS.state, codec.encode(state(0)))
            bus.put(KEYS.applied("M1"), codec.encode(applied(0, "M1")))
            _until(lambda: run.rows.get(0) is not None and "M1" in run.rows[0].applied)
            with lock:
                assert dict(run.bad) == {"malformed": 1, "signature": 2, "type": 1, "meter": 1}
                assert any(a.kind == "bad-messages" for a in run.alarms())
                assert run.header()["scenario"] == "corridor:2"
            assert reader.alive
        finally:
            reader.stop()
            session.close()
            queryable.undeclare()
