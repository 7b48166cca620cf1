"""The page in a real headless Chromium against a live ``rampnet launch --dashboard`` on
`single`: it loads without console errors, lists every meter, its numbers change as steps
arrive, and with the coordinator killed mid-run (the fault plan) it shows the alarm and the
meter's source turning ``local`` within two steps. Skips (a failure in CI) without Chromium."""

from __future__ import annotations

import json
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from rampnet.common.wire.bus import free_tcp_endpoint
from tests.browsers import chromium

pytestmark = pytest.mark.timeout(600)
ROOT = Path(__file__).resolve().parents[3]
MODEL = ROOT / "examples" / "models" / "single_dmdc.json"
KILL_K = 3


def _wait_serving(url: str, proc: subprocess.Popen[bytes], timeout_s: float = 180.0) -> None:
    end = time.monotonic() + timeout_s
    while True:
        assert proc.poll() is None, "launch exited before the dashboard served"
        try:
            with urllib.request.urlopen(url + "api/snapshot", timeout=1.0):
                return
        except OSError:
            assert time.monotonic() < end, "the dashboard did not come up"
            time.sleep(0.2)


SAMPLE = """() => ({
  step: document.getElementById('step').textContent,
  meters: [...document.querySelectorAll('#meters tbody tr')].map(r => r.dataset.meter),
  rate: (document.querySelector('#meters tr[data-meter="M1"] .rate') || {}).textContent,
  source: (document.querySelector('#meters tr[data-meter="M1"] .source') || {}).textContent,
  occupancy: (document.querySelector('#stations tr .occupancy') || {}).textContent,
  alarms: [...document.querySelectorAll('#alarms li[data-kind]')].map(l => l.dataset.kind),
  strips: document.querySelectorAll('#spacetime canvas').length,
})"""


def test_the_page_follows_a_live_run_and_shows_the_coordinator_killed(tmp_path: Path) -> None:
    binary = chromium()
    sync_api = pytest.importorskip("playwright.sync_api")
    key = bytes(range(7, 39))
    (tmp_path / "key").write_text(key.hex())
    port = int(free_tcp_endpoint().rsplit(":", 1)[1])
    url = f"http://127.0.0.1:{port}/"
    cmd = [sys.executable, "-m", "rampnet.cli", "launch", "--scenario", "single", "--duration",
           "960", "--burn-in", "360", "--controller", f"dmd-mpc:{MODEL}", "--seed", "1",
           "--out", str(tmp_path / "run"), "--pace", "2", "--key-file", str(tmp_path / "key"),
           "--inject", f"kill-coordinator@{KILL_K}", "--dashboard", f"127.0.0.1:{port}",
           "--no-progress"]  # fmt: skip
    log = (tmp_path / "launch.log").open("wb")
    launch = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
    errors: list[str] = []
    samples: list[dict] = []
    try:
        _wait_serving(url, launch)
        with sync_api.sync_playwright() as p:
            browser = p.chromium.launch(executable_path=binary, args=["--no-sandbox"])
            page = browser.new_page()
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(url)
            end = time.monotonic() + 240
            while time.monotonic() < end:
                sample = page.evaluate(SAMPLE)
                if not samples or sample != samples[-1]:
                    samples.append(sample)
                if "bridge-stopped" in sample["alarms"]:
                    break
                time.sleep(0.2)
            html = page.content()
            # the page stays open while the dashboard stops after the run: it must let go of
            # the stream by itself (no broken stream, no refused reconnects in its console)
            assert launch.wait(timeout=240) == 0, (tmp_path / "launch.log").read_text()[-3000:]
            page.wait_for_timeout(1500)
            connection = page.text_content("#connection")
            browser.close()
    finally:
        if launch.poll() is None:
            launch.kill()
        log.close()
    assert errors == []
    assert connection == "run ended"
    assert samples and samples[-1]["meters"] == ["M1"]  # every meter of `single`
    assert samples[-1]["strips"] == 1  # one freeway
    steps = [int(s["step"]) for s in samples if s["step"].lstrip("-").isdigit()]
    assert len(set(steps)) >= 5 and steps == sorted(steps)  # the step advances, one by one
    assert len({s["rate"] for s in samples}) >= 3  # and the numbers with it
    assert len({s["occupancy"] for s in samples}) >= 3
    before = [s for s in samples if s["step"].lstrip("-").isdigit() and int(s["step"]) < KILL_K]
    assert any(s["source"] == "mpc" for s in before) and not any(s["alarms"] for s in before)
    shown = [s for s in samples if "coordinator-gone" in s["alarms"] and s["source"] == "local"]
    assert shown, samples
    assert int(shown[0]["step"]) <= KILL_K + 2  # alarm and local within two steps of the kill
    assert key.hex() not in html  # no secret on the page
    distributed = json.loads((tmp_path / "run" / "distributed.json").read_text())
    assert distributed["exit_codes"]["dashboard"] == 0  # it stopped by itself after the run
