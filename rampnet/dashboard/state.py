"""What the dashboard knows of a run: every message folded into per-step rows, with history.

:class:`RunState` takes decoded messages and liveliness changes (from
:mod:`rampnet.dashboard.reader`) and keeps, per control step ``k``, the bridge's network state,
the coordinator's plan and when it came, and each agent's applied rate and its source. A meter
that has no applied rate for step ``k`` when the bridge's state for a later step arrives is
shown as ``hold`` (the bridge held its last rate). From the rows and the presence of every
process it derives the figures and alarms the page shows (:meth:`RunState.live`).

Nothing here reads the bus or a clock of its own: times are handed in (``time.monotonic()``
seconds), so the folding is tested with messages made in the test.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from rampnet.common.wire.protocol import (
    PLAN_SOURCES,
    Applied,
    CoordinatorStatus,
    EndOfRun,
    Keys,
    Layout,
    NetworkState,
    Plan,
)

__all__ = ["Alarm", "RunState", "StepRow", "percentile"]


def percentile(values: list[float], q: float) -> float | None:
    """The ``q``-th percentile (0–100, linear interpolation) of ``values``; None if empty."""
    if not values:
        return None
    ordered = sorted(values)
    pos = (len(ordered) - 1) * q / 100.0
    lo, hi = math.floor(pos), math.ceil(pos)
    return ordered[lo] + (ordered[hi] - ordered[lo]) * (pos - lo)


@dataclass(frozen=True)
class Alarm:
    """One alarm on the page.

    Attributes
    ----------
    kind : str
        ``coordinator-gone``, ``coordinator-silent``, ``agent-stale``, ``agent-holding``,
        ``plan-refused``, ``bridge-stopped``, ``bad-messages``.
    subject : str
        What it is about (a meter id, ``coordinator``, ``bridge``, ``bus``).
    text : str
        The sentence the page shows.
    """

    kind: str
    subject: str
    text: str


@dataclass
class StepRow:
    """Everything seen about control step ``k``.

    Attributes
    ----------
    k : int
    version : int
        The state's change counter when this row last changed (for incremental updates).
    state : NetworkState or None
    state_at : float or None
        When the state arrived (monotonic s).
    plan : Plan or None
    plan_latency_s : float or None
        From the state's arrival to the plan's, as seen here (s).
    applied : dict of str to Applied
    sources : dict of str to str
        Per meter: the applied message's source, or ``hold`` once a later state came without
        one.
    """

    k: int
    version: int
    state: NetworkState | None = None
    state_at: float | None = None
    plan: Plan | None = None
    plan_latency_s: float | None = None
    applied: dict[str, Applied] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)

    def to_json(self, meter_ids: tuple[str, ...]) -> dict[str, Any]:
        """The row as the page reads it (plain JSON; per-meter lists in ``meter_ids`` order)."""
        s = self.state
        plan = self.plan
        return {
            "k": self.k,
            "t_s": s.t_s if s is not None else None,
            "occupancy_pct": list(s.occupancy_pct) if s else None,
            "flow_veh_h": list(s.flow_veh_h) if s else None,
            "queue_veh": list(s.queue_veh) if s else None,
            "backlog_veh": list(s.backlog_veh) if s else None,
            "served_veh_h": list(s.served_veh_h) if s else None,
            "rate_in_interval_veh_h": list(s.rate_veh_h) if s else None,
            "plan": None
            if plan is None
            else {"status": plan.status, "detail": plan.detail, "latency_s": self.plan_latency_s},
            "applied_veh_h": [
                self.applied[m].rate_veh_h if m in self.applied else None for m in meter_ids
            ],
            "source": [self.sources.get(m) for m in meter_ids],
            "note": [self.applied[m].note if m in self.applied else "" for m in meter_ids],
            "plan_wait_s": [
                self.applied[m].plan_wait_s if m in self.applied else None for m in meter_ids
            ],
        }


class RunState:
    """The run as the dashboard sees it.

    Parameters
    ----------
    keys : Keys
        The deployment's keys (to read liveliness keys).
    window_steps : int
        Steps the plan latency's percentiles and the share on plan are taken over.
    stale_steps : int
        An agent this many steps behind the bridge's latest state is stale.
    """

    def __init__(self, keys: Keys, window_steps: int = 20, stale_steps: int = 2) -> None:
        self.keys = keys
        self.window_steps = window_steps
        self.stale_steps = stale_steps
        self.version = 0
        self.rows: dict[int, StepRow] = {}
        self.layout: Layout | None = None
        self.freeways: list[list[int]] | None = None
        self.coordinator: CoordinatorStatus | None = None
        self.ended: str | None = None
        self.up: dict[str, set[str]] = {}
        self.seen: dict[str, set[str]] = {}
        self.gone_at_k: dict[str, int | None] = {}
        self.bad: Counter[str] = Counter()
        self.received: Counter[str] = Counter()
        self._meters_seen: list[str] = []

    # -- folding -------------------------------------------------------------------------

    def _touch(self, row: StepRow) -> None:
        self.version += 1
        row.version = self.version

    def _row(self, k: int) -> StepRow:
        if k not in self.rows:
            self.rows[k] = StepRow(k, self.version)
        return self.rows[k]

    @property
    def meter_ids(self) -> tuple[str, ...]:
        """The meters: the layout's, else those seen in applied rates and plans."""
        return self.layout.meter_ids if self.layout is not None else tuple(self._meters_seen)

    def _saw_meter(self, meter: str) -> None:
        if meter not in self._meters_seen:
            self._meters_seen.append(meter)

    def on_message(self, message: Any, at: float) -> None:
        """Fold one decoded message that arrived at ``at`` (monotonic s)."""
        self.received[message.TYPE] += 1
        if isinstance(message, NetworkState):
            self._on_state(message, at)
        elif isinstance(message, Plan):
            row = self._row(message.k)
            row.plan = message
            if row.state_at is not None:
                row.plan_latency_s = max(0.0, at - row.state_at)
            for meter in message.meter_ids:
                self._saw_meter(meter)
            self._touch(row)
        elif isinstance(message, Applied):
            row = self._row(message.k)
            row.applied[message.meter] = message
            row.sources[message.meter] = message.source
            self._saw_meter(message.meter)
            self._touch(row)
        elif isinstance(message, CoordinatorStatus):
            self.coordinator = message
            self.version += 1
        elif isinstance(message, EndOfRun):
            self.ended = message.reason
            self.version += 1
        elif isinstance(message, Layout):
            self.layout = message
            self.version += 1

    def _on_state(self, state: NetworkState, at: float) -> None:
        row = self._row(state.k)
        row.state, row.state_at = state, at
        if row.plan is not None and row.plan_latency_s is None:
            row.plan_latency_s = 0.0  # the plan came first: it was on time
        self._touch(row)
        for earlier in self.rows.values():  # steps before this one that an agent never answered
            if earlier.k < state.k and earlier.state is not None:
                missing = [m for m in self.meter_ids if m not in earlier.sources]
                if missing:
                    for meter in missing:
                        earlier.sources[meter] = "hold"
                    self._touch(earlier)

    def on_bad(self, reason: str) -> None:
        """Count a message that could not be read (by its :class:`ProtocolError` reason)."""
        self.bad[reason] += 1
        self.version += 1

    def on_alive(self, key: str, alive: bool) -> None:
        """Apply a liveliness change of ``key``."""
        parsed = self.keys.parse_alive(key)
        if parsed is None:
            return
        role, ident = parsed
        up = self.up.setdefault(role, set())
        if alive:
            up.add(ident)
            self.seen.setdefault(role, set()).add(ident)
            self.gone_at_k.pop(f"{role}/{ident}", None)
        else:
            up.discard(ident)
            self.gone_at_k[f"{role}/{ident}"] = self.last_k
        self.version += 1

    def set_layout(self, layout: Layout, freeways: list[list[int]] | None) -> None:
        """The run's layout and its stations per freeway (indices, upstream first)."""
        self.layout, self.freeways = layout, freeways
        for meter in layout.meter_ids:
            self._saw_meter(meter)
        self.version += 1

    # -- reading -------------------------------------------------------------------------

    @property
    def last_k(self) -> int | None:
        """The latest step the bridge published a state for."""
        ks = [r.k for r in self.rows.values() if r.state is not None]
        return max(ks) if ks else None

    def rows_since(self, version: int) -> list[dict[str, Any]]:
        """Rows changed after ``version``, in step order, as the page reads them."""
        meters = self.meter_ids
        return [r.to_json(meters) for k, r in sorted(self.rows.items()) if r.version > version]

    def _window(self) -> list[StepRow]:
        done = [r for k, r in sorted(self.rows.items()) if r.state is not None]
        return done[-self.window_steps :]

    def figures(self) -> dict[str, Any]:
        """Plan latency p50/p99 (s) over the window, misses per meter, the share on plan."""
        window = self._window()
        latency = [r.plan_latency_s for r in window if r.plan_latency_s is not None]
        answered = [r for r in self.rows.values() if r.state is not None and r.sources]
        sources = [s for r in answered for s in r.sources.values()]
        meters = self.meter_ids
        return {
            "steps": len([r for r in self.rows.values() if r.state is not None]),
            "last_k": self.last_k,
            "latency_p50_s": percentile(latency, 50),
            "latency_p99_s": percentile(latency, 99),
            "latency_steps": len(latency),
            "plans": sum(1 for r in self.rows.values() if r.plan is not None),
            "misses": {m: sum(r.sources.get(m) == "hold" for r in answered) for m in meters},
            "share_on_plan": (
                sum(s in PLAN_SOURCES for s in sources) / len(sources) if sources else None
            ),
        }

    def alarms(self) -> list[Alarm]:
        """The alarms that hold now (after the end of the run only the end, and bad messages:
        every process leaves the bus then)."""
        alarms: list[Alarm] = []
        last_k = self.last_k
        if self.ended is not None:
            pass
        elif self.seen.get("coordinator") and not self.up.get("coordinator"):
            gone = [v for key, v in self.gone_at_k.items() if key.startswith("coordinator/")]
            since = f" since step {gone[-1]}" if gone and gone[-1] is not None else ""
            alarms.append(Alarm("coordinator-gone", "coordinator",
                                f"coordinator gone{since}: no liveliness token; agents run "
                                "their local law"))  # fmt: skip
        elif self.up.get("coordinator") and last_k is not None:
            planned = [r.k for r in self.rows.values() if r.plan is not None]
            if planned and last_k - max(planned) >= self.stale_steps:
                alarms.append(Alarm("coordinator-silent", "coordinator",
                                    f"coordinator up but its last plan is for step "
                                    f"{max(planned)}, the bridge is at {last_k}"))  # fmt: skip
        if self.ended is None:
            alarms += self._agent_alarms(last_k)
        if self.ended is not None:
            alarms.append(Alarm("bridge-stopped", "bridge", f"run ended: {self.ended}"))
        elif self.seen.get("bridge") and not self.up.get("bridge"):
            alarms.append(Alarm("bridge-stopped", "bridge",
                                "bridge gone: its liveliness token went away before the end "
                                "of the run"))  # fmt: skip
        if self.bad:
            text = ", ".join(f"{n} {reason}" for reason, n in sorted(self.bad.items()))
            alarms.append(Alarm("bad-messages", "bus", f"unreadable messages on the bus: {text}"))
        return alarms

    def _agent_alarms(self, last_k: int | None) -> list[Alarm]:
        alarms: list[Alarm] = []
        if last_k is None:
            return alarms
        from rampnet.common.wire.protocol import key_chunk

        up = self.up.get("agent", set())
        seen = self.seen.get("agent", set())
        for meter in self.meter_ids:
            answered = [r.k for r in self.rows.values() if meter in r.applied]
            # the latest state's step is not answered yet: count from the step before it
            behind = last_k - 1 - max(answered) if answered else None
            chunk = key_chunk(meter)
            if chunk in seen and chunk not in up:
                alarms.append(Alarm("agent-stale", meter,
                                    f"agent {meter} gone: no liveliness token"))  # fmt: skip
            elif behind is not None and behind >= self.stale_steps:
                text = (f"agent {meter} stale: its last applied rate is for step "
                        f"{max(answered)}, the bridge is at {last_k}")  # fmt: skip
                alarms.append(Alarm("agent-stale", meter, text))
            row = self.rows.get(last_k - 1) if last_k is not None else None
            if row is not None and row.sources.get(meter) == "hold":
                alarms.append(Alarm("agent-holding", meter,
                                    f"meter {meter} holding its last rate: no applied rate "
                                    f"for step {row.k}"))  # fmt: skip
            latest = self._latest_applied(meter)
            if latest is not None and "refused a plan" in latest.note:
                reason = latest.note.split("refused a plan:", 1)[1].strip(" )")
                alarms.append(Alarm("plan-refused", meter,
                                    f"agent {meter} refused the plan for step {latest.k}: "
                                    f"{reason}"))  # fmt: skip
        return alarms

    def _latest_applied(self, meter: str) -> Applied | None:
        for k in sorted(self.rows, reverse=True):
            if meter in self.rows[k].applied:
                return self.rows[k].applied[meter]
        return None

    def live(self) -> dict[str, Any]:
        """What changes without a new row: figures, alarms, presence, the coordinator, counts."""
        c = self.coordinator
        return {
            "version": self.version,
            "figures": self.figures(),
            "alarms": [a.__dict__ for a in self.alarms()],
            "presence": {role: sorted(ids) for role, ids in sorted(self.up.items())},
            "coordinator": None
            if c is None
            else {
                "phase": c.phase,
                "planner": c.planner,
                "model_version": c.model_version,
                "refits_accepted": c.refits_accepted,
                "refits_rejected": c.refits_rejected,
                "note": c.note,
                "k": c.k,
            },  # fmt: skip
            "ended": self.ended,
            "bad_messages": dict(self.bad),
            "received": dict(self.received),
        }

    def header(self) -> dict[str, Any]:
        """The run's layout as the page reads it (meters, stations, freeways, targets)."""
        lay = self.layout
        meters = self.meter_ids
        if lay is None:
            n = max((len(r.state.occupancy_pct) for r in self.rows.values() if r.state), default=0)
            return {"scenario": None, "meters": list(meters),
                    "stations": [f"#{i}" for i in range(n)], "targets_pct": None,
                    "meter_stations": None, "storage_veh": None,
                    "freeways": [list(range(n))], "steps": None, "first_k": None,
                    "interval_s": None}  # fmt: skip
        return {
            "scenario": lay.scenario,
            "meters": list(lay.meter_ids),
            "stations": list(lay.station_ids),
            "targets_pct": list(lay.target_occupancy_pct),
            "meter_stations": [lay.station_ids.index(s) for s in lay.meter_stations],
            "storage_veh": [v if v > 0 else None for v in lay.storage_veh],
            "freeways": self.freeways or [list(range(len(lay.station_ids)))],
            "steps": lay.steps,
            "first_k": lay.first_k,
            "interval_s": lay.interval_s,
        }

    def snapshot(self) -> dict[str, Any]:
        """Everything: the header, every row and the live part."""
        return {"header": self.header(), "rows": self.rows_since(-1), **self.live()}
