"""The fault cases of the several-hosts harness: what is done to which link, at which steps."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from rampnet.common.errors import ConfigError

__all__ = ["Case", "default_cases"]

Kind = Literal["none", "cut", "limit", "proxy", "router"]


@dataclass(frozen=True)
class Case:
    """One run of the matrix.

    Attributes
    ----------
    name : str
    kind : {"none", "cut", "limit", "proxy", "router"}
        No fault; a link cut (``ip link set … down``, then ``up``); a bandwidth limit (``tc
        tbf``); the host's bus connection through the delaying, lossy proxy; the router killed
        (SIGKILL) and started again.
    host : str
        The host whose link is faulted (``coord``, ``agent1`` …; ``router`` for a restart).
    start, end : int
        Control steps: the fault begins when the bridge records step ``start`` and ends when it
        records step ``end`` (a proxy is in place for the whole run).
    rate_kbit : float
        ``limit``: the link's rate each way (kbit/s).
    delay_s, jitter_s, loss : float
        ``proxy``: one-way delay (s), its ± uniform jitter (s), loss probability per chunk.
    down_s : float
        ``router``: how long the router stays down (wall s).
    """

    name: str
    kind: Kind
    host: str = ""
    start: int = 0
    end: int = 0
    rate_kbit: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    loss: float = 0.0
    down_s: float = 0.0

    def __post_init__(self) -> None:
        if self.kind != "none" and not self.host:
            raise ConfigError(f"case {self.name!r}: a {self.kind} fault needs a host")
        if self.kind in ("cut", "limit") and not 0 <= self.start < self.end:
            raise ConfigError(f"case {self.name!r}: steps {self.start}-{self.end} are no window")
        if self.kind == "limit" and not self.rate_kbit > 0:
            raise ConfigError(f"case {self.name!r}: rate_kbit must be > 0, got {self.rate_kbit}")
        if self.kind == "router" and not self.down_s >= 0:
            raise ConfigError(f"case {self.name!r}: down_s must be >= 0, got {self.down_s}")

    @property
    def slug(self) -> str:
        keep = [c if c.isalnum() else "_" for c in self.name.lower()]
        return "_".join(part for part in "".join(keep).split("_") if part)

    def describe(self) -> str:
        """One line for the tables."""
        window = f"steps {self.start}-{self.end}"
        if self.kind == "cut":
            return f"{self.host} link down at step {self.start}, up at step {self.end}"
        if self.kind == "limit":
            return f"{self.host} link tbf {self.rate_kbit:g} kbit/s each way, {window}"
        if self.kind == "proxy":
            return (f"{self.host} via proxy: delay {self.delay_s:g} s ± {self.jitter_s:g} s, "
                    f"loss {100 * self.loss:g} % (RTO stalls)")  # fmt: skip
        if self.kind == "router":
            return f"router SIGKILL at step {self.start}, up again {self.down_s:g} s later"
        return "none"


def default_cases(steps: int, agent: str = "agent1") -> list[Case]:
    """The matrix for a run of ``steps`` control steps: the fault-free run first (the baseline),
    then each fault over about the middle third of the run.

    Raises
    ------
    ConfigError
        If the run is too short for a fault window (fewer than 8 steps).
    """
    if steps < 8:
        raise ConfigError(f"the harness needs a run of at least 8 steps, got {steps}")
    a, b = steps // 4, steps // 4 + max(4, steps // 3)
    return [
        Case("fault-free", "none"),
        Case("coordinator link cut", "cut", "coord", a, b),
        Case("agent link cut", "cut", agent, a, b),
        Case("coordinator link 4 kbit/s", "limit", "coord", a, b, rate_kbit=4.0),
        Case("coordinator link 1 kbit/s", "limit", "coord", a, b, rate_kbit=1.0),
        Case("agent link 1 kbit/s", "limit", agent, a, b, rate_kbit=1.0),
        Case(
            "agent via proxy: 0.3 s ± 0.2 s, 5 % loss",
            "proxy",
            agent,
            delay_s=0.3,
            jitter_s=0.2,
            loss=0.05,
        ),  # fmt: skip
        Case("agent via proxy: 1.6 s ± 0.2 s", "proxy", agent, delay_s=1.6, jitter_s=0.2),
        Case(
            "coordinator via proxy: 0.6 s ± 0.3 s, 5 % loss",
            "proxy",
            "coord",
            delay_s=0.6,
            jitter_s=0.3,
            loss=0.05,
        ),  # fmt: skip
        Case("router restart", "router", "router", a, a, down_s=2.0),
    ]
