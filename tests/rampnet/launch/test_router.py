"""``rampnet router``: a standalone Zenoh router that two clients talk through, and its errors."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time

import pytest

from rampnet.common.errors import ConfigError
from rampnet.common.wire.bus import BusConfig, Inbox, free_tcp_endpoint
from rampnet.launch.router import run_router


def _client(endpoint: str) -> BusConfig:
    return BusConfig(mode="client", connect=(endpoint,), multicast_scouting=False)


def _wait_listening(endpoint: str) -> None:
    host, port = endpoint.removeprefix("tcp/").rsplit(":", 1)
    give_up = time.monotonic() + 20
    while True:
        try:
            socket.create_connection((host, int(port)), timeout=1).close()
            return
        except OSError:
            if time.monotonic() > give_up:
                raise
            time.sleep(0.1)


def test_two_clients_talk_through_the_router_until_it_stops() -> None:
    endpoint = free_tcp_endpoint()
    stop = threading.Event()
    ran: list[float] = []
    router = threading.Thread(
        target=lambda: ran.append(run_router(BusConfig(mode="router", listen=(endpoint,),
                                                       multicast_scouting=False), stop)),
        daemon=True,
    )  # fmt: skip
    router.start()
    _wait_listening(endpoint)
    inbox = Inbox()
    got = None
    with _client(endpoint).open() as sub_session, _client(endpoint).open() as pub_session:
        sub = sub_session.declare_subscriber("rampnet/test", inbox.callback("test"))
        give_up = time.monotonic() + 20
        while got is None and time.monotonic() < give_up:  # until the route is in place
            pub_session.put("rampnet/test", b"through the router")
            got = inbox.get(0.2)
        sub.undeclare()
    stop.set()
    router.join(timeout=10)
    assert got is not None and got.payload == b"through the router"
    assert not router.is_alive() and ran and ran[0] > 0


def test_router_refuses_a_non_router_or_no_listen_endpoint() -> None:
    with pytest.raises(ConfigError, match="mode 'router'"):
        run_router(BusConfig(mode="client", connect=("tcp/127.0.0.1:1",)))
    with pytest.raises(ConfigError, match="listen endpoint"):
        run_router(BusConfig(mode="router"))


def test_router_command_stops_on_sigterm_and_rejects_a_bad_endpoint() -> None:
    endpoint = free_tcp_endpoint()
    proc = subprocess.Popen([sys.executable, "-m", "rampnet.cli", "router", "--listen", endpoint,
                             "--no-multicast"], stdout=subprocess.PIPE, text=True)  # fmt: skip
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == f"router: listening on {endpoint}"
    proc.terminate()
    out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0 and "router: stopped after" in out
    bad = subprocess.run([sys.executable, "-m", "rampnet.cli", "router", "--listen", "7447"],
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert bad.returncode == 2 and "'7447'" in bad.stderr
