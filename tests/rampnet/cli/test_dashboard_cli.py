"""``rampnet dashboard`` and ``launch --dashboard`` on the command line: a bad address or a port
in use stops them with a message naming the value."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
MODEL = ROOT / "examples" / "models" / "single_dmdc.json"


def rampnet(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rampnet.cli", *args], capture_output=True,
                          text=True, timeout=120, cwd=ROOT)  # fmt: skip


@pytest.mark.parametrize("command", [["dashboard", "--bind"], ["launch", "--scenario", "single",
                                     "--out", "unused", "--dashboard"]])  # fmt: skip
def test_a_bad_address_names_the_value(command) -> None:
    done = rampnet(*command, "localhost:http")
    assert done.returncode == 2
    assert "dashboard address 'localhost:http' is not [HOST:]PORT" in done.stderr


def test_a_port_in_use_names_the_address(tmp_path: Path) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        dashboard = rampnet("dashboard", "--bind", f"127.0.0.1:{port}")
        launch = rampnet("launch", "--scenario", "single", "--controller", f"dmd-mpc:{MODEL}",
                         "--out", str(tmp_path / "run"), "--dashboard", str(port))  # fmt: skip
    assert dashboard.returncode == 2
    assert f"dashboard cannot serve on 127.0.0.1:{port}: the port is in use" in dashboard.stderr
    assert launch.returncode == 2
    assert f"--dashboard 127.0.0.1:{port}: cannot serve on it: the port is in use" in launch.stderr
    assert not (tmp_path / "run").exists()  # refused before anything started
