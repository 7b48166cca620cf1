"""A fault layer for the bus: drop a share of outgoing messages, delay the others, stall.

``--inject drop=0.3,delay=2s,seed=7`` on any process makes its
:class:`~rampnet.common.wire.bus.Outbox` drop 30 % of what it publishes (chosen by a seeded
generator) and send the rest 2 s late. ``types=plan`` limits the faults to some message types
(``plan``, ``applied``, ``measurement``, ``state``). ``stall=5s,steps=3-6`` makes the process itself
slow: before it sends a message of steps 3..6 it blocks for 5 s, as a process busy that long would,
so whatever it does next is late too (the launcher's ``slow-coordinator`` fault). The fault layer
lives in the outbox, so no process's own loop knows about it.
"""

from __future__ import annotations

import random
import re
import time
from dataclasses import dataclass
from typing import Any

from rampnet.common.errors import ConfigError
from rampnet.common.wire.protocol import MESSAGE_TYPES, OBSERVER_TYPES, EndOfRun, MessageType

__all__ = ["FaultInjector", "FaultSpec"]

_DURATION = re.compile(r"^(\d+(?:\.\d*)?|\.\d+)(ms|s)?$")
_STEPS = re.compile(r"^(-?\d+)(?:-(-?\d+))?$")


def _duration_s(text: str) -> float:
    m = _DURATION.fullmatch(text.strip())
    if not m:
        raise ConfigError(f"fault delay {text!r} is not a duration such as 2s or 500ms")
    value = float(m.group(1))
    return value / 1000.0 if m.group(2) == "ms" else value


def _parse_steps(text: str) -> tuple[int, ...]:
    """Control steps ``K`` or ``K1-K2`` (inclusive) as a tuple.

    Raises
    ------
    ConfigError
        If ``text`` is neither, or the range is empty.
    """
    m = _STEPS.fullmatch(text.strip())
    if m is None:
        raise ConfigError(f"steps {text!r} are not K or K1-K2")
    first = int(m.group(1))
    last = int(m.group(2)) if m.group(2) is not None else first
    if last < first:
        raise ConfigError(f"step range {text!r} is empty")
    return tuple(range(first, last + 1))


@dataclass(frozen=True)
class FaultSpec:
    """Which faults to inject into one process's outgoing messages.

    Parameters
    ----------
    drop : float
        Probability of dropping each message, in [0, 1].
    delay_s : float
        Delay of every message that is not dropped (s, >= 0); the process goes on meanwhile.
    seed : int
        Seed of the drop decisions (so a faulty run is reproducible).
    types : tuple of str
        Message types the faults apply to (empty: all). ``end`` is never dropped nor delayed.
    stall_s : float
        Before sending a message of ``stall_steps`` the process blocks this long (s, >= 0).
    stall_steps : tuple of int
        Control steps ``k`` whose messages stall the process (empty: every step).
    """

    drop: float = 0.0
    delay_s: float = 0.0
    seed: int = 0
    types: tuple[MessageType, ...] = ()
    stall_s: float = 0.0
    stall_steps: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if not 0.0 <= self.drop <= 1.0:
            raise ConfigError(f"fault drop share must be in [0, 1], got {self.drop!r}")
        for name in ("delay_s", "stall_s"):
            value = getattr(self, name)
            if not 0.0 <= value <= 3600.0:
                raise ConfigError(f"fault {name} must be in [0, 3600] s, got {value!r}")
        unknown = [t for t in self.types if t not in MESSAGE_TYPES]
        if unknown:
            raise ConfigError(f"fault types {unknown} unknown; types: {MESSAGE_TYPES}")

    @classmethod
    def parse(cls, text: str) -> FaultSpec:
        """Parse ``drop=0.3,delay=2s,seed=7,types=plan+applied,stall=5s,steps=3-6``."""
        values: dict[str, Any] = {}
        for part in filter(None, (p.strip() for p in text.split(","))):
            name, sep, value = part.partition("=")
            if not sep:
                raise ConfigError(f"fault {part!r} is not name=value (in {text!r})")
            try:
                if name == "drop":
                    values["drop"] = float(value)
                elif name in ("delay", "stall"):
                    values[f"{name}_s"] = _duration_s(value)
                elif name == "seed":
                    values["seed"] = int(value)
                elif name == "types":
                    values["types"] = tuple(t for t in value.split("+") if t)
                elif name == "steps":
                    values["stall_steps"] = _parse_steps(value)
                else:
                    raise ConfigError(f"unknown fault {name!r} in {text!r}; faults: drop, "
                                      f"delay, seed, types, stall, steps")  # fmt: skip
            except ValueError as exc:
                if isinstance(exc, ConfigError):
                    raise
                raise ConfigError(f"fault {part!r}: {value!r} is not a number") from None
        return cls(**values)

    @property
    def active(self) -> bool:
        return self.drop > 0 or self.delay_s > 0 or self.stall_s > 0

    def __str__(self) -> str:
        text = f"drop={self.drop:g},delay={self.delay_s:g}s,seed={self.seed}"
        if self.types:
            text += f",types={'+'.join(self.types)}"
        if self.stall_s:
            text += f",stall={self.stall_s:g}s"
            if self.stall_steps:
                text += f",steps={self.stall_steps[0]}-{self.stall_steps[-1]}"
        return text


class FaultInjector:
    """Decides each outgoing message's fate under a :class:`FaultSpec`."""

    def __init__(self, spec: FaultSpec) -> None:
        self.spec = spec
        self._rng = random.Random(spec.seed)

    def _applies(self, kind: str) -> bool:
        if kind == EndOfRun.TYPE or kind in OBSERVER_TYPES:
            return False
        return not self.spec.types or kind in self.spec.types

    def fate(self, kind: str) -> float | None:
        """None to drop the message, else its delay (s)."""
        spec = self.spec
        if not self._applies(kind):
            return 0.0
        if spec.drop > 0 and self._rng.random() < spec.drop:
            return None
        return spec.delay_s

    def stall(self, kind: str, k: int) -> None:
        """Block the sending process before a message of type ``kind`` for step ``k``."""
        spec = self.spec
        if (
            spec.stall_s > 0
            and self._applies(kind)
            and (not spec.stall_steps or k in spec.stall_steps)
        ):
            time.sleep(spec.stall_s)
