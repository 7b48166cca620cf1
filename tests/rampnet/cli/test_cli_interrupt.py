"""Ctrl-C in ``rampnet compare``: one line saying what finished and that ``--resume`` continues,
exit code 130, the finished runs' files kept and the workers gone (short SUMO runs on
``single``, one worker)."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import rampnet

ROOT = Path(rampnet.__file__).resolve().parent.parent


def _wait_for(condition: Callable[[], bool], limit_s: float) -> bool:
    """Poll ``condition`` until it holds or ``limit_s`` passed."""
    end = time.monotonic() + limit_s
    while not condition():
        if time.monotonic() > end:
            return False
        time.sleep(0.1)
    return True


def _alive(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "State:\tZ" not in status


def test_ctrl_c_says_what_finished_and_exits_130(tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    env = {**os.environ, "PYTHONPATH": path}
    compare = subprocess.Popen(
        [sys.executable, "-m", "rampnet.cli", "compare", "--scenario", "single", "--controllers",
         "none", "--seeds", "1,2,3,4,5,6", "--duration", "240", "--burn-in", "120", "--jobs", "1",
         "--no-progress", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        # A shell running the tests in the background may have SIGINT ignored; a terminal's
        # Ctrl-C is not.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    try:
        assert _wait_for(lambda: any(out.glob("runs/*.json")), 300)
        found = subprocess.run(["pgrep", "-P", str(compare.pid)], capture_output=True, text=True)
        workers = [int(p) for p in found.stdout.split()]
        compare.send_signal(signal.SIGINT)
        _, err = compare.communicate(timeout=60)
    finally:
        compare.kill()
    assert compare.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    expected = (
        r"rampnet: interrupted: (\d) of 6 runs finished, their files kept in (.+); "
        r"run the same command with --resume to continue"
    )
    match = re.fullmatch(expected, lines[0])
    assert match is not None, lines[0]
    done = int(match[1])
    assert 1 <= done < 6 and match[2] == str(out)
    assert len(list(out.glob("runs/*.json"))) == done
    assert workers and _wait_for(lambda: not any(_alive(p) for p in workers), 15), workers
