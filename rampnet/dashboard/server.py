"""``rampnet dashboard``: join the bus read-only, serve the page with uvicorn until stopped."""

from __future__ import annotations

import logging
import socket
import threading
import time
from collections.abc import Callable

from rampnet.common.errors import ConfigError
from rampnet.common.wire.protocol import Codec
from rampnet.dashboard.app import build_app
from rampnet.dashboard.config import DashboardConfig
from rampnet.dashboard.reader import BusReader
from rampnet.dashboard.readonly import ReadOnlySession
from rampnet.dashboard.state import RunState

__all__ = ["bind_socket", "serve_dashboard"]

log = logging.getLogger("rampnet.dashboard")


def bind_socket(host: str, port: int) -> socket.socket:
    """A listening TCP socket on ``host:port``.

    Raises
    ------
    ConfigError
        Naming the address, if it cannot be bound (the port in use, an address not of this
        host).
    """
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
        sock.listen(64)
    except OSError as exc:
        sock.close()
        why = "the port is in use" if exc.errno == 98 else exc.strerror or str(exc)
        raise ConfigError(f"dashboard cannot serve on {host}:{port}: {why}") from None
    sock.set_inheritable(True)
    return sock


def serve_dashboard(
    config: DashboardConfig,
    key: bytes | None = None,
    *,
    on_ready: Callable[[str], None] | None = None,
) -> None:
    """Serve the dashboard until stopped (SIGINT, SIGTERM), or ``config.exit_after_end_s``
    after the run ended.

    Parameters
    ----------
    config : DashboardConfig
    key : bytes, optional
        The deployment key, to check the messages' signatures (never shown, never sent).
    on_ready : callable, optional
        Called with the page's URL once the socket listens and the bus is joined.

    Raises
    ------
    ConfigError
        If the address cannot be bound (before the bus is joined).
    BusError
        If the bus cannot be joined.
    """
    import uvicorn

    sock = bind_socket(config.host, config.port)
    session = ReadOnlySession(config.bus)
    lock = threading.Lock()
    state = RunState(config.bus.keys, config.window_steps, config.stale_steps)
    reader = BusReader(session, config.bus.keys, Codec(key), state, lock)
    reader.start()
    app = build_app(state, lock)
    server = uvicorn.Server(
        uvicorn.Config(app, log_level="warning", lifespan="off", timeout_graceful_shutdown=1)
    )
    if config.exit_after_end_s is not None:
        linger = config.exit_after_end_s

        def watch() -> None:
            while not server.should_exit:
                ended = reader.ended_at
                if ended is not None and time.monotonic() - ended >= linger:
                    log.info("dashboard: the run ended %.0f s ago, stopping", linger)
                    server.should_exit = True
                time.sleep(0.2)

        threading.Thread(target=watch, name="dashboard-linger", daemon=True).start()
    host = f"[{config.host}]" if ":" in config.host else config.host
    url = f"http://{host}:{config.port}/"
    print(f"dashboard: serving {url} (read-only; bus {list(config.bus.connect) or 'scouting'},"
          f" prefix {config.bus.prefix})", flush=True)  # fmt: skip
    if on_ready is not None:
        on_ready(url)
    try:
        server.run(sockets=[sock])
    finally:
        reader.stop()
        session.close()
        sock.close()
