"""Benchmark: what ``rampnet launch --dashboard`` costs the run (issue 28).

Alternating, ``--repeat`` times, the same ``rampnet launch`` (scenario, controller, seed, window)

* ``without``: no dashboard;
* ``with``: ``--dashboard 127.0.0.1:PORT`` and, unless ``--no-browser``, a headless Chromium
  (Playwright on the system's Chromium) keeping the page open for the whole run, so the page's
  event stream is served as an operator would have it.

From each run: the plan latency the bridge measured (``distributed.json``: measurement published
→ applied rate received, p50/p99/max over every step and meter), the bridge's wall time
(``bridge/bridge.json``), the launch's wall time and the share of steps on plan. Written into
``--out``: ``dashboard_cost.csv`` (one row per run), ``dashboard_cost.json`` (the runs, the
medians per side and the ratios with / without, the machine) and ``dashboard_cost.md`` (the
table for BENCHMARKS.md). The runs go one after the other: one SUMO process at a time.

Usage::

    python benchmarks/dashboard_cost.py --scenario glendale --controller sindyc-mpc \\
        --repeat 2 --out results/dashboard_cost
    python benchmarks/dashboard_cost.py --scenario single --duration 960 --burn-in 360 \\
        --controller dmd-mpc:examples/models/single_dmdc.json --repeat 1 --out results/dc_single
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import shutil
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _keep_page_open(url: str, launch: subprocess.Popen[bytes], seen: dict[str, Any]) -> None:
    """Open ``url`` in headless Chromium as soon as it serves and keep it until the run ends."""
    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium") or shutil.which("chromium-browser") or "/usr/bin/chromium"
    while launch.poll() is None:
        try:
            with socket.create_connection(("127.0.0.1", int(url.rsplit(":", 1)[1].strip("/"))),
                                          timeout=0.5):  # fmt: skip
                break
        except OSError:
            time.sleep(0.2)
    if launch.poll() is not None:
        return
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
        page = browser.new_page()
        errors: list[str] = []
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.goto(url)
        seen["page_opened"] = True
        while launch.poll() is None:
            try:
                seen["last_step_shown"] = page.text_content("#step", timeout=1000)
            except Exception:  # the dashboard stops a second after the run: the page goes
                break
            time.sleep(1.0)
        seen["console_errors"] = errors
        browser.close()


def one_run(args: argparse.Namespace, side: str, i: int, out: Path) -> dict[str, Any]:
    """One ``rampnet launch``, with or without the dashboard; its figures."""
    run_dir = out / f"{side}_{i}"
    cmd = [sys.executable, "-m", "rampnet.cli", "launch", "--scenario", args.scenario,
           "--controller", args.controller, "--seed", str(args.seed), "--out", str(run_dir),
           "--no-progress"]  # fmt: skip
    if args.duration:
        cmd += ["--duration", repr(args.duration)]
    if args.burn_in is not None:
        cmd += ["--burn-in", repr(args.burn_in)]
    seen: dict[str, Any] = {}
    browser = None
    if side == "with":
        port = _free_port()
        cmd += ["--dashboard", f"127.0.0.1:{port}"]
    t0 = time.perf_counter()
    with (out / f"{side}_{i}.log").open("w") as log:
        launch = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
        if side == "with" and not args.no_browser:
            page_url = f"http://127.0.0.1:{port}/"
            browser = threading.Thread(target=_keep_page_open, args=(page_url, launch, seen))
            browser.start()
        code = launch.wait()
    wall = time.perf_counter() - t0
    if browser is not None:
        browser.join(timeout=60)
    if code:
        raise RuntimeError(f"{' '.join(cmd)} failed (rc {code}); see {out}/{side}_{i}.log")
    dist = json.loads((run_dir / "distributed.json").read_text())
    bridge = json.loads((run_dir / "bridge" / "bridge.json").read_text())
    lat = dist["latency_s"]
    return {
        "side": side,
        "repeat": i,
        "launch_wall_s": wall,
        "bridge_wall_s": bridge["wall_s"],
        "latency_p50_ms": 1000 * lat["p50"],
        "latency_p99_ms": 1000 * lat["p99"],
        "latency_max_ms": 1000 * lat["max"],
        "steps": dist["steps"],
        "plan_share": dist["plan_share"],
        "page_open": bool(seen.get("page_opened")),
        # after the run the dashboard stops and the page's event stream fails to reconnect:
        # those errors count here too
        "page_console_errors": "; ".join(seen.get("console_errors", []))[:500],
        "load_1min": os.getloadavg()[0],
    }


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Median per side of every figure, and the ratios with / without."""
    figures = ("launch_wall_s", "bridge_wall_s", "latency_p50_ms", "latency_p99_ms",
               "latency_max_ms")  # fmt: skip
    med = {side: {f: statistics.median(r[f] for r in rows if r["side"] == side) for f in figures}
           for side in ("without", "with")}  # fmt: skip
    ratio = {f: med["with"][f] / med["without"][f] if med["without"][f] else None for f in figures}
    return {"median": med, "ratio_with_over_without": ratio}


def markdown(summary: dict[str, Any], args: argparse.Namespace, n: int) -> str:
    med, ratio = summary["median"], summary["ratio_with_over_without"]
    lines = [f"`{args.scenario}`, `{args.controller}`, seed {args.seed}, median of {n} run(s) "
             f"per side{'' if args.no_browser else ', a headless Chromium on the page'}:", "",
             "| | without dashboard | with dashboard | with / without |",
             "|---|---|---|---|"]  # fmt: skip
    names = {"latency_p50_ms": "plan latency p50 (ms)", "latency_p99_ms": "plan latency p99 (ms)",
             "latency_max_ms": "plan latency max (ms)", "bridge_wall_s": "bridge wall time (s)",
             "launch_wall_s": "launch wall time (s)"}  # fmt: skip
    for f, name in names.items():
        r = ratio[f]
        lines.append(f"| {name} | {med['without'][f]:.1f} | {med['with'][f]:.1f} | "
                     f"{'–' if r is None else f'{r:.3f}'} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="glendale")
    p.add_argument("--controller", default="sindyc-mpc")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--duration", type=float, default=None)
    p.add_argument("--burn-in", type=float, default=None)
    p.add_argument("--repeat", type=int, default=1)
    p.add_argument("--no-browser", action="store_true", help="serve the page, open no browser")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for i in range(args.repeat):
        for side in ("without", "with") if i % 2 == 0 else ("with", "without"):
            rows.append(one_run(args, side, i, args.out))
            print(json.dumps(rows[-1]), flush=True)
    with (args.out / "dashboard_cost.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    summary = summarise(rows)
    doc = {"args": {k: str(v) for k, v in vars(args).items()}, "runs": rows, **summary,
           "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                       "platform": platform.platform()}}  # fmt: skip
    (args.out / "dashboard_cost.json").write_text(json.dumps(doc, indent=1))
    table = markdown(summary, args, args.repeat)
    (args.out / "dashboard_cost.md").write_text(table)
    print(table)


if __name__ == "__main__":
    main()
