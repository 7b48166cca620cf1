"""An agent host: several on-ramp agents in one process, each its own failure domain.

``rampnet launch --agents-per-process N`` starts one ``rampnet agent-host`` process per N agents
instead of one ``rampnet agent`` process per agent. The host runs each agent exactly as its own
process would (:func:`~rampnet.agents.agent_process.serve_agent`, the one agent loop): from its
own config file, with its own Zenoh session (its own liveliness token, subscriptions, codec and
fault layer), in a thread of its own. Nothing is shared between two hosted agents but the
interpreter and the loaded scenario (read-only).

Threads, not asyncio tasks: the agent loop blocks on its inbox (a queue fed by Zenoh's callback
threads) and runs its law synchronously, so a thread per agent runs the unchanged loop, where an
event loop would need a second, non-blocking copy of it; an agent's work per step is a few
hundred microseconds of Python, so the GIL is no bottleneck at tens of agents per process, and
the Zenoh sessions of one process share Zenoh's runtime threads.

Failure domain: whatever one agent raises (its law failing, its config unreadable, its session
not opening or failing) ends that agent's thread only, is logged with its meter id, and leaves the
others running; its session is closed, so its token goes and the bridge holds its meter's rate
(a miss), as when its process dies. Unusable bus messages (a decode-error storm) are counted and
logged by the loop, as in a process, and never end it. The host exits when every agent has
ended, with code 1 if any failed, else 0.

Fault events (``--inject kill-agent:M@K``, ``restart-agent:M@K``) reach a host on its standard
input as lines ``kill M`` and ``restart M`` (``commands = true``; the launcher writes them): a kill
wakes the agent's loop with a stop item (:data:`~rampnet.agents.agent_process.STOP_CHANNEL`),
which ends it as a SIGKILL ends an agent process: no answer to the open step, no stats file, and
its session closed (its token gone); a restart starts it again from its config file, with a new
session and a fresh state, as a restarted process. The kill differs from a SIGKILL in one way: it
is carried out by the agent's own loop at its next inbox item (at once, the stop item wakes it),
so an agent stuck inside its law would not be stopped. While an agent killed this way waits for a
restart, the host stays up until its standard input closes.

Each agent writes its stats file (``agents/<meter>.json``) as its process does, with the host's
peak memory and CPU time shared by its agents; the host writes its own file (``stats_path``): per
process peak RSS (``/proc/self/status`` VmHWM), its agents, their status and errors. With
``log_dir`` each agent's log lines also go to ``log_dir/agent_<meter>.log``, the file its
process's output would have gone to.
"""

from __future__ import annotations

import json
import logging
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Literal

from rampnet.agents.agent_process import (
    KILLED,
    STOP_CHANNEL,
    AgentConfig,
    AgentProcessConfig,
    HostShare,
    peak_rss_mib,
    serve_agent,
)
from rampnet.agents.state_law import StateLaw
from rampnet.common.configfile import read_config
from rampnet.common.errors import ConfigError
from rampnet.common.scenario import Scenario
from rampnet.common.wire.bus import Inbox
from rampnet.common.wire.protocol import load_key
from rampnet.networks import ScenarioRef

__all__ = [
    "AgentHost",
    "AgentHostConfig",
    "HostedAgent",
    "OPEN_AT_ONCE",
    "StateLawFactory",
    "agent_log_path",
    "run_host",
]

log = logging.getLogger("rampnet.agent_host")

#: How many of a host's agents open their Zenoh session at once: a router refuses handshakes past
#: its pending limit (Zenoh's ``transport/unicast/accept_pending``, 100), and a host of 50 opening
#: all at once (four such hosts together) would make its refused sessions retry for many seconds.
OPEN_AT_ONCE = 8
#: Builds an agent's state law (its ``policy:PATH``) from the scenario and its config.
StateLawFactory = Callable[[Scenario, AgentConfig], StateLaw]
Status = Literal["starting", "running", "done", "killed", "failed"]
_LOG_FORMAT = "%(asctime)s %(name)s %(levelname)s %(message)s"


def agent_log_path(folder: Path, meter_id: str) -> Path:
    """The log file of agent ``meter_id`` in ``folder``: the one the launcher gives an agent
    process (child ``agent:<meter>``, ``agent_<meter>.log``)."""
    return Path(folder) / f"agent_{meter_id.replace(':', '_').replace(' ', '_')}.log"


@dataclass(frozen=True)
class AgentHostConfig:
    """Everything one ``rampnet agent-host`` process needs (the launcher writes it as a file).

    Parameters
    ----------
    agents : tuple of Path
        The hosted agents' config files (:class:`~rampnet.agents.agent_process.AgentProcessConfig`,
        as ``rampnet agent --config`` reads them), at least one, none twice.
    name : str
        The host's name in logs and stats (the launcher's child name, e.g. ``host:0``).
    stats_path : Path, optional
        Where to write the host's figures as JSON at exit (default: not written).
    log_dir : Path, optional
        Folder of the per-agent logs (:func:`agent_log_path`; default: only the host's output).
    commands : bool
        Read ``kill METER`` / ``restart METER`` lines on standard input (the launcher's fault
        events).
    """

    agents: tuple[Path, ...]
    name: str = "host"
    stats_path: Path | None = None
    log_dir: Path | None = None
    commands: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ConfigError(f"agent host name must be a non-empty string, got {self.name!r}")
        if not self.agents:
            raise ConfigError(f"agent host {self.name!r}: agents must list at least one file")
        paths = [str(p) for p in self.agents]
        twice = sorted({p for p in paths if paths.count(p) > 1})
        if twice:
            raise ConfigError(f"agent host {self.name!r}: agent config files listed twice: {twice}")


@dataclass
class HostedAgent:
    """One agent of a host, as the host follows it.

    Attributes
    ----------
    path : Path
        Its config file.
    meter_id : str
        Its meter (the file's path until the file is read).
    status : {"starting", "running", "done", "killed", "failed"}
    starts : int
        Times it was started (1 + restarts).
    errors : list of str
        Each failure, with its exception.
    exit_reason : str
        Why its last run ended (its loop's exit reason, or the failure).
    thread_cpu_s : float
        CPU time of its thread over its runs (s; its loop and law, not Zenoh's own threads).
    """

    path: Path
    meter_id: str
    config: AgentProcessConfig | None = None
    status: Status = "starting"
    starts: int = 0
    errors: list[str] = field(default_factory=list)
    exit_reason: str = ""
    thread_cpu_s: float = 0.0
    inbox: Inbox = field(default_factory=Inbox)
    thread: threading.Thread | None = None

    def to_dict(self) -> dict[str, object]:
        return {"config": str(self.path), "status": self.status, "starts": self.starts,
                "errors": self.errors, "exit_reason": self.exit_reason,
                "thread_cpu_s": self.thread_cpu_s}  # fmt: skip


class _ThreadFilter(logging.Filter):
    """Passes the records logged by one thread (one hosted agent)."""

    def __init__(self, thread_name: str) -> None:
        super().__init__()
        self.thread_name = thread_name

    def filter(self, record: logging.LogRecord) -> bool:
        return record.threadName == self.thread_name


class AgentHost:
    """Runs the agents of an :class:`AgentHostConfig`, each in a thread with its own session.

    Parameters
    ----------
    config : AgentHostConfig
    state_law_for : callable, optional
        Builds the state law of an agent whose config names a policy (the ``rampnet agent-host``
        command passes the policy loader; without it such an agent fails, alone).
    """

    def __init__(self, config: AgentHostConfig, state_law_for: StateLawFactory | None = None):
        self.config = config
        self.state_law_for = state_law_for
        self.agents: dict[str, HostedAgent] = {}
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._scenarios: dict[ScenarioRef, Scenario] = {}
        self._scenario_lock = threading.Lock()
        self._commands_open = False
        self._opening = threading.BoundedSemaphore(OPEN_AT_ONCE)
        self.started = time.monotonic()
        for path in config.agents:
            agent = HostedAgent(Path(path), str(path))
            try:
                agent.config = read_config(path, AgentProcessConfig)
                agent.meter_id = agent.config.agent.meter_id
            except Exception as exc:  # its file: that agent fails, alone
                self._failed(agent, exc)
            if agent.meter_id in self.agents:
                first = self.agents[agent.meter_id].path
                raise ConfigError(f"agent host {config.name!r}: meter {agent.meter_id!r} is "
                                  f"hosted twice ({first}, {path})")  # fmt: skip
            self.agents[agent.meter_id] = agent

    @property
    def share(self) -> HostShare:
        """How its agents report their memory and CPU: shares of the host's."""
        return HostShare(self.config.name, len(self.config.agents))

    @property
    def failed(self) -> list[str]:
        """Meters whose agent failed at least once."""
        return [m for m, a in self.agents.items() if a.errors]

    def start(self) -> None:
        """Start every agent whose config was read (each in its thread)."""
        for agent in self.agents.values():
            if agent.config is not None:
                self._start(agent)

    def _start(self, agent: HostedAgent) -> None:
        with self._lock:
            agent.inbox = Inbox()  # a restarted agent sees nothing of its earlier run
            agent.status, agent.exit_reason = "running", ""
            agent.starts += 1
            name = f"agent:{agent.meter_id}"
            agent.thread = threading.Thread(target=self._run, args=(agent, agent.inbox),
                                            name=name, daemon=True)  # fmt: skip
        agent.thread.start()

    def _scenario(self, ref: ScenarioRef) -> Scenario:
        """The scenario, loaded once per reference for all the host's agents."""
        with self._scenario_lock:
            if ref not in self._scenarios:
                self._scenarios[ref] = ref.load()
            return self._scenarios[ref]

    def _run(self, agent: HostedAgent, inbox: Inbox) -> None:
        """One agent's thread: its session and its loop; whatever it raises ends it alone."""
        handler = None
        config = agent.config
        try:
            handler = self._log_handler(agent)
            if config is None:  # not reached: only agents whose file was read start
                raise ConfigError(f"agent {agent.meter_id!r} has no config")
            scenario = self._scenario(config.scenario)
            state_law = None
            if config.agent.policy_path is not None:
                if self.state_law_for is None:
                    raise ConfigError(f"agent {agent.meter_id!r}: this host cannot load policies")
                state_law = self.state_law_for(scenario, config.agent)
            key = load_key(config.key_file)
            with self._opening:
                session = config.bus.open()
            with session:
                stats = serve_agent(session, scenario, config.agent, config.bus.keys, key=key,
                                    faults=config.faults, stats_path=config.stats_path,
                                    state_law=state_law, inbox=inbox, host=self.share)  # fmt: skip
            log.info("agent %s: %d steps, sources %s, rejected %s, exit: %s", agent.meter_id,
                     stats.steps, dict(stats.sources), dict(stats.rejected),
                     stats.exit_reason)  # fmt: skip
            with self._changed:
                agent.status = "killed" if stats.exit_reason == KILLED else "done"
                agent.exit_reason = stats.exit_reason
                self._changed.notify_all()
        except Exception as exc:
            log.exception("agent %s failed (the host's other agents run on): %s: %s",
                          agent.meter_id, type(exc).__name__, exc)  # fmt: skip
            self._failed(agent, exc)
        finally:
            agent.thread_cpu_s += time.thread_time()
            if handler is not None:
                logging.getLogger().removeHandler(handler)
                handler.close()

    def _failed(self, agent: HostedAgent, exc: BaseException) -> None:
        with self._changed:
            agent.status = "failed"
            agent.errors.append(f"{type(exc).__name__}: {exc}")
            agent.exit_reason = f"failed: {type(exc).__name__}: {exc}"[:500]
            self._changed.notify_all()

    def _log_handler(self, agent: HostedAgent) -> logging.Handler | None:
        """A handler writing this agent's thread's records to its own log file (appended)."""
        if self.config.log_dir is None:
            return None
        path = agent_log_path(self.config.log_dir, agent.meter_id)
        path.parent.mkdir(parents=True, exist_ok=True)
        handler = logging.FileHandler(path, encoding="utf-8")
        handler.setFormatter(logging.Formatter(_LOG_FORMAT))
        handler.addFilter(_ThreadFilter(f"agent:{agent.meter_id}"))
        logging.getLogger().addHandler(handler)
        return handler

    def kill(self, meter_id: str) -> bool:
        """Stop agent ``meter_id`` as if its process were killed; False if it is not running."""
        agent = self.agents.get(meter_id)
        if agent is None or agent.status != "running":
            log.warning("host %s: kill %s: no such running agent", self.config.name, meter_id)
            return False
        log.warning("host %s: killing agent %s", self.config.name, meter_id)
        agent.inbox.wake(STOP_CHANNEL)
        return True

    def restart(self, meter_id: str) -> bool:
        """Start agent ``meter_id`` again (after a kill or a failure); False if it runs or its
        config could not be read."""
        agent = self.agents.get(meter_id)
        if agent is None or agent.config is None:
            log.warning("host %s: restart %s: no such agent", self.config.name, meter_id)
            return False
        if agent.status in ("starting", "running"):
            log.warning("host %s: restart %s: it is running", self.config.name, meter_id)
            return False
        if agent.thread is not None:  # killed or failed: its thread is closing its session
            agent.thread.join(timeout=10.0)
        log.warning("host %s: restarting agent %s", self.config.name, meter_id)
        self._start(agent)
        return True

    def command(self, line: str) -> None:
        """Carry out one command line: ``kill METER`` or ``restart METER``."""
        action, _, meter = line.strip().partition(" ")
        if action == "kill" and meter:
            self.kill(meter.strip())
        elif action == "restart" and meter:
            self.restart(meter.strip())
        elif line.strip():
            log.warning("host %s: unknown command %r (kill METER, restart METER)",
                        self.config.name, line.strip())  # fmt: skip

    def follow_commands(self, stream: IO[str]) -> threading.Thread:
        """Read command lines from ``stream`` in a thread until it closes."""
        with self._lock:
            self._commands_open = True

        def read() -> None:
            try:
                for line in stream:
                    self.command(line)
            finally:
                with self._changed:
                    self._commands_open = False
                    self._changed.notify_all()

        thread = threading.Thread(target=read, name=f"{self.config.name}:commands", daemon=True)
        thread.start()
        return thread

    def wait(self, timeout_s: float | None = None) -> bool:
        """Until every agent has ended, and no killed agent can still be restarted (the command
        stream is closed); False if ``timeout_s`` (s) ran out first."""
        give_up = None if timeout_s is None else time.monotonic() + timeout_s

        def over() -> bool:
            statuses = [a.status for a in self.agents.values()]
            running = any(s in ("starting", "running") for s in statuses)
            return not running and not ("killed" in statuses and self._commands_open)

        with self._changed:
            while not over():
                left = None if give_up is None else give_up - time.monotonic()
                if left is not None and left <= 0:
                    return False
                self._changed.wait(0.5 if left is None else min(0.5, left))
        for agent in self.agents.values():
            if agent.thread is not None:
                agent.thread.join(timeout=10.0)
        return True

    def report(self) -> dict[str, object]:
        """The host's figures: its agents and their fate, its peak RSS (MiB) and share."""
        import resource

        usage = resource.getrusage(resource.RUSAGE_SELF)
        rss = peak_rss_mib(usage)
        n = len(self.config.agents)
        return {
            "name": self.config.name,
            "agents": {m: a.to_dict() for m, a in self.agents.items()},
            "failed": self.failed,
            "max_rss_mib": rss,
            "max_rss_mib_per_agent": rss / n,
            "cpu_s": usage.ru_utime + usage.ru_stime,
            "wall_s": time.monotonic() - self.started,
        }

    def write_report(self) -> dict[str, object]:
        """:meth:`report`, written to ``config.stats_path`` when it is set."""
        report = self.report()
        if self.config.stats_path is not None:
            path = Path(self.config.stats_path)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(report, indent=1))
        return report


def run_host(
    config: AgentHostConfig,
    *,
    state_law_for: StateLawFactory | None = None,
    commands: IO[str] | None = None,
) -> int:
    """Run an agent host until all its agents have ended; its exit code.

    Parameters
    ----------
    config : AgentHostConfig
    state_law_for : callable, optional
        See :class:`AgentHost`.
    commands : text stream, optional
        Where to read command lines from with ``config.commands`` (default: standard input).

    Returns
    -------
    int
        0 if no agent failed, 1 if any did (the others ran on; each failure is in the log and in
        the host's stats file).

    Raises
    ------
    ConfigError
        If two of its config files are for the same meter.
    """
    host = AgentHost(config, state_law_for)
    if config.commands:
        host.follow_commands(commands if commands is not None else sys.stdin)
    host.start()
    log.info("host %s up: agents %s", config.name, ", ".join(host.agents))
    host.wait()
    report = host.write_report()
    failed = host.failed
    log.info("host %s: %d agents, peak RSS %.1f MiB; failed: %s", config.name, len(host.agents),
             report["max_rss_mib"], ", ".join(failed) or "none")  # fmt: skip
    return 1 if failed else 0
