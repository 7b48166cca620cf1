"""What ``rampnet launch --inject`` does to a run: bus faults per role and process events.

Each ``--inject`` value is one of

* a bus fault, ``[ROLE:]drop=P,delay=D[,seed=S][,types=T+T]``: what processes of ROLE
  (``coordinator`` by default, ``agent``, ``bridge``) publish is dropped with probability P and
  delayed by D (see :mod:`rampnet.common.wire.faults`);
* a process event at a control step, ``ACTION@K``: ``kill-coordinator@5`` (SIGKILL),
  ``restart-coordinator@8`` (same state folder: it resumes), ``kill-agent:M1@3``,
  ``restart-agent:M1@6``, ``kill-bridge@4``;
* a slow coordinator, ``slow-coordinator:S@K1-K2``: every plan of steps K1..K2 leaves S seconds
  after its solve (past the agents' deadline when S exceeds their plan timeout); the coordinator
  is blocked meanwhile. Its fault layer stalls (:class:`~rampnet.common.wire.faults.FaultSpec`
  ``stall_s``), not its own loop.

With ``--agents-per-process N`` > 1 (agent hosts) an agent is no process of its own: its host
carries out ``kill-agent:M@K`` by stopping that agent alone, as its death (no answer to the open
step, no stats file, its Zenoh session closed and so its token gone: the bridge holds its rate),
and ``restart-agent:M@K`` by starting it again in the same host from its config file, with a new
session and a fresh state (see :mod:`rampnet.agents.agent_host`). The other agents of the host
run on; bus faults (``agent:drop=…``) apply to each hosted agent's own fault layer as to a
process's.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from typing import Literal, cast, get_args

from rampnet.common.errors import ConfigError
from rampnet.common.wire.faults import FaultSpec

__all__ = ["FaultPlan", "ProcessEvent", "Role"]

#: The launcher's child processes, by role.
Role = Literal["coordinator", "agent", "bridge"]
_ROLES: tuple[Role, ...] = get_args(Role)
Action = Literal["kill", "restart"]
_EVENT = re.compile(r"^(kill|restart)-(coordinator|bridge|agent:(?P<meter>.+))@(?P<k>-?\d+)$")
_SLOW = re.compile(r"^slow-coordinator:(?P<s>\d+(?:\.\d*)?)s?@(?P<a>-?\d+)(?:-(?P<b>-?\d+))?$")


@dataclass(frozen=True)
class ProcessEvent:
    """Kill (SIGKILL) or restart a process when the bridge publishes step ``k``.

    Attributes
    ----------
    action : {"kill", "restart"}
    target : str
        ``coordinator``, ``bridge`` or ``agent:<meter id>`` (the launcher's child names).
    k : int
    """

    action: Action
    target: str
    k: int

    def __str__(self) -> str:
        return f"{self.action}-{self.target}@{self.k}"


@dataclass(frozen=True)
class FaultPlan:
    """Every fault of one run.

    Attributes
    ----------
    bus : tuple of (role, FaultSpec)
    events : tuple of ProcessEvent
    slow_s : float
        Coordinator's extra delay per plan (s) on ``slow_steps``.
    slow_steps : tuple of int
    """

    bus: tuple[tuple[Role, FaultSpec], ...] = ()
    events: tuple[ProcessEvent, ...] = ()
    slow_s: float = 0.0
    slow_steps: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        roles = [role for role, _ in self.bus]
        twice = sorted({r for r in roles if roles.count(r) > 1})
        if twice:
            raise ConfigError(f"more than one bus fault for {twice}: give each role one "
                              f"(drop=P,delay=D together)")  # fmt: skip

    @property
    def empty(self) -> bool:
        return not (self.bus or self.events or self.slow_s)

    def for_role(self, role: Role) -> FaultSpec | None:
        """The fault layer of a process of ``role``: its bus fault, with the slow coordinator's
        stall for the coordinator; None without faults."""
        spec = next((s for r, s in self.bus if r == role), None)
        if role == "coordinator" and self.slow_s > 0:
            spec = dataclasses.replace(spec or FaultSpec(), stall_s=self.slow_s,
                                       stall_steps=self.slow_steps)  # fmt: skip
        return spec

    @classmethod
    def parse(cls, items: list[str] | tuple[str, ...], meter_ids: tuple[str, ...]) -> FaultPlan:
        """Parse ``--inject`` values (see the module docstring) for a scenario's meters."""
        bus: list[tuple[Role, FaultSpec]] = []
        events: list[ProcessEvent] = []
        slow_s = 0.0
        slow_steps: tuple[int, ...] = ()
        for text in items:
            text = text.strip()
            if m := _EVENT.fullmatch(text):
                target = m.group(2)
                if m.group("meter") is not None and m.group("meter") not in meter_ids:
                    raise ConfigError(f"fault {text!r}: no meter {m.group('meter')!r} "
                                      f"(meters: {list(meter_ids)})")  # fmt: skip
                action = cast(Action, m.group(1))  # the pattern admits only these
                events.append(ProcessEvent(action, target, int(m.group("k"))))
            elif m := _SLOW.fullmatch(text):
                a = int(m.group("a"))
                b = int(m.group("b")) if m.group("b") is not None else a
                if b < a:
                    raise ConfigError(f"fault {text!r}: step range {a}-{b} is empty")
                slow_s, slow_steps = float(m.group("s")), tuple(range(a, b + 1))
            elif "=" in text:
                head, sep, rest = text.partition(":")
                role = next((r for r in _ROLES if sep and head == r), None)
                if role is None:
                    role, rest = "coordinator", text
                bus.append((role, FaultSpec.parse(rest)))
            else:
                raise ConfigError(
                    f"fault {text!r} is none of: [ROLE:]drop=P,delay=D; "
                    f"kill-|restart-coordinator|bridge|agent:ID@K; slow-coordinator:S@K1-K2"
                )
        return cls(tuple(bus), tuple(events), slow_s, slow_steps)

    def describe(self) -> list[str]:
        """One line per fault, for reports."""
        lines = [f"{role}: {spec}" for role, spec in self.bus]
        lines += [str(e) for e in self.events]
        if self.slow_s:
            steps = self.slow_steps
            lines.append(f"slow-coordinator:{self.slow_s:g}s@{steps[0]}-{steps[-1]}")
        return lines
