"""The processes ``rampnet launch`` starts: each ``rampnet <role> --config FILE``, its log, and a
clean stop for all of them.

An agent host (``rampnet agent-host``, role ``agent-host``) is started with a pipe on its standard
input: a fault event for one of its agents (``kill-agent:M@K``, ``restart-agent:M@K``) is written
to it as a line ``kill M`` / ``restart M``, which the host carries out on that agent alone
(:mod:`rampnet.agents.agent_host`); the pipe is closed when the children are stopped.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import psutil

from rampnet.launch.child_configs import ChildFile
from rampnet.launch.fault_plan import ProcessEvent

__all__ = ["Children"]


def _descendants(pid: int) -> list[psutil.Process]:
    """The processes below process ``pid`` (children, their children …); none once it is gone.

    Taken while it runs: the descendants of a process that has exited are re-parented and no
    longer found under it.
    """
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.Error:
        return []


def _signal(procs: Sequence[psutil.Process], sig: signal.Signals) -> None:
    """Send ``sig`` to each of ``procs`` still running (psutil skips a PID reused since)."""
    for proc in procs:
        try:
            proc.send_signal(sig)
        except psutil.Error:
            pass


class Children:
    """The launched processes, by child name, with their logs under ``logs``.

    Parameters
    ----------
    logs : Path
        Folder of the children's logs (``<name>.log``: stdout and stderr).
    env : dict
        Their environment (the deployment key in ``$RAMPNET_KEY``).
    wrap : callable, optional
        The command each child's command line is run under, per child (e.g. ``ip netns exec
        rn-coord`` to start it inside a network namespace); default: none, run it directly.
    """

    def __init__(
        self,
        logs: Path,
        env: dict[str, str],
        wrap: Callable[[ChildFile], Sequence[str]] | None = None,
    ) -> None:
        self.logs = logs
        self.env = env
        self.wrap = wrap
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.files: dict[str, ChildFile] = {}
        self.events: list[dict[str, object]] = []
        logs.mkdir(parents=True, exist_ok=True)

    def log_path(self, name: str) -> Path:
        return self.logs / f"{name.replace(':', '_').replace(' ', '_')}.log"

    def start(self, child: ChildFile) -> subprocess.Popen[bytes]:
        """Start ``rampnet <role> --config <file>`` (its output appended to its log), under the
        child's ``wrap`` command if one is given; an agent host with a pipe on its standard
        input for its commands."""
        prefix = list(self.wrap(child)) if self.wrap is not None else []
        proc = self._spawn(child.name, [*prefix, sys.executable, "-m", "rampnet.cli", child.role,
                                        "--config", str(child.path)],
                           commands=child.role == "agent-host")  # fmt: skip
        self.files[child.name] = child
        return proc

    def start_command(self, name: str, args: Sequence[str]) -> subprocess.Popen[bytes]:
        """Start ``rampnet <args>`` as child ``name`` (an observer, e.g. the dashboard, which
        has no config file and is never restarted by a fault event)."""
        return self._spawn(name, [sys.executable, "-m", "rampnet.cli", *args])

    def _spawn(
        self, name: str, argv: Sequence[str], commands: bool = False
    ) -> subprocess.Popen[bytes]:
        log = self.log_path(name).open("ab")
        proc = subprocess.Popen(
            list(argv),
            stdin=subprocess.PIPE if commands else None,
            stdout=log,
            stderr=subprocess.STDOUT,
            env=self.env,
            start_new_session=True,  # Ctrl-C reaches the launcher only; it stops the children
        )
        log.close()
        self.procs[name] = proc
        return proc

    def host_of(self, target: str) -> str | None:
        """The agent host running ``target`` (``agent:<meter>``), if an agent host does."""
        meter = target.removeprefix("agent:")
        if meter == target:
            return None
        return next((n for n, f in self.files.items() if f.role == "agent-host"
                     and meter in f.agents), None)  # fmt: skip

    def apply(self, event: ProcessEvent) -> None:
        """Kill (SIGKILL, with its descendants) or restart (same config file) a child; for an
        agent in an agent host, the host kills or restarts that agent (its command line)."""
        host = self.host_of(event.target) if event.target not in self.procs else None
        if host is not None:
            self._command(host, f"{event.action} {event.target.removeprefix('agent:')}")
            self.events.append({"event": str(event), "wall_unix_s": time.time(), "host": host})
            return
        proc = self.procs.get(event.target)
        if event.action == "kill" and proc is not None and proc.poll() is None:
            below = _descendants(proc.pid)
            proc.kill()
            _signal(below, signal.SIGKILL)
            proc.wait()
            psutil.wait_procs(below, timeout=5.0)
        elif event.action == "restart" and (proc is None or proc.poll() is not None):
            self.start(self.files[event.target])
        self.events.append({"event": str(event), "wall_unix_s": time.time()})

    def _command(self, name: str, line: str) -> None:
        """Write one command line to child ``name``'s standard input (a host gone: nothing)."""
        proc = self.procs.get(name)
        if proc is None or proc.stdin is None or proc.poll() is not None:
            return
        try:
            proc.stdin.write(line.encode() + b"\n")
            proc.stdin.flush()
        except OSError:  # it exited meanwhile
            pass

    def _close_commands(self) -> None:
        """Close every child's command pipe: a host waits for no more commands."""
        for proc in self.procs.values():
            if proc.stdin is not None and not proc.stdin.closed:
                try:
                    proc.stdin.close()
                except OSError:
                    pass

    def exit_codes(self) -> dict[str, int | None]:
        return {n: p.poll() for n, p in self.procs.items()}

    def dead(self) -> dict[str, int]:
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def last_error(self, name: str) -> str:
        """The child's ``rampnet: error: …`` line, else the last line of its log."""
        try:
            lines = self.log_path(name).read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        errors = [line for line in lines if line.startswith("rampnet: error:")]
        return (errors or lines or [""])[-1].strip()

    def stop(self, grace_s: float = 10.0) -> None:
        """Stop every child and its descendants.

        Waits up to ``grace_s`` (s) for all of them to exit, then sends SIGTERM to those left,
        and SIGKILL to those still left 5 s later.

        The children themselves are signalled and waited for through their ``Popen`` (which
        keeps their exit codes: psutil reaping them would leave ``Popen`` a code of 0), their
        descendants (found with psutil) through psutil. The agent hosts' command pipes are
        closed first.
        """
        self._close_commands()
        alive = [p for p in self.procs.values() if p.poll() is None]
        below = [d for p in alive for d in _descendants(p.pid)]
        wait_s = grace_s
        for sig in (None, signal.SIGTERM, signal.SIGKILL):
            alive = [p for p in alive if p.poll() is None]
            below = [d for d in below if d.is_running()]
            if not alive and not below:
                return
            if sig is not None:
                for p in alive:
                    p.send_signal(sig)
                _signal(below, sig)
            end = time.monotonic() + wait_s
            for p in alive:
                try:
                    p.wait(timeout=max(0.1, end - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
            _, below = psutil.wait_procs(below, timeout=max(0.1, end - time.monotonic()))
            wait_s = 5.0
