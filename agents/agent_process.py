"""The agent of one on-ramp: its local law, the plan check, and its process loop on the bus.

Each step: the bridge's measurement of interval ``k`` arrives; the agent computes its local rate
at once; if a coordinator is alive (its liveliness token is up) and plans are expected, it waits
for the coordinator's plan for step ``k`` until ``plan_timeout_s`` after the measurement arrived;
it applies the plan's rate if the plan is valid and fresh (step ``k``, from the coordinator
incarnation it follows with a sequence number above the last accepted one, a rate within bounds,
signed when the deployment has a key), else its local rate; and it publishes what it applied and
where it came from (``local``, or the source the plan gives for its meter: ``mpc``, ``metaline``,
``hero-master`` …).

An agent given a state law (a trained policy, :mod:`rampnet.agents.state_law`) waits instead for the
bridge's network state of step ``k``, for as long as it would wait for a plan, and applies the
rate the law sets from it (source ``policy``), else its local rate.

Invalid messages are counted by reason and logged, never raised out of the loop.
"""

from __future__ import annotations

import json
import logging
import resource
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from rampnet.agents.law_spec import LawSpec
from rampnet.agents.laws import ControlLaw, Decision, LocalMeasurement
from rampnet.agents.state_law import StateDecision, StateLaw
from rampnet.common.activation import MeterActivation
from rampnet.common.errors import ConfigError, ProtocolError, RampnetError
from rampnet.common.rates import RateBounds
from rampnet.common.scenario import Scenario
from rampnet.common.wire.bus import (
    BRIDGE_GRACE_S,
    BusConfig,
    Inbox,
    Outbox,
    Presence,
    RejectLog,
    on_the_bus,
)
from rampnet.common.wire.faults import FaultInjector, FaultSpec
from rampnet.common.wire.protocol import (
    Applied,
    Codec,
    EndOfRun,
    Keys,
    NetworkState,
    Plan,
    RampMeasurement,
    Source,
)
from rampnet.networks import ScenarioRef

if TYPE_CHECKING:
    import zenoh

__all__ = [
    "BURN_IN_NOTE",
    "KILLED",
    "STOP_CHANNEL",
    "AgentConfig",
    "AgentCore",
    "AgentProcessConfig",
    "AgentStats",
    "HostShare",
    "check_agent",
    "peak_rss_mib",
    "run_agent",
    "serve_agent",
]

#: The note of a burn-in step under ``[control] burn_in = "alinea"``.
BURN_IN_NOTE = "burn-in: ALINEA"
#: The inbox channel on which an agent host stops one agent's loop as if its process were
#: killed (:func:`serve_agent`; :mod:`rampnet.agents.agent_host`).
STOP_CHANNEL = "stop"
#: The exit reason of an agent stopped on :data:`STOP_CHANNEL`.
KILLED = "killed"

log = logging.getLogger("rampnet.agent")


@dataclass(frozen=True)
class AgentConfig:
    """Settings of one agent process.

    Parameters
    ----------
    meter_id : str
        The scenario's meter this agent controls.
    law : LawSpec
        Its local law (the fallback when plans are expected).
    expect_plans : bool
        Wait for the coordinator's plans (only while a coordinator token is up).
    plan_timeout_s : float
        Wall time after a measurement arrives that the agent waits for its plan (s).
    bridge_grace_s : float
        How long the agent keeps waiting after the bridge's token went away before it exits (s);
        a bridge that comes back within it is served as before.
    target_pct : float, optional
        Its station's target occupancy (%) instead of the scenario's ô (per-station targets).
    policy_path : Path, optional
        A trained policy (``policy:PATH``: a Stable-Baselines3 zip or an RLlib checkpoint
        folder) the agent runs on the network state as its law, ``law`` its fallback; the
        ``rampnet agent`` command builds it (:mod:`rampnet.control.policies.state_law`). Not with
        ``expect_plans``.
    """

    meter_id: str
    law: LawSpec = field(default_factory=lambda: LawSpec("alinea"))
    expect_plans: bool = True
    plan_timeout_s: float = 1.0
    bridge_grace_s: float = BRIDGE_GRACE_S
    target_pct: float | None = None
    policy_path: Path | None = None

    def __post_init__(self) -> None:
        if self.policy_path is not None and self.expect_plans:
            raise ConfigError(
                f"agent {self.meter_id!r}: a policy agent ({str(self.policy_path)!r}) runs its "
                f"own law on the network state and takes no coordinator plans"
            )
        if self.target_pct is not None and not 0.0 < self.target_pct < 100.0:
            raise ConfigError(f"target_pct must be in (0, 100) %, got {self.target_pct!r}")
        if not 0.0 < self.plan_timeout_s <= 600.0:
            raise ConfigError(f"plan_timeout_s must be in (0, 600] s, got {self.plan_timeout_s!r}")
        if not 0.0 <= self.bridge_grace_s <= 86400.0:
            raise ConfigError(
                f"bridge_grace_s must be in [0, 86400] s, got {self.bridge_grace_s!r}"
            )


@dataclass(frozen=True)
class AgentProcessConfig:
    """Everything one ``rampnet agent`` process needs: the launcher writes it as a file
    (``--config FILE``), and the command's flags fill in the same object.

    Parameters
    ----------
    scenario : ScenarioRef
    agent : AgentConfig
    bus : BusConfig
    faults : FaultSpec, optional
        Faults its fault layer injects into what it publishes.
    key_file : Path, optional
        The deployment key (default: ``$RAMPNET_KEY``).
    stats_path : Path, optional
        Where to write its :class:`AgentStats` as JSON at exit.
    """

    scenario: ScenarioRef
    agent: AgentConfig
    bus: BusConfig = field(default_factory=BusConfig)
    faults: FaultSpec | None = None
    key_file: Path | None = None
    stats_path: Path | None = None


@dataclass(frozen=True)
class HostShare:
    """The agent host an agent runs in (:mod:`rampnet.agents.agent_host`).

    An agent in a host shares the host's process: its stats give the host's peak memory and CPU
    time divided by the agents the host runs (``max_rss_mib``, ``cpu_s``: its share), and the
    host's own figures beside them (``host``).

    Parameters
    ----------
    name : str
        The host's name (e.g. ``host:0``).
    agents : int
        How many agents the host runs (>= 1).
    """

    name: str
    agents: int

    def __post_init__(self) -> None:
        if isinstance(self.agents, bool) or not isinstance(self.agents, int) or self.agents < 1:
            raise ConfigError(f"HostShare.agents must be an integer >= 1, got {self.agents!r}")


@dataclass
class AgentStats:
    """What one agent did over a run.

    Attributes
    ----------
    steps : int
        Measurements answered.
    sources : Counter
        Applied rates by source (``local`` and the plans' sources, e.g. ``mpc``).
    rejected : Counter
        Refused messages by reason (``signature``, ``schema``, ``value``, ``stale``,
        ``replay``, ``range``, ``meter`` …).
    late_plans : int
        Plans that arrived after the agent had applied its local rate for their step.
    plan_wait_s : list of float
        Per plan used: wall time from measurement to plan (s).
    exit_reason : str
        Why its loop ended (``end of run: …``, ``bridge gone``, ``killed`` …).
    host : HostShare, optional
        The agent host it runs in; None: a process of its own.
    """

    meter_id: str
    steps: int = 0
    sources: Counter[str] = field(default_factory=Counter)
    rejected: Counter[str] = field(default_factory=Counter)
    late_plans: int = 0
    plan_wait_s: list[float] = field(default_factory=list)
    exit_reason: str = ""
    host: HostShare | None = None

    def to_dict(self) -> dict[str, object]:
        """The stats as JSON-ready data, with the process's peak memory (``max_rss_mib``, MiB)
        and CPU time (``cpu_s``, s); in a host, this agent's share of the host's and the
        host's own under ``host``."""
        usage = resource.getrusage(resource.RUSAGE_SELF)
        rss_mib, cpu_s = peak_rss_mib(usage), usage.ru_utime + usage.ru_stime
        data: dict[str, object] = {
            "meter": self.meter_id,
            "steps": self.steps,
            "sources": dict(self.sources),
            "rejected": dict(self.rejected),
            "late_plans": self.late_plans,
            "plan_wait_s": self.plan_wait_s,
            "exit_reason": self.exit_reason,
            "max_rss_mib": rss_mib,
            "cpu_s": cpu_s,
        }
        if self.host is not None:
            n = self.host.agents
            data["max_rss_mib"], data["cpu_s"] = rss_mib / n, cpu_s / n
            data["host"] = {"name": self.host.name, "agents": n, "max_rss_mib": rss_mib,
                            "cpu_s": cpu_s}  # fmt: skip
        return data


def peak_rss_mib(usage: resource.struct_rusage | None = None) -> float:
    """Peak resident memory of this process (MiB).

    ``/proc/self/status`` VmHWM where there is one: ``ru_maxrss`` survives ``exec`` on Linux,
    so a child of a large launcher would report the launcher's peak. Read by hand: psutil has
    the resident memory now but not its peak on Linux (only Windows' ``peak_wset``), and the
    CPU time comes from ``getrusage`` (the standard library's, in microseconds; psutil's
    ``cpu_times`` reads the same counters from ``/proc`` in clock ticks).
    """
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    usage = usage if usage is not None else resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_maxrss / 1024.0


class AgentCore:
    """An agent's decisions, without the bus (the process loop feeds it decoded messages).

    Parameters
    ----------
    meter_id : str
    law : ControlLaw
    bounds : RateBounds
        The meter's admissible rates; a plan rate outside them is refused.
    burn_in_law : ControlLaw, optional
        The law of the burn-in's intervals (k < 0) under ``[control] burn_in = "alinea"``
        (ALINEA): it sets their rates whatever plans or a state law say (source ``local``).
    activation : MeterActivation, optional
        When the meter runs (``[control] activation``): while its zone of stations does not call
        for it (the measurement's ``activation_occupancy_pct`` or ``activation_flow_veh_h``, the
        largest over its own station and its ``activation_stations``) the agent answers ``dark``
        (rate r_max), whatever its law or a plan says; default: always.
    """

    def __init__(
        self,
        meter_id: str,
        law: ControlLaw,
        bounds: RateBounds,
        burn_in_law: ControlLaw | None = None,
        activation: MeterActivation | None = None,
    ) -> None:
        self.meter_id = meter_id
        self.activation = activation
        self.active = True
        self.law = law
        self.burn_in_law = burn_in_law
        self.bounds = bounds
        self.stats = AgentStats(meter_id)
        self.incarnation: str | None = None
        self.last_seq = -1
        self.last_plan_k: int | None = None
        self._retired: set[str] = set()
        self._open_to_new = True
        self.current: RampMeasurement | None = None
        self.local: Decision | None = None
        self.answered_k: int | None = None
        self._early: dict[int, Plan] = {}

    def on_measurement(self, m: RampMeasurement) -> Decision:
        """Compute the local rate for ``m`` (it becomes the step being decided).

        Raises
        ------
        ProtocolError
            For another meter's measurement (``meter``), or an applied rate outside the bounds
            (``range``); the agent then does not answer that step.
        """
        if m.meter != self.meter_id:
            raise ProtocolError(
                f"measurement for meter {m.meter!r}, this is {self.meter_id!r}", reason="meter"
            )
        if not self.bounds.contains(m.rate_veh_h):
            raise ProtocolError(
                f"measurement says rate {m.rate_veh_h!r} veh/h was applied, outside {self.bounds}",
                reason="range",
            )
        if self.current is not None and m.k <= self.current.k:
            raise ProtocolError(
                f"measurement for step {m.k} after step {self.current.k}", reason="stale"
            )
        law = self.burn_in_law if self.burn_in_law is not None and m.k + 1 < 0 else self.law
        local = law.decide(
            LocalMeasurement(m.occupancy_pct, m.flow_veh_h, m.queue_veh), m.rate_veh_h
        )
        self.current, self.local = m, local
        if self.activation is not None:
            # the zone's readings (its own station's without activation_stations)
            self.active = self.activation.update(
                m.activation_occupancy_pct, m.activation_flow_veh_h
            )
        self._early = {k: p for k, p in self._early.items() if k >= m.k}
        return local

    def coordinator_gone(self) -> None:
        """The coordinator's liveliness token went away: a new incarnation may take over."""
        self._open_to_new = True

    def _check_fresh(self, plan: Plan) -> None:
        """Replay protection by the plan's incarnation, sequence number and step, no clock.

        Within the incarnation the agent follows, ``seq`` must rise. Another incarnation is a
        restarted coordinator only if the one followed went away since its last accepted plan
        (:meth:`coordinator_gone`), it was never followed before, and its plan is for a later
        step than the last accepted: a replay of an earlier run's plans (a long-lived key)
        while the coordinator is up, or of a replaced incarnation, is refused.
        """
        if plan.incarnation == self.incarnation:
            if plan.seq <= self.last_seq:
                raise ProtocolError(f"plan seq {plan.seq} is not above {self.last_seq}",
                                    reason="replay")  # fmt: skip
            return
        why = None
        if plan.incarnation in self._retired:
            why = "was replaced"
        elif not self._open_to_new:
            why = f"is not the one followed ({self.incarnation!r}), which is still up"
        elif self.last_plan_k is not None and plan.k <= self.last_plan_k:
            why = f"plans step {plan.k}, not after the last accepted plan's {self.last_plan_k}"
        if why is not None:
            raise ProtocolError(f"plan of coordinator incarnation {plan.incarnation!r}: it {why}",
                                reason="replay")  # fmt: skip

    def check_plan(self, plan: Plan) -> Plan | None:
        """Validate a plan; the plan if it answers the open step now, None if kept or refused.

        Raises
        ------
        ProtocolError
            ``replay`` (not fresh, see :meth:`_check_fresh`), ``stale`` (for a step already
            answered or passed), ``range`` (rate outside bounds), ``meter`` (no rate for this
            meter).
        """
        self._check_fresh(plan)
        current_k = self.current.k if self.current is not None else None
        if current_k is not None and (plan.k < current_k or plan.k == self.answered_k):
            if plan.k == self.answered_k or plan.k == current_k - 1:
                self.stats.late_plans += 1
            raise ProtocolError(f"plan for step {plan.k}, current step {current_k}", reason="stale")
        if plan.status == "ok":
            rate = plan.rate_for(self.meter_id)
            if rate is None:
                raise ProtocolError(f"plan has no rate for meter {self.meter_id!r}", reason="meter")
            if not self.bounds.contains(rate):
                raise ProtocolError(
                    f"plan rate {rate!r} veh/h for {self.meter_id!r} is outside {self.bounds}",
                    reason="range",
                )
        if plan.incarnation != self.incarnation and self.incarnation is not None:
            self._retired.add(self.incarnation)
        self.incarnation, self.last_seq, self.last_plan_k = plan.incarnation, plan.seq, plan.k
        self._open_to_new = False
        if current_k is None or plan.k > current_k:
            self._early[plan.k] = plan  # arrived before our own measurement
            return None
        return plan

    def early_plan(self) -> Plan | None:
        """A plan for the open step that arrived before its measurement."""
        return self._early.pop(self.current.k, None) if self.current is not None else None

    def answer(
        self,
        plan: Plan | None,
        plan_wait_s: float = 0.0,
        why: str = "",
        decided: StateDecision | None = None,
    ) -> Applied:
        """The applied message for the open step: the plan's rate if given (and ok), else the
        state law's ``decided`` rate if given, else local."""
        if self.current is None or self.local is None:
            raise RuntimeError("AgentCore.answer called before any measurement")
        m, local = self.current, self.local
        note = local.note or ""
        if self.in_burn_in:  # the study's start: ALINEA through the burn-in, whatever is planned
            plan, decided, why = None, None, why or BURN_IN_NOTE
        planned = plan.rate_for(self.meter_id) if plan is not None else None
        planned_by = plan.source_for(self.meter_id) if plan is not None else None
        source: Source
        if not self.active:
            rate, source = self.bounds.r_max_veh_h, "dark"
            note = "dark: its station does not call for metering"
        elif planned is not None and planned_by is not None:
            rate, source = planned, planned_by
            self.stats.plan_wait_s.append(plan_wait_s)
        elif decided is not None:
            rate, source, note = decided.rate_veh_h, decided.source, decided.note
            self.stats.plan_wait_s.append(plan_wait_s)
        else:
            rate, source = local.rate_veh_h, "local"
            reason = why or (plan.detail if plan is not None else "")
            note = "; ".join(filter(None, [note, reason]))
        self.answered_k = m.k
        self.stats.steps += 1
        self.stats.sources[source] += 1
        return Applied(
            k=m.k,
            t_s=m.t_s,
            sender=f"agent:{self.meter_id}",
            meter=self.meter_id,
            rate_veh_h=float(rate),
            source=source,
            note=note,
            plan_wait_s=plan_wait_s,
        )

    @property
    def in_burn_in(self) -> bool:
        """Whether the open step decides a burn-in interval the burn-in law meters: measurement
        k sets the rate of interval k + 1, the burn-in's while k + 1 < 0."""
        return self.burn_in_law is not None and self.current is not None and self.current.k + 1 < 0

    @property
    def open(self) -> bool:
        """Whether the current measurement still waits for an answer."""
        return self.current is not None and self.answered_k != self.current.k


def check_agent(scenario: Scenario, config: AgentConfig, state_law: StateLaw | None) -> None:
    """Check that ``config`` fits ``scenario`` and ``state_law`` before the agent joins the bus.

    Raises
    ------
    ConfigError
        If its meter is not the scenario's, or a state law is given without the config naming a
        policy (or the other way round).
    """
    if config.meter_id not in scenario.meter_ids:
        raise ConfigError(
            f"meter {config.meter_id!r} is not in scenario {scenario.name!r} "
            f"(meters: {list(scenario.meter_ids)})"
        )
    if (state_law is None) != (config.policy_path is None):
        raise ConfigError(
            f"agent {config.meter_id!r}: a state law must be given exactly when the config "
            f"names a policy (policy_path {config.policy_path!r})"
        )


def run_agent(
    scenario: Scenario,
    config: AgentConfig,
    bus: BusConfig,
    *,
    key: bytes | None = None,
    faults: FaultSpec | None = None,
    stats_path: Path | None = None,
    state_law: StateLaw | None = None,
) -> AgentStats:
    """Run one agent on the bus until the bridge ends the run (or goes away for good), in a
    Zenoh session of its own (the ``rampnet agent`` process): :func:`serve_agent` on it.

    Parameters
    ----------
    scenario : Scenario
    config : AgentConfig
    bus : BusConfig
    key : bytes, optional
        Deployment key: messages are signed and unsigned ones refused.
    faults : FaultSpec, optional
        Faults to inject into what this agent publishes.
    stats_path : Path, optional
        Where to write the run's :class:`AgentStats` as JSON (at exit).
    state_law : StateLaw, optional
        The law built from ``config.policy_path`` (given exactly when that is): the agent
        answers each step with its rate on the step's network state.

    Raises
    ------
    ConfigError
        See :func:`check_agent` (before the session opens).
    BusError
        If the session cannot be opened.
    """
    check_agent(scenario, config, state_law)
    with bus.open() as session:
        return serve_agent(session, scenario, config, bus.keys, key=key, faults=faults,
                           stats_path=stats_path, state_law=state_law)  # fmt: skip


def serve_agent(
    session: zenoh.Session,
    scenario: Scenario,
    config: AgentConfig,
    keys: Keys,
    *,
    key: bytes | None = None,
    faults: FaultSpec | None = None,
    stats_path: Path | None = None,
    state_law: StateLaw | None = None,
    inbox: Inbox | None = None,
    host: HostShare | None = None,
) -> AgentStats:
    """Run one agent on an open Zenoh session until the bridge ends the run (or goes away for
    good): its subscriptions, its liveliness token, its loop. The one agent loop, of the
    ``rampnet agent`` process (:func:`run_agent`) and of each agent of an agent host
    (:mod:`rampnet.agents.agent_host`), which gives each agent a session of its own.

    Parameters
    ----------
    session : zenoh.Session
        The agent's own session (it declares its token on it; the caller closes it).
    scenario : Scenario
    config : AgentConfig
    keys : Keys
        The deployment's keys (:attr:`BusConfig.keys`).
    key, faults, stats_path, state_law
        As for :func:`run_agent`.
    inbox : Inbox, optional
        The inbox the subscriptions feed (default: a new one). An item another thread puts on
        channel :data:`STOP_CHANNEL` (:meth:`Inbox.wake`) ends the loop as a kill ends the agent
        process: the open step is not answered, no stats file is written, the exit reason is
        ``killed``; the caller then closes the session, which takes the token away.
    host : HostShare, optional
        The agent host it runs in (its stats give their memory and CPU as a share).

    Returns
    -------
    AgentStats

    Raises
    ------
    ConfigError
        See :func:`check_agent`.
    Exception
        Whatever its law raises outside :class:`~rampnet.common.errors.RampnetError` (the
        stats file is written first); a bus message it cannot use is counted and logged,
        never raised.
    """
    check_agent(scenario, config, state_law)
    index = scenario.meter_ids.index(config.meter_id)
    control = scenario.control
    bounds = RateBounds(control.r_min_veh_h, control.r_max_veh_h)
    burn_in_law = (
        LawSpec.parse("alinea").build(scenario, index, config.target_pct)
        if control.burn_in == "alinea"
        else None
    )
    law = config.law.build(scenario, index, config.target_pct)
    activation = (
        None if control.activation_settings.always else MeterActivation(control.activation_settings)
    )
    core = AgentCore(config.meter_id, law, bounds, burn_in_law, activation)
    core.stats.host = host
    rejects = RejectLog(log, f"agent {config.meter_id}")
    rejects.counts = core.stats.rejected
    codec = Codec(key)
    inbox = inbox if inbox is not None else Inbox()
    coordinators = Presence(keys, "coordinator")
    bridges = Presence(keys, "bridge")
    injector = FaultInjector(faults) if faults is not None and faults.active else None
    deadline: float | None = None
    received_at = 0.0
    bridge_gone_at: float | None = None
    seen_bridge = cut_off = False
    states: dict[int, NetworkState] = {}  # network states that came before their measurement
    refused = ""  # why the last plan refused during the open step was, for the applied note
    waits_for = "network state" if state_law is not None else "plan"
    killed = False
    subscribers = [
        session.declare_subscriber(
            keys.measurement(config.meter_id), inbox.callback("measurement")
        ),
        session.declare_subscriber(keys.plan, inbox.callback("plan")),
        *(
            [session.declare_subscriber(keys.state, inbox.callback("state"))]
            if state_law is not None
            else []
        ),
        session.declare_subscriber(keys.control, inbox.callback("control")),
        session.liveliness().declare_subscriber(
            keys.all_alive(), inbox.liveliness_callback(), history=True
        ),
    ]
    token = session.liveliness().declare_token(keys.alive("agent", config.meter_id))
    outbox = Outbox(session, codec, injector)
    applied_key = keys.applied(config.meter_id)

    def reply(plan: Plan | None, why: str = "", decided: StateDecision | None = None) -> None:
        nonlocal deadline
        answered = plan is not None or decided is not None
        wait = max(0.0, time.monotonic() - received_at) if answered else 0.0
        outbox.put(applied_key, core.answer(plan, wait, why, decided))
        deadline = None

    def reply_state(law: StateLaw, state: NetworkState) -> None:
        """Answer the open step with the state law's rate, or locally if it fails."""
        try:
            decided = law.decide(state)
            if not bounds.contains(decided.rate_veh_h):
                raise ProtocolError(f"state law rate {decided.rate_veh_h!r} veh/h is outside "
                                    f"{bounds}", reason="range")  # fmt: skip
        except RampnetError as exc:
            log.warning("agent %s: %s failed on step %d: %s", config.meter_id,
                        law.label, state.k, exc)  # fmt: skip
            reply(None, f"{law.label} failed: {exc}")
            return
        reply(None, decided=decided)

    log.info(
        "agent %s up (law %s, plans %s)",
        config.meter_id,
        config.law.label
        if state_law is None
        else f"{state_law.label}, {config.law.label} without a network state",
        "expected" if config.expect_plans else "off",
    )
    try:
        while True:
            now = time.monotonic()
            if deadline is not None and now >= deadline:
                why = f"no {waits_for} before the deadline"
                reply(None, f"{why} (refused a plan: {refused})" if refused else why)
                continue
            if bridge_gone_at is not None and now - bridge_gone_at > config.bridge_grace_s:
                if not on_the_bus(session):  # our own link is down: wait for it
                    if not cut_off:
                        log.warning("agent %s: cut off from the bus, waiting for the link",
                                    config.meter_id)  # fmt: skip
                    cut_off, bridge_gone_at = True, now
                    continue
                core.stats.exit_reason = "bridge gone"
                log.warning(
                    "agent %s: bridge gone for %.0f s, exiting",
                    config.meter_id,
                    now - bridge_gone_at,
                )
                break
            wait = deadline - now if deadline is not None else 0.5
            item = inbox.get(wait)
            if item is None:
                continue
            if item.channel == STOP_CHANNEL:  # its host kills it: no answer, no stats file
                core.stats.exit_reason, killed = KILLED, True
                log.warning("agent %s: killed by its host", config.meter_id)
                break
            if item.channel == "alive":
                if coordinators.update(item) and not item.alive:
                    core.coordinator_gone()
                if bridges.update(item):
                    seen_bridge = seen_bridge or bool(bridges.up)
                    bridge_gone_at = None if bridges.up or not seen_bridge else time.monotonic()
                    cut_off = cut_off and not bridges.up
                if deadline is not None and state_law is None and not coordinators.up:
                    reply(None, "coordinator gone")
                continue
            try:
                if item.channel == "measurement":
                    message = codec.decode(item.payload, RampMeasurement)
                    if core.open:  # the bridge moved on before we answered
                        reply(None, "superseded by a newer measurement")
                    core.on_measurement(message)
                    received_at, refused = item.received, ""
                    early = core.early_plan()
                    if core.in_burn_in:
                        states = {k: v for k, v in states.items() if k > message.k}
                        reply(None)
                    elif early is not None:
                        reply(early)
                    elif state_law is not None:
                        states = {k: v for k, v in states.items() if k >= message.k}
                        state = states.pop(message.k, None)
                        if state is not None:
                            reply_state(state_law, state)
                        else:
                            deadline = received_at + config.plan_timeout_s
                    elif not config.expect_plans or not coordinators.up:
                        reply(None)
                    else:
                        deadline = received_at + config.plan_timeout_s
                elif item.channel == "plan":
                    plan = core.check_plan(codec.decode(item.payload, Plan))
                    if plan is not None and core.open:
                        reply(plan)
                elif item.channel == "state" and state_law is not None:
                    state = codec.decode(item.payload, NetworkState)
                    current = core.current
                    burn_in = core.burn_in_law is not None and state.k + 1 < 0
                    if burn_in:  # the burn-in's steps are the burn-in law's: nothing to do
                        continue
                    if current is not None and state.k == current.k and core.open:
                        reply_state(state_law, state)
                    elif current is not None and state.k <= current.k:
                        raise ProtocolError(f"network state for step {state.k}, current "
                                            f"step {current.k}", reason="stale")  # fmt: skip
                    elif len(states) < 8:
                        states[state.k] = state
                elif item.channel == "control":
                    end = codec.decode(item.payload, EndOfRun)
                    core.stats.exit_reason = f"end of run: {end.reason}"
                    break
            except RampnetError as exc:
                reason = exc.reason if isinstance(exc, ProtocolError) else type(exc).__name__
                rejects.reject(reason, item.channel, item.key, exc)
                if item.channel == "plan" and reason != "stale":
                    refused = f"{reason}: {exc}"[:300]
    finally:
        # Killed, it does nothing more, as a killed process: closing the session takes its token.
        if not killed:
            if core.open and deadline is not None:
                reply(None, "agent stopping")
            token.undeclare()
            for sub in subscribers:
                sub.undeclare()
        if stats_path is not None and not killed:
            stats_path.parent.mkdir(parents=True, exist_ok=True)
            stats_path.write_text(json.dumps(core.stats.to_dict(), indent=1))
    return core.stats
