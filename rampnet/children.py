"""The processes ``rampnet launch`` starts: each ``rampnet <role> --config FILE``, its log, and a
clean stop for all of them."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from rampnet.child_configs import ChildFile
from rampnet.fault_plan import ProcessEvent

__all__ = ["Children"]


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
        child's ``wrap`` command if one is given."""
        log = self.log_path(child.name).open("ab")
        prefix = list(self.wrap(child)) if self.wrap is not None else []
        proc = subprocess.Popen(
            [*prefix, sys.executable, "-m", "rampnet.cli", child.role, "--config", str(child.path)],
            stdout=log,
            stderr=subprocess.STDOUT,
            env=self.env,
            start_new_session=True,  # Ctrl-C reaches the launcher only; it stops the children
        )
        log.close()
        self.procs[child.name] = proc
        self.files[child.name] = child
        return proc

    def apply(self, event: ProcessEvent) -> None:
        """Kill (SIGKILL) or restart (same config file) a child."""
        proc = self.procs.get(event.target)
        if event.action == "kill" and proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        elif event.action == "restart" and (proc is None or proc.poll() is not None):
            self.start(self.files[event.target])
        self.events.append({"event": str(event), "wall_unix_s": time.time()})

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
        """Wait up to ``grace_s`` for every child, then SIGTERM, then SIGKILL."""
        end = time.monotonic() + grace_s
        for sig in (None, signal.SIGTERM, signal.SIGKILL):
            alive = [p for p in self.procs.values() if p.poll() is None]
            if not alive:
                return
            for p in alive:
                if sig is not None:
                    p.send_signal(sig)
            for p in alive:
                try:
                    p.wait(timeout=max(0.1, end - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
            end = time.monotonic() + 5.0
