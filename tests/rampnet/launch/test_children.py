"""The launcher's children: a stop or a kill ends each child and the processes it started."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import time
from pathlib import Path

import psutil
import pytest

from rampnet.launch.child_configs import ChildFile
from rampnet.launch.children import Children
from rampnet.launch.fault_plan import ProcessEvent

# A child that starts a grandchild deaf to SIGTERM, writes its PID, then sleeps.
_GRANDCHILD = "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); time.sleep(120)"
_CHILD = (
    "import pathlib, subprocess, sys, time\n"
    f"g = subprocess.Popen([sys.executable, '-c', {_GRANDCHILD!r}])\n"
    "pathlib.Path({pid_file!r}).write_text(str(g.pid))\n"
    "time.sleep(120)\n"
)


def _started(tmp_path: Path) -> tuple[Children, psutil.Process]:
    """A ``Children`` with one child ``c`` (run through ``wrap``), and that child's child."""
    pid_file = tmp_path / "grandchild.pid"
    script = _CHILD.format(pid_file=str(pid_file))
    children = Children(tmp_path / "logs", dict(os.environ),
                        wrap=lambda _: [sys.executable, "-c", script])  # fmt: skip
    children.start(ChildFile("c", "bridge", tmp_path / "unused.json"))
    give_up = time.monotonic() + 30
    while not pid_file.exists() or not pid_file.read_text():
        assert time.monotonic() < give_up, "the child did not start its grandchild"
        time.sleep(0.05)
    grandchild = psutil.Process(int(pid_file.read_text()))
    assert grandchild.ppid() == children.procs["c"].pid
    # the grandchild ignores SIGTERM once its interpreter is up: wait until it sleeps
    while grandchild.status() == psutil.STATUS_RUNNING:
        assert time.monotonic() < give_up
        time.sleep(0.05)
    return children, grandchild


def _clean_up(children: Children, grandchild: psutil.Process) -> None:
    child = children.procs["c"]
    if child.poll() is None:
        child.kill()
        child.wait()
    with contextlib.suppress(psutil.Error):  # psutil refuses a PID reused since
        grandchild.kill()


def _gone(proc: psutil.Process) -> bool:
    try:
        return proc.status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


def test_stop_terms_the_child_and_kills_a_descendant_that_stays(tmp_path: Path) -> None:
    children, grandchild = _started(tmp_path)
    try:
        started = time.monotonic()
        children.stop(grace_s=0.2)
        waited = time.monotonic() - started
        assert children.exit_codes() == {"c": -signal.SIGTERM}  # the child's own exit code
        assert _gone(grandchild)  # SIGTERM ignored: SIGKILL 5 s later
        assert 5.0 <= waited < 30.0
    finally:
        _clean_up(children, grandchild)


def test_a_kill_event_kills_the_child_and_its_descendants(tmp_path: Path) -> None:
    children, grandchild = _started(tmp_path)
    try:
        children.apply(ProcessEvent("kill", "c", 3))
        assert children.exit_codes() == {"c": -signal.SIGKILL}
        grandchild.wait(timeout=10)  # killed with it, not left re-parented and running
        assert _gone(grandchild)
        assert children.events[0]["event"] == "kill-c@3"
    finally:
        _clean_up(children, grandchild)


@pytest.mark.parametrize("grace_s", [0.0, 2.0])
def test_stop_of_children_that_are_gone_returns_at_once(tmp_path: Path, grace_s: float) -> None:
    children, grandchild = _started(tmp_path)
    try:
        children.apply(ProcessEvent("kill", "c", 0))
        started = time.monotonic()
        children.stop(grace_s=grace_s)
        assert time.monotonic() - started < 1.0
        assert children.exit_codes() == {"c": -signal.SIGKILL} and _gone(grandchild)
    finally:
        _clean_up(children, grandchild)
