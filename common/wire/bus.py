"""Zenoh plumbing shared by every process: session settings, the inbox, the outbox, presence.

Callbacks here do nothing but copy the sample's key and bytes (or a liveliness change) into a
thread-safe queue: no Zenoh call and no blocking work happens inside a callback. Each process's
control loop takes messages from its :class:`Inbox` and decodes them itself.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from rampnet.common.errors import BusError, ConfigError
from rampnet.common.wire.protocol import Codec, Keys, Message

if TYPE_CHECKING:
    import zenoh

    from rampnet.common.wire.faults import FaultInjector

__all__ = [
    "BRIDGE_GRACE_S",
    "BusConfig",
    "Inbox",
    "InboxItem",
    "Outbox",
    "Presence",
    "RejectLog",
    "free_tcp_endpoint",
    "on_the_bus",
]

Mode = Literal["peer", "client", "router"]

#: How long agents and the coordinator wait for a bridge that went away before exiting (s),
#: counted while they are on the bus (:func:`on_the_bus`): a process cut off from every router
#: and peer sees every token vanish, the bridge's with them, and waits for its link instead.
BRIDGE_GRACE_S = 30.0


def on_the_bus(session: zenoh.Session) -> bool:
    """Whether ``session`` is connected to at least one router or peer.

    A process whose link is down sees the bridge's liveliness token go like everyone else's;
    this tells that apart from a bridge that is gone while the bus is there.
    """
    info = session.info
    return bool(list(info.routers_zid()) or list(info.peers_zid()))


def free_tcp_endpoint(host: str = "127.0.0.1") -> str:
    """A ``tcp/<host>:<port>`` endpoint on a port that was free a moment ago."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return f"tcp/{host}:{s.getsockname()[1]}"


@dataclass(frozen=True)
class BusConfig:
    """How a process joins the bus.

    Parameters
    ----------
    mode : {"peer", "client", "router"}
        Zenoh session mode. The default, a peer with multicast scouting, finds the other peers on
        the same machine or LAN by itself; no router needs to run.
    connect, listen : tuple of str
        Zenoh endpoints (e.g. ``tcp/127.0.0.1:7447``) to connect to and listen on.
    multicast_scouting : bool or None
        Discover peers by UDP multicast (off in tests and whenever explicit endpoints suffice);
        None leaves Zenoh's default (on) or the config file's setting.
    prefix : str
        Deployment prefix of every key (see :class:`rampnet.common.wire.protocol.Keys`).
    config_file : Path, optional
        A Zenoh JSON5 configuration (TLS, access control, …) the settings above are applied on
        top of (see ``examples/zenoh/``).
    connect_timeout_s : float, optional
        How long opening the session keeps trying its ``connect`` endpoints (s; Zenoh's
        ``connect/timeout_ms``, retried with Zenoh's back-off); None: Zenoh's default (a client
        tries once). The launcher gives its children its start-up timeout, so a child whose
        handshake a router under a start-up storm refuses tries again instead of exiting.
    """

    mode: Mode = "peer"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    multicast_scouting: bool | None = None
    prefix: str = "rampnet"
    config_file: Path | None = None
    connect_timeout_s: float | None = None

    def __post_init__(self) -> None:
        if self.mode not in ("peer", "client", "router"):
            raise ConfigError(f"bus mode must be peer, client or router, got {self.mode!r}")
        for name in ("connect", "listen"):
            for endpoint in getattr(self, name):
                proto, sep, addr = str(endpoint).partition("/")
                if not sep or not proto or not addr:
                    raise ConfigError(
                        f"{name} endpoint {endpoint!r} is not '<protocol>/<address>', "
                        f"e.g. tcp/127.0.0.1:7447"
                    )
        if self.mode == "client" and not self.connect and self.multicast_scouting is False:
            raise ConfigError("a client with multicast scouting off needs a connect endpoint")
        timeout = self.connect_timeout_s
        if timeout is not None and (isinstance(timeout, bool) or not 0.0 < timeout <= 86400.0):
            raise ConfigError(f"connect_timeout_s must be in (0, 86400] s, got {timeout!r}")
        if self.config_file is not None and not Path(self.config_file).is_file():
            raise ConfigError(f"Zenoh config file {str(self.config_file)!r} does not exist")
        Keys(self.prefix)

    @property
    def keys(self) -> Keys:
        return Keys(self.prefix)

    def zenoh_config(self) -> zenoh.Config:
        import zenoh

        if self.config_file is not None:
            try:
                conf = zenoh.Config.from_file(str(self.config_file))
            except Exception as exc:  # zenoh raises its own ZError
                raise ConfigError(f"Zenoh config file {str(self.config_file)!r}: {exc}") from exc
        else:
            conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(self.mode))
        if self.multicast_scouting is not None:
            conf.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
        if self.connect:
            conf.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        if self.listen:
            conf.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        if self.connect_timeout_s is not None:
            timeout_ms = round(1000 * self.connect_timeout_s)
            conf.insert_json5("connect/timeout_ms", json.dumps(timeout_ms))
        return conf

    def open(self) -> zenoh.Session:
        """Open a Zenoh session (use it as a context manager)."""
        import zenoh

        zenoh.init_log_from_env_or("error")
        try:
            return zenoh.open(self.zenoh_config())
        except Exception as exc:  # zenoh raises its own ZError
            raise BusError(
                f"cannot open a Zenoh session (mode {self.mode}, connect {list(self.connect)}, "
                f"listen {list(self.listen)}): {exc}"
            ) from exc


@dataclass(frozen=True)
class InboxItem:
    """One sample handed from a Zenoh callback to the control loop.

    Attributes
    ----------
    channel : str
        What the subscription was for (e.g. ``measurement``, ``plan``, ``alive``).
    key : str
    payload : bytes
        Message bytes (empty for liveliness changes).
    alive : bool or None
        For liveliness samples: True when the token appeared, False when it went away.
    received : float
        ``time.monotonic()`` at arrival (s).
    """

    channel: str
    key: str
    payload: bytes
    alive: bool | None
    received: float


class Inbox:
    """A FIFO of samples fed by Zenoh callbacks, drained by the control loop."""

    def __init__(self) -> None:
        self._queue: queue.Queue[InboxItem] = queue.Queue()

    def callback(self, channel: str) -> Callable[[Any], None]:
        """A subscriber callback that only enqueues the sample's key and bytes."""

        def on_sample(sample: Any) -> None:
            self._queue.put(
                InboxItem(
                    channel, str(sample.key_expr), sample.payload.to_bytes(), None, time.monotonic()
                )
            )

        return on_sample

    def liveliness_callback(self, channel: str = "alive") -> Callable[[Any], None]:
        """A liveliness-subscriber callback that only enqueues the token's key and change."""
        import zenoh

        def on_change(sample: Any) -> None:
            up = sample.kind == zenoh.SampleKind.PUT
            self._queue.put(InboxItem(channel, str(sample.key_expr), b"", up, time.monotonic()))

        return on_change

    def wake(self, channel: str) -> None:
        """Enqueue an item with no payload on ``channel``: another thread's word to the loop
        draining the inbox (e.g. an agent host stopping one of its agents)."""
        self._queue.put(InboxItem(channel, "", b"", None, time.monotonic()))

    def get(self, timeout: float | None) -> InboxItem | None:
        """The next item, waiting at most ``timeout`` s (None: forever); None on timeout."""
        try:
            return self._queue.get(timeout=None if timeout is None else max(0.0, timeout))
        except queue.Empty:
            return None


@dataclass
class Outbox:
    """Encodes and publishes messages, through a fault injector when one is configured.

    Attributes
    ----------
    sent : Counter
        Messages handed to Zenoh, by type.
    dropped : Counter
        Messages the fault injector dropped, by type.
    """

    session: zenoh.Session
    codec: Codec
    faults: FaultInjector | None = None
    sent: Counter[str] = field(default_factory=Counter)
    dropped: Counter[str] = field(default_factory=Counter)
    _publishers: dict[str, Any] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def _publisher(self, key: str) -> Any:
        with self._lock:
            if key not in self._publishers:
                self._publishers[key] = self.session.declare_publisher(key)
            return self._publishers[key]

    def put(self, key: str, message: Message) -> None:
        """Publish ``message`` on ``key`` (now, later, or never, as the fault injector says)."""
        if self.faults is not None:
            self.faults.stall(message.TYPE, message.k)
        payload = self.codec.encode(message)
        self.put_raw(key, payload, message.TYPE)

    def put_raw(self, key: str, payload: bytes, kind: str = "raw") -> None:
        """Publish bytes as they are (the fault-injection tests use it for garbage)."""
        delay = 0.0
        if self.faults is not None:
            fate = self.faults.fate(kind)
            if fate is None:
                self.dropped[kind] += 1
                return
            delay = fate
        publisher = self._publisher(key)
        if delay > 0:
            timer = threading.Timer(delay, publisher.put, args=(payload,))
            timer.daemon = True
            timer.start()
        else:
            publisher.put(payload)
        self.sent[kind] += 1


class RejectLog:
    """Counts rejected messages by reason and logs them without flooding the log.

    The first ``first`` rejections of each reason are logged, then every ``every``-th, with the
    running count: a process under a flood of garbage stays responsive and its log readable.
    """

    def __init__(self, logger: logging.Logger, who: str, first: int = 20, every: int = 1000):
        self.logger, self.who, self.first, self.every = logger, who, first, every
        self.counts: Counter[str] = Counter()

    def reject(self, reason: str, channel: str, key: str, error: Exception) -> None:
        self.counts[reason] += 1
        n = self.counts[reason]
        if n <= self.first or n % self.every == 0:
            self.logger.warning("%s: rejected %s message on %s (%s #%d): %s", self.who, channel,
                                key, reason, n, error)  # fmt: skip


class Presence:
    """Which liveliness tokens of one role are up, updated from inbox items."""

    def __init__(self, keys: Keys, role: str) -> None:
        self.keys = keys
        self.role = role
        self.up: set[str] = set()

    def update(self, item: InboxItem) -> bool:
        """Apply a liveliness item; True if it was about this role."""
        parsed = self.keys.parse_alive(item.key)
        if parsed is None or parsed[0] != self.role:
            return False
        (self.up.add if item.alive else self.up.discard)(parsed[1])
        return True

    def missing(self, expected: Sequence[str]) -> list[str]:
        """Ids (key chunks) of ``expected`` without a token."""
        return [e for e in expected if e not in self.up]
