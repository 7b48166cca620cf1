"""The settings of ``rampnet dashboard``: where it joins the bus, where it serves the page."""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass, field

from rampnet.common.errors import ConfigError
from rampnet.common.wire.bus import BusConfig

__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "DashboardConfig", "parse_bind"]

#: The page is served on the loopback interface unless told otherwise.
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765


def parse_bind(text: str) -> tuple[str, int]:
    """``[HOST:]PORT`` as ``(host, port)`` (host 127.0.0.1 when only a port is given).

    Parameters
    ----------
    text : str
        ``8765``, ``127.0.0.1:8765``, ``0.0.0.0:8765`` or ``[::1]:8765``.

    Raises
    ------
    ConfigError
        Naming the value, if it is not of that form or the port is outside 1–65535.
    """
    raw = str(text).strip()
    host, sep, port_text = raw.rpartition(":")
    if not sep:
        host, port_text = DEFAULT_HOST, raw
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    if not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
        raise ConfigError(
            f"dashboard address {text!r} is not [HOST:]PORT with a port in 1-65535, "
            f"e.g. 8765 or 127.0.0.1:8765"
        )
    if not host:
        raise ConfigError(f"dashboard address {text!r} has an empty host")
    return host, int(port_text)


@dataclass(frozen=True)
class DashboardConfig:
    """Settings of the dashboard.

    Parameters
    ----------
    bus : BusConfig
        How it joins the bus (endpoints, TLS config file, prefix); its session is read-only
        whatever the config says (:mod:`rampnet.dashboard.readonly`).
    host : str
        Interface the page is served on (default: loopback only).
    port : int
        TCP port of the page.
    window_steps : int
        Steps the plan latency's p50/p99 are taken over.
    stale_steps : int
        An agent whose last applied rate is this many steps behind the bridge is stale.
    exit_after_end_s : float or None
        Stop serving this long (s) after the run ended (the bridge's end of run, or its
        liveliness token gone); None: serve until stopped (Ctrl-C, SIGTERM).
    """

    bus: BusConfig = field(default_factory=BusConfig)
    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    window_steps: int = 20
    stale_steps: int = 2
    exit_after_end_s: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.bus, BusConfig):
            raise ConfigError(f"dashboard bus must be a BusConfig, got {self.bus!r}")
        if not isinstance(self.host, str) or not self.host:
            raise ConfigError(f"dashboard host must be a host name or address, got {self.host!r}")
        try:
            ipaddress.ip_address(self.host)
        except ValueError:
            if not all(part.isalnum() or "-" in part for part in self.host.split(".")):
                raise ConfigError(f"dashboard host {self.host!r} is not an address") from None
        if isinstance(self.port, bool) or not isinstance(self.port, int):
            raise ConfigError(f"dashboard port must be an integer, got {self.port!r}")
        if not 1 <= self.port <= 65535:
            raise ConfigError(f"dashboard port {self.port} is outside 1-65535")
        for name in ("window_steps", "stale_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"dashboard {name} must be a positive integer, got {value!r}")
        end = self.exit_after_end_s
        if end is not None and (isinstance(end, bool) or not 0 <= end <= 3600):
            raise ConfigError(f"dashboard exit_after_end_s must be in [0, 3600] s, got {end!r}")
