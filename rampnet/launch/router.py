"""``rampnet router``: a Zenoh router on its own, for deployments where the processes run on
several hosts and no ``zenohd`` is installed.

It opens one Zenoh session in router mode on the given endpoints and does nothing else: it only
routes the bridge's, the agents' and the coordinator's messages (and their liveliness tokens)
between the clients connected to it. It runs until SIGTERM or SIGINT. Started again after a
crash (on the same endpoints), the clients reconnect to it by themselves (Zenoh retries its
``connect`` endpoints) and declare their subscriptions and tokens anew, so a run goes on.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from types import FrameType

from rampnet.common.errors import ConfigError
from rampnet.common.wire.bus import BusConfig

__all__ = ["run_router"]

log = logging.getLogger("rampnet.launch.router")


def run_router(bus: BusConfig, stop: threading.Event | None = None) -> float:
    """Route the bus until ``stop`` is set or SIGTERM / SIGINT arrives.

    Parameters
    ----------
    bus : BusConfig
        Must be in router mode and listen on at least one endpoint (e.g.
        ``tcp/10.77.0.1:7447``).
    stop : threading.Event, optional
        Set it to end the router (default: a fresh event, set by SIGTERM and SIGINT when called
        from the main thread).

    Returns
    -------
    float
        How long the router ran (wall s).

    Raises
    ------
    ConfigError
        If ``bus`` is not a listening router.
    BusError
        If the session cannot be opened (e.g. the address is not on this host, the port is
        taken).
    """
    if bus.mode != "router":
        raise ConfigError(f"rampnet router needs bus mode 'router', got {bus.mode!r}")
    if not bus.listen:
        raise ConfigError("rampnet router needs a listen endpoint, e.g. tcp/0.0.0.0:7447")
    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():

        def on_signal(signum: int, frame: FrameType | None) -> None:
            stop.set()

        signal.signal(signal.SIGTERM, on_signal)
        signal.signal(signal.SIGINT, on_signal)
    started = time.monotonic()
    with bus.open():
        log.info("router up on %s", ", ".join(bus.listen))
        print(f"router: listening on {', '.join(bus.listen)}", flush=True)
        while not stop.wait(0.5):
            pass
    ran_s = time.monotonic() - started
    log.info("router stopped after %.1f s", ran_s)
    return ran_s
