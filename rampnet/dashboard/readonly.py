"""The dashboard's Zenoh session, read-only by construction.

Two guarantees, one inside the other:

* Zenoh's own access control on the session (:data:`READ_ONLY_ACL`): every ``put``, ``delete``,
  ``reply``, queryable and liveliness token the session would send out on any link is denied at
  egress, so even a put made through the raw session never leaves the process (a test checks
  that a subscriber in another process sees none). Subscribing, liveliness subscriptions and
  queries (the bridge's layout) stay allowed.
* :class:`ReadOnlySession` exposes no way to publish at all: subscribe, watch liveliness, ask.

On a deployment with access control on its router (``examples/zenoh/router-tls-acl.json5``) the
dashboard's certificate should also be given no ``put`` rule there: three independent locks.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from rampnet.common.errors import BusError
from rampnet.common.wire.bus import BusConfig

if TYPE_CHECKING:
    import zenoh

__all__ = ["DENIED_MESSAGES", "READ_ONLY_ACL", "ReadOnlySession", "readonly_zenoh_config"]

#: What the dashboard's session may never send out (Zenoh ACL message kinds).
DENIED_MESSAGES = ("put", "delete", "reply", "declare_queryable", "liveliness_token")
#: Every link protocol Zenoh has; the subject of the deny rule is any link.
_LINKS = ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream")

READ_ONLY_ACL: dict[str, Any] = {
    "enabled": True,
    "default_permission": "allow",
    "rules": [
        {
            "id": "rampnet dashboard: read only",
            "permission": "deny",
            "flows": ["egress"],
            "messages": list(DENIED_MESSAGES),
            "key_exprs": ["**"],
        }
    ],
    "subjects": [{"id": "every link", "link_protocols": list(_LINKS)}],
    "policies": [{"rules": ["rampnet dashboard: read only"], "subjects": ["every link"]}],
}


def readonly_zenoh_config(bus: BusConfig) -> zenoh.Config:
    """``bus``'s Zenoh config (endpoints, TLS file) with :data:`READ_ONLY_ACL` on top.

    Parameters
    ----------
    bus : BusConfig

    Returns
    -------
    zenoh.Config
        Whatever access control the config file had is replaced by the read-only one.
    """
    conf = bus.zenoh_config()
    conf.insert_json5("access_control", json.dumps(READ_ONLY_ACL))
    return conf


class ReadOnlySession:
    """A Zenoh session that can only listen and ask.

    Parameters
    ----------
    bus : BusConfig
        How to join the bus.

    Raises
    ------
    BusError
        If the session cannot be opened (naming the endpoints and Zenoh's error).
    """

    def __init__(self, bus: BusConfig) -> None:
        import zenoh

        zenoh.init_log_from_env_or("error")
        self.bus = bus
        try:
            self._session = zenoh.open(readonly_zenoh_config(bus))
        except Exception as exc:  # zenoh raises its own ZError
            raise BusError(
                f"dashboard: cannot open a Zenoh session (mode {bus.mode}, connect "
                f"{list(bus.connect)}, listen {list(bus.listen)}): {exc}"
            ) from exc
        self._handles: list[Any] = []

    def subscribe(self, key: str, callback: Callable[[Any], None]) -> None:
        """Call ``callback`` with every sample put on ``key`` (a key expression)."""
        self._handles.append(self._session.declare_subscriber(key, callback))

    def watch_liveliness(self, key: str, callback: Callable[[Any], None]) -> None:
        """Call ``callback`` with every liveliness change under ``key``, present tokens first."""
        liveliness = self._session.liveliness()
        self._handles.append(liveliness.declare_subscriber(key, callback, history=True))

    def ask(self, key: str, timeout_s: float) -> list[bytes]:
        """The payloads of the replies to a query on ``key``, waiting at most ``timeout_s`` (s)."""
        payloads = []
        for reply in self._session.get(key, timeout=timeout_s):
            if reply.ok is not None:
                payloads.append(reply.ok.payload.to_bytes())
        return payloads

    def on_the_bus(self) -> bool:
        """Whether the session is connected to at least one router or peer."""
        info = self._session.info
        return bool(list(info.routers_zid()) or list(info.peers_zid()))

    def close(self) -> None:
        """Undeclare every subscription and close the session."""
        for handle in self._handles:
            handle.undeclare()
        self._handles.clear()
        self._session.close()

    @property
    def raw_for_tests(self) -> zenoh.Session:
        """The Zenoh session itself, for the test that shows Zenoh refuses its puts."""
        return self._session
