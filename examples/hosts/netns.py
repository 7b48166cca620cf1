"""Hosts as Linux network namespaces, joined by veth links to a hub, with real link faults.

Each host is a network namespace with its loopback up and one veth link to a hub namespace,
where the other end sits on a Linux bridge (a switch): the hosts see one another on
``10.77.0.0/24`` and nothing else (not the machine's own network). The faults act on the links,
outside any process: :meth:`Hosts.cut` and :meth:`Hosts.restore` set the hub end of a host's
link down and up (a pulled cable); :meth:`Hosts.limit` puts a token-bucket filter (``tc tbf``)
on both ends of it.

Names are unique per run (``rn-<pid>-<n>-<host>``) so parallel and leftover runs do not clash;
:func:`cleanup_stale` removes the namespaces of runs whose process is gone. :class:`Hosts` is a
context manager whose exit always tears everything down (processes still in its namespaces are
killed, then the namespaces deleted, which deletes their links).

Needs root (CAP_NET_ADMIN) and the ``ip`` and ``tc`` commands.
"""

from __future__ import annotations

import itertools
import os
import re
import shutil
import signal
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass

from rampnet.common.errors import ConfigError, RampnetError

__all__ = ["Hosts", "NamespaceError", "can_make_namespaces", "cleanup_stale"]

_PREFIX = "rn-"
_STALE = re.compile(r"^rn-(?P<pid>\d+)-\d+-")
_HOST = re.compile(r"^[a-z][a-z0-9]{0,9}$")
_COUNTER = itertools.count()


class NamespaceError(RampnetError, RuntimeError):
    """A namespace, link or queueing discipline could not be made or changed."""


def _run(*cmd: str) -> str:
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise NamespaceError(f"{' '.join(cmd)} failed ({done.returncode}): {done.stderr.strip()}")
    return done.stdout


def can_make_namespaces() -> tuple[bool, str]:
    """Whether this process can make network namespaces with veth links, and why not.

    Returns
    -------
    (bool, str)
        True and "" if a trial namespace with a veth link could be made (and was removed);
        else False and the reason (not root, no ``ip``/``tc``, the kernel refused).
    """
    if os.geteuid() != 0:
        return False, f"network namespaces need root (running as uid {os.geteuid()})"
    for tool in ("ip", "tc"):
        if shutil.which(tool) is None:
            return False, f"the {tool!r} command is not installed"
    name = f"{_PREFIX}{os.getpid()}-probe"
    try:
        _run("ip", "netns", "add", name)
        try:
            _run("ip", "-n", name, "link", "add", "p0", "type", "veth", "peer", "name", "p1")
            _run("ip", "-n", name, "link", "add", "b0", "type", "bridge")
        finally:
            subprocess.run(["ip", "netns", "del", name], capture_output=True)
    except NamespaceError as exc:
        return False, f"cannot make a network namespace with veth links: {exc}"
    return True, ""


def _namespace_pids(namespace: str) -> list[int]:
    done = subprocess.run(["ip", "netns", "pids", namespace], capture_output=True, text=True)
    return [int(p) for p in done.stdout.split()] if done.returncode == 0 else []


def _kill_all(namespace: str) -> None:
    """SIGKILL what still runs in ``namespace`` (only namespaces this harness made)."""
    for pid in _namespace_pids(namespace):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def cleanup_stale() -> list[str]:
    """Delete the namespaces left by runs of this harness whose process is gone.

    Returns
    -------
    list of str
        The namespaces deleted.
    """
    done = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True)
    removed = []
    for line in done.stdout.splitlines():
        name = line.split()[0] if line.split() else ""
        m = _STALE.match(name)
        if m and not _alive(int(m.group("pid"))):
            _kill_all(name)
            subprocess.run(["ip", "netns", "del", name], capture_output=True)
            removed.append(name)
    return removed


@dataclass(frozen=True)
class Link:
    """A host's link to the hub.

    Attributes
    ----------
    host : str
    namespace : str
        The host's network namespace.
    address : str
        Its IPv4 address on the hub's subnet.
    hub_end : str
        The veth end on the hub's bridge (in the hub namespace).
    host_end : str
        The veth end inside the host's namespace (``eth0``).
    """

    host: str
    namespace: str
    address: str
    hub_end: str
    host_end: str = "eth0"


class Hosts:
    """Network namespaces, one per host, on one switched subnet.

    Parameters
    ----------
    hosts : sequence of str
        Host names (lower-case letters and digits, at most 10 characters, e.g. ``router``,
        ``bridge``, ``coord``, ``agent1``); each gets ``<subnet>.<i + 1>`` in order.
    subnet : str
        The first three octets of the /24 the hosts share.
    """

    def __init__(self, hosts: Sequence[str], subnet: str = "10.77.0") -> None:
        if not hosts or len(set(hosts)) != len(hosts):
            raise ConfigError(f"hosts must be distinct and at least one, got {list(hosts)!r}")
        bad = [h for h in hosts if not _HOST.fullmatch(h)]
        if bad:
            raise ConfigError(f"host names must be [a-z][a-z0-9]{{0,9}}, got {bad!r}")
        if len(hosts) > 250:
            raise ConfigError(f"at most 250 hosts on a /24, got {len(hosts)}")
        parts = subnet.split(".")
        if len(parts) != 3 or not all(p.isdigit() and 0 <= int(p) <= 255 for p in parts):
            raise ConfigError(f"subnet must be three octets like 10.77.0, got {subnet!r}")
        self.tag = f"{os.getpid()}-{next(_COUNTER)}"
        self.hub = f"{_PREFIX}{self.tag}-hub"
        self.links = {
            h: Link(h, f"{_PREFIX}{self.tag}-{h}", f"{subnet}.{i + 1}", f"v{i}")
            for i, h in enumerate(hosts)
        }
        self.made: list[str] = []

    def namespace(self, host: str) -> str:
        return self._link(host).namespace

    def address(self, host: str) -> str:
        return self._link(host).address

    def exec_prefix(self, host: str) -> list[str]:
        """The command prefix that runs a command on ``host``: ``ip netns exec <namespace>``."""
        return ["ip", "netns", "exec", self.namespace(host)]

    def _link(self, host: str) -> Link:
        try:
            return self.links[host]
        except KeyError:
            raise ConfigError(f"no host {host!r} (hosts: {list(self.links)})") from None

    def create(self) -> Hosts:
        """Make the hub, the hosts and their links (tearing down what was made on failure).

        Raises
        ------
        NamespaceError
            If a namespace, link or address cannot be made.
        """
        try:
            _run("ip", "netns", "add", self.hub)
            self.made.append(self.hub)
            _run("ip", "-n", self.hub, "link", "add", "br0", "type", "bridge")
            _run("ip", "-n", self.hub, "link", "set", "br0", "up")
            for link in self.links.values():
                _run("ip", "netns", "add", link.namespace)
                self.made.append(link.namespace)
                _run("ip", "-n", link.namespace, "link", "set", "lo", "up")
                _run("ip", "-n", self.hub, "link", "add", link.hub_end, "type", "veth", "peer",
                     "name", link.host_end, "netns", link.namespace)  # fmt: skip
                _run("ip", "-n", self.hub, "link", "set", link.hub_end, "master", "br0", "up")
                _run("ip", "-n", link.namespace, "addr", "add", f"{link.address}/24", "dev",
                     link.host_end)  # fmt: skip
                _run("ip", "-n", link.namespace, "link", "set", link.host_end, "up")
        except BaseException:
            self.teardown()
            raise
        return self

    def teardown(self) -> None:
        """Kill what runs in the namespaces, then delete them (and so every link). Idempotent."""
        for namespace in reversed(self.made):
            _kill_all(namespace)
        for namespace in reversed(self.made):
            subprocess.run(["ip", "netns", "del", namespace], capture_output=True)
        self.made.clear()

    def __enter__(self) -> Hosts:
        return self.create()

    def __exit__(self, *exc: object) -> None:
        self.teardown()

    def cut(self, host: str) -> None:
        """Pull ``host``'s cable: its link's hub end goes down (the host sees no carrier)."""
        _run("ip", "-n", self.hub, "link", "set", self._link(host).hub_end, "down")

    def restore(self, host: str) -> None:
        """Plug ``host``'s cable back in."""
        _run("ip", "-n", self.hub, "link", "set", self._link(host).hub_end, "up")

    def link_up(self, host: str) -> bool:
        """Whether ``host``'s link is up at the hub end."""
        out = _run("ip", "-n", self.hub, "-o", "link", "show", self._link(host).hub_end)
        return ",UP" in out or "<UP" in out

    def limit(self, host: str, rate_kbit: float, burst_bytes: int = 1600,
              latency_ms: float = 500.0) -> None:  # fmt: skip
        """Limit ``host``'s link to ``rate_kbit`` kbit/s each way (``tc tbf`` on both ends).

        Parameters
        ----------
        host : str
        rate_kbit : float
            Token rate (kbit/s, 1000 bit/s), > 0.
        burst_bytes : int
            Bucket size (bytes); at least one full frame (1514 bytes), so it passes.
        latency_ms : float
            Longest a packet may wait in the queue before it is dropped (ms).
        """
        if not rate_kbit > 0:
            raise ConfigError(f"rate_kbit must be > 0, got {rate_kbit!r}")
        if burst_bytes < 1514:
            raise ConfigError(f"burst_bytes must hold a frame (>= 1514), got {burst_bytes!r}")
        if not latency_ms > 0:
            raise ConfigError(f"latency_ms must be > 0, got {latency_ms!r}")
        link = self._link(host)
        for namespace, dev in ((self.hub, link.hub_end), (link.namespace, link.host_end)):
            _run("ip", "netns", "exec", namespace, "tc", "qdisc", "replace", "dev", dev, "root",
                 "tbf", "rate", f"{rate_kbit:g}kbit", "burst", str(burst_bytes), "latency",
                 f"{latency_ms:g}ms")  # fmt: skip

    def unlimit(self, host: str) -> None:
        """Remove the limit of :meth:`limit`."""
        link = self._link(host)
        for namespace, dev in ((self.hub, link.hub_end), (link.namespace, link.host_end)):
            subprocess.run(["ip", "netns", "exec", namespace, "tc", "qdisc", "del", "dev", dev,
                            "root"], capture_output=True)  # fmt: skip

    def qdisc(self, host: str) -> str:
        """``tc qdisc show`` of the host's end of its link (with the tbf's counters)."""
        link = self._link(host)
        return _run("ip", "netns", "exec", link.namespace, "tc", "-s", "qdisc", "show", "dev",
                    link.host_end)  # fmt: skip
