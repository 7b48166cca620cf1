"""A small userspace TCP proxy that delays, jitters and loses what passes through it.

Run it in one namespace between a client in another and its server (the kernel here has no
``netem``)::

    ip netns exec rn-…-router python examples/hosts/tcp_proxy.py \\
        --listen 10.77.0.1:7448 --target 10.77.0.1:7447 --delay 0.3 --jitter 0.2 --loss 0.05

Every chunk read from either side is forwarded after ``delay`` ± ``jitter`` seconds (uniform),
but never before the chunk ahead of it on the same connection: TCP does not reorder, so jitter
shows as uneven gaps, not reordering. Loss on a TCP path does not lose bytes; the sender
retransmits the segment after its retransmission timeout and everything behind it waits (head
of line). So a lost chunk (probability ``loss``) is held ``rto`` seconds longer (Linux's minimum
RTO, 0.2 s, by default), doubling for each further loss in a row, as TCP backs off. The proxy's
counters (connections, chunks, bytes, losses, mean and largest hold) go to ``--stats`` as JSON
when it ends (SIGTERM or SIGINT).
"""

from __future__ import annotations

import argparse
import json
import random
import signal
import socket
import sys
import threading
import time
from collections import deque
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import FrameType

__all__ = ["ProxyConfig", "ProxyStats", "TcpProxy"]


@dataclass(frozen=True)
class ProxyConfig:
    """What the proxy does to the bytes it forwards.

    Parameters
    ----------
    listen : (str, int)
        Address and port to accept connections on.
    target : (str, int)
        Where to forward each connection.
    delay_s : float
        One-way delay added to every chunk, each direction (s).
    jitter_s : float
        Half-width of the uniform jitter around ``delay_s`` (s); at most ``delay_s``.
    loss : float
        Probability that a chunk is lost and has to wait for a retransmission, in [0, 1).
    rto_s : float
        Retransmission timeout of the first loss in a row (s); doubles for each further one.
    seed : int
        Seed of the delay and loss draws.
    """

    listen: tuple[str, int]
    target: tuple[str, int]
    delay_s: float = 0.0
    jitter_s: float = 0.0
    loss: float = 0.0
    rto_s: float = 0.2
    seed: int = 1

    def __post_init__(self) -> None:
        for name in ("delay_s", "jitter_s", "rto_s"):
            value = getattr(self, name)
            if not 0.0 <= value <= 60.0:
                raise ValueError(f"{name} must be in [0, 60] s, got {value!r}")
        if self.jitter_s > self.delay_s:
            raise ValueError(f"jitter_s ({self.jitter_s}) must not exceed delay_s "
                             f"({self.delay_s})")  # fmt: skip
        if not 0.0 <= self.loss < 1.0:
            raise ValueError(f"loss must be in [0, 1), got {self.loss!r}")
        for name in ("listen", "target"):
            host, port = getattr(self, name)
            if not host or not 0 <= int(port) <= 65535:
                raise ValueError(f"{name} must be (host, port), got {getattr(self, name)!r}")


@dataclass
class ProxyStats:
    """Counters of a proxy run."""

    connections: int = 0
    chunks: int = 0
    bytes: int = 0
    losses: int = 0
    hold_s_total: float = 0.0
    hold_s_max: float = 0.0
    errors: list[str] = field(default_factory=list)


class _Pump:
    """One direction of one connection: a reader that stamps each chunk with its release time
    and a writer that sends it then."""

    def __init__(self, proxy: TcpProxy, src: socket.socket, dst: socket.socket) -> None:
        self.proxy, self.src, self.dst = proxy, src, dst
        self.queue: deque[tuple[float, bytes]] = deque()
        self.cv = threading.Condition()
        self.closed = False
        self.last_release = 0.0
        self.losses_in_row = 0

    def start(self) -> None:
        threading.Thread(target=self._read, daemon=True).start()
        threading.Thread(target=self._write, daemon=True).start()

    def _hold(self) -> tuple[float, bool]:
        cfg, rng = self.proxy.config, self.proxy.rng
        with self.proxy.lock:
            hold = cfg.delay_s + (rng.uniform(-cfg.jitter_s, cfg.jitter_s) if cfg.jitter_s else 0)
            lost = cfg.loss > 0 and rng.random() < cfg.loss
        if lost:
            hold += cfg.rto_s * 2**self.losses_in_row
            self.losses_in_row += 1
        else:
            self.losses_in_row = 0
        return max(0.0, hold), lost

    def _read(self) -> None:
        stats = self.proxy.stats
        while True:
            try:
                data = self.src.recv(65536)
            except OSError:
                data = b""
            now = time.monotonic()
            with self.cv:
                if not data:
                    self.closed = True
                    self.cv.notify()
                    return
                hold, lost = self._hold()
                release = max(self.last_release, now + hold)
                self.last_release = release
                self.queue.append((release, data))
                self.cv.notify()
            with self.proxy.lock:
                stats.chunks += 1
                stats.bytes += len(data)
                stats.losses += int(lost)
                stats.hold_s_total += release - now
                stats.hold_s_max = max(stats.hold_s_max, release - now)

    def _write(self) -> None:
        while True:
            with self.cv:
                while not self.queue and not self.closed:
                    self.cv.wait()
                if not self.queue:
                    break
                release, data = self.queue[0]
            wait = release - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            with self.cv:
                self.queue.popleft()
            try:
                self.dst.sendall(data)
            except OSError:
                break
        for sock in (self.dst, self.src):  # one side ended: end the other
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass


class TcpProxy:
    """Accepts connections on ``config.listen`` and forwards each to ``config.target`` with
    delay, jitter and retransmission stalls (see the module docstring)."""

    def __init__(self, config: ProxyConfig) -> None:
        self.config = config
        self.rng = random.Random(config.seed)
        self.lock = threading.Lock()
        self.stats = ProxyStats()
        self.server = socket.create_server(config.listen, reuse_port=False)
        self.server.settimeout(0.5)

    @property
    def port(self) -> int:
        return int(self.server.getsockname()[1])

    def serve(self, stop: threading.Event) -> ProxyStats:
        """Accept and forward until ``stop`` is set; the counters."""
        while not stop.is_set():
            try:
                client, _ = self.server.accept()
            except TimeoutError:
                continue
            except OSError as exc:
                self.stats.errors.append(f"accept: {exc}")
                continue
            try:
                upstream = socket.create_connection(self.config.target, timeout=5.0)
            except OSError as exc:
                self.stats.errors.append(f"connect {self.config.target}: {exc}")
                client.close()
                continue
            upstream.settimeout(None)
            for sock in (client, upstream):
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self.lock:
                self.stats.connections += 1
            _Pump(self, client, upstream).start()
            _Pump(self, upstream, client).start()
        self.server.close()
        return self.stats


def _address(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit():
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return host, int(port)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--listen", type=_address, required=True, help="HOST:PORT to accept on")
    parser.add_argument("--target", type=_address, required=True, help="HOST:PORT to forward to")
    parser.add_argument("--delay", type=float, default=0.0, help="one-way delay (s)")
    parser.add_argument("--jitter", type=float, default=0.0, help="± uniform jitter (s)")
    parser.add_argument("--loss", type=float, default=0.0, help="chunk loss probability")
    parser.add_argument("--rto", type=float, default=0.2, help="retransmission timeout (s)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--stats", type=Path, help="write the counters here (JSON) at the end")
    args = parser.parse_args(argv)
    try:
        config = ProxyConfig(args.listen, args.target, args.delay, args.jitter, args.loss,
                             args.rto, args.seed)  # fmt: skip
    except ValueError as exc:
        parser.error(str(exc))
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    proxy = TcpProxy(config)
    target = f"{config.target[0]}:{config.target[1]}"
    print(f"proxy: {config.listen[0]}:{proxy.port} -> {target}, delay {config.delay_s} s "
          f"± {config.jitter_s} s, loss {config.loss}", flush=True)  # fmt: skip
    stats = proxy.serve(stop)
    if args.stats is not None:
        args.stats.write_text(json.dumps(asdict(stats), indent=1) + "\n")
    print(f"proxy: {json.dumps(asdict(stats))}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
