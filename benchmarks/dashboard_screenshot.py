"""A screenshot of the dashboard during a run (the README's picture, issue 28).

Starts ``rampnet launch ... --dashboard 127.0.0.1:PORT`` (any launch options after ``--``), opens
the page in a headless Chromium (Playwright on the system's Chromium, no browser download) as
soon as it serves, waits until the page shows step ``--at-step`` (or the run's last step), saves
a full-page PNG to ``--png`` and lets the run finish. Usage::

    python benchmarks/dashboard_screenshot.py --png docs/dashboard_glendale.png --at-step 20 -- \\
        --scenario glendale --controller sindyc-mpc --seed 1 --out results/dashboard_shot
    python benchmarks/dashboard_screenshot.py --png /tmp/single.png --at-step 4 -- \\
        --scenario single --duration 960 --burn-in 360 --pace 1 \\
        --controller dmd-mpc:examples/models/single_dmdc.json --out /tmp/shot_single
"""

from __future__ import annotations

import argparse
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--png", type=Path, required=True, help="the screenshot file")
    p.add_argument("--at-step", type=int, default=10, help="take it once the page shows this step")
    p.add_argument("--width", type=int, default=1400, help="browser width (px)")
    p.add_argument("launch", nargs=argparse.REMAINDER, help="-- then `rampnet launch` options")
    args = p.parse_args()
    options = args.launch[1:] if args.launch[:1] == ["--"] else args.launch
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    url = f"http://127.0.0.1:{port}/"
    cmd = [sys.executable, "-m", "rampnet.cli", "launch", *options, "--no-progress",
           "--dashboard", f"127.0.0.1:{port}"]  # fmt: skip
    launch = subprocess.Popen(cmd)
    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium") or shutil.which("chromium-browser") or "/usr/bin/chromium"
    try:
        while True:
            if launch.poll() is not None:
                sys.exit(f"launch exited (rc {launch.returncode}) before the dashboard served")
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                    break
            except OSError:
                time.sleep(0.2)
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": args.width, "height": 900})
            page.goto(url)
            shot = False
            while launch.poll() is None and not shot:
                step = page.text_content("#step") or ""
                alarms = page.eval_on_selector_all("#alarms li[data-kind]", "l => l.length")
                ended = "run ended" in (page.text_content("#alarms") or "")
                if (step.lstrip("-").isdigit() and int(step) >= args.at_step) or ended:
                    args.png.parent.mkdir(parents=True, exist_ok=True)
                    page.screenshot(path=str(args.png), full_page=True)
                    print(f"screenshot of step {step} ({alarms} alarms) in {args.png}")
                    shot = True
                time.sleep(0.3)
            browser.close()
        launch.wait()
    finally:
        if launch.poll() is None:
            launch.terminate()
            launch.wait()


if __name__ == "__main__":
    main()
