"""The bus settings: a client that keeps trying its router for ``connect_timeout_s`` (no SUMO)."""

from __future__ import annotations

import threading
import time

import pytest

from rampnet.common.errors import BusError, ConfigError
from rampnet.common.wire.bus import BusConfig, free_tcp_endpoint


def test_a_client_with_a_connect_timeout_waits_for_its_router() -> None:
    endpoint = free_tcp_endpoint()
    client = BusConfig(mode="client", connect=(endpoint,), multicast_scouting=False,
                       connect_timeout_s=30.0)  # fmt: skip
    opened: list[float] = []

    def join() -> None:
        with client.open():
            opened.append(time.monotonic())

    started = time.monotonic()
    thread = threading.Thread(target=join)
    thread.start()
    time.sleep(1.5)  # no router yet: the client retries
    assert not opened
    with BusConfig(mode="router", listen=(endpoint,), multicast_scouting=False).open():
        thread.join(timeout=30.0)
    assert opened and opened[0] - started >= 1.5


def test_without_one_a_client_gives_up_at_once_and_the_value_is_checked() -> None:
    endpoint = free_tcp_endpoint()
    started = time.monotonic()
    with pytest.raises(BusError, match="cannot open a Zenoh session"):
        BusConfig(mode="client", connect=(endpoint,), multicast_scouting=False).open()
    assert time.monotonic() - started < 5.0
    for bad in (0.0, -1.0, 1e9, True):
        with pytest.raises(ConfigError, match="connect_timeout_s"):
            BusConfig(mode="client", connect=(endpoint,), connect_timeout_s=bad)
