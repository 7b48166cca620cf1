"""Shared fixtures: bundled scenarios are built once per session into a temporary cache; a
virtual display (Xvfb) for the sumo-gui tests.

With ``RAMPNET_NO_SKIPS=1`` (set by ``.ci/run``) every skip is reported as a failure: in CI a
test whose tool is missing (Chromium, openssl, CasADi, Xvfb) must not pass unnoticed.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from collections.abc import Generator, Iterator
from pathlib import Path

import pytest

NO_SKIPS = "RAMPNET_NO_SKIPS"


def _strict() -> bool:
    return os.environ.get(NO_SKIPS, "") not in ("", "0")


def _fail_skip(report: pytest.TestReport | pytest.CollectReport) -> None:
    if report.skipped and not hasattr(report, "wasxfail") and _strict():
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr
        report.outcome = "failed"
        report.longrepr = f"skipped, and {NO_SKIPS} is set (a skip is a failure): {reason}"


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(
    item: pytest.Item, call: pytest.CallInfo[None]
) -> Generator[None, pytest.TestReport, pytest.TestReport]:
    report = yield
    _fail_skip(report)
    return report


@pytest.hookimpl(wrapper=True)
def pytest_make_collect_report(
    collector: pytest.Collector,
) -> Generator[None, pytest.CollectReport, pytest.CollectReport]:
    report = yield
    _fail_skip(report)
    return report


@pytest.fixture(scope="session", autouse=True)
def _network_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Keep test builds out of the user's cache unless RAMPNET_CACHE is set already."""
    if "RAMPNET_CACHE" not in os.environ:
        os.environ["RAMPNET_CACHE"] = str(tmp_path_factory.mktemp("rampnet-cache"))
    return Path(os.environ["RAMPNET_CACHE"])


def _start_xvfb(binary: str, number: int) -> subprocess.Popen[bytes] | None:
    """Xvfb on display ``:number``, once its socket is there; None if it did not come up."""
    socket = Path(f"/tmp/.X11-unix/X{number}")
    proc = subprocess.Popen(
        [binary, f":{number}", "-screen", "0", "1280x800x24", "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    give_up = time.monotonic() + 15.0
    while proc.poll() is None and not socket.exists() and time.monotonic() < give_up:
        time.sleep(0.05)
    if proc.poll() is None and socket.exists():
        return proc
    proc.kill()
    proc.wait()
    return None


@pytest.fixture(scope="session")
def _xvfb() -> Iterator[str]:
    """A virtual display for the session (Xvfb on the first free display number from :90)."""
    binary = shutil.which("Xvfb")
    if binary is None:
        pytest.skip("Xvfb not found (apt-get install xvfb): the sumo-gui tests need a display")
    for number in range(90, 200):
        if Path(f"/tmp/.X{number}-lock").exists() or Path(f"/tmp/.X11-unix/X{number}").exists():
            continue
        proc = _start_xvfb(binary, number)
        if proc is None:  # taken meanwhile, say
            continue
        try:
            yield f":{number}"
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        return
    raise RuntimeError("Xvfb: no free display number in :90-:199")


@pytest.fixture
def display(_xvfb: str, monkeypatch: pytest.MonkeyPatch) -> str:
    """``$DISPLAY`` set to the session's virtual display for this test (and its children)."""
    monkeypatch.setenv("DISPLAY", _xvfb)
    return _xvfb
