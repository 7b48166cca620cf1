"""Run every fault case of the distributed runtime on one scenario and tabulate the outcome.

The cases are the ones the test suite checks (``tests/rampnet/test_faults.py``) on a short
`single` run; here they run on any scenario. An MPC controller without a model file takes the
scenario's shipped model (``networks/models``: glendale) or the one bundled with this example
(``examples/models``: a DMDc model of `single`, see ``examples/models/README.md``). The table in
BENCHMARKS.md and the case study::

    python examples/fault_matrix.py --scenario single --duration 1800 --burn-in 360 \\
        --controller dmd-mpc --out results/faults_single
    python examples/fault_matrix.py --scenario glendale --controller dmd-mpc --out results/faults

Each case is one ``rampnet launch`` with ``--inject``; a rogue publisher runs beside the
``rogue`` case. Written: one folder per case with its results and ``fault_report.md``, and
``fault_matrix.csv`` / ``fault_matrix.md`` with, per case, steps run, steps on local fallback and
misses (over all meters), messages rejected by reason, data lost and TTS against the fault-free
run of the same seed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
from tabulate import tabulate
from tqdm import tqdm

from rampnet import networks
from rampnet.common.errors import BusError
from rampnet.common.wire.bus import free_tcp_endpoint
from rampnet.control.episode import run_episode
from rampnet.control.specs import MPC_KINDS, ControllerSpec
from rampnet.launch.config import LaunchConfig
from rampnet.launch.fault_plan import FaultPlan
from rampnet.launch.run import launch
from rampnet.networks import load_scenario

ROGUE = Path(__file__).resolve().parent / "rogue_publisher.py"
#: Models bundled with the examples, ``<scenario>_<kind>.json``.
EXAMPLE_MODELS = Path(__file__).resolve().parent / "models"


def default_model(scenario: str, kind: str) -> Path | None:
    """The shipped model of a bundled scenario, else the example's own, else None."""
    shipped = networks.bundled_model(scenario, kind)
    if shipped is not None:
        return shipped
    own = EXAMPLE_MODELS / f"{scenario}_{kind}.json"
    return own if own.is_file() else None


def cases(meter: str, steps: int) -> dict[str, list[str]]:
    """Fault case name -> ``--inject`` values, at steps that fit a run of ``steps`` steps."""
    a, b, c = max(1, steps // 5), max(2, steps // 3), max(3, steps // 2)
    return {
        "coordinator killed": [f"kill-coordinator@{a}"],
        "coordinator restarted": [f"kill-coordinator@{a}", f"restart-coordinator@{b}"],
        "coordinator too slow": [f"slow-coordinator:2.5s@{a}-{b}"],
        "lossy, slow bus (plans)": ["drop=0.3,delay=0.3s,seed=1"],
        "agent killed and restarted": [f"kill-agent:{meter}@{a}", f"restart-agent:{meter}@{b}"],
        "bridge killed": [f"kill-bridge@{c}"],
        "rogue publisher + garbage": [],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="single")
    parser.add_argument("--controller", default="dmd-mpc", help="an MPC (model file or shipped)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--duration", type=float)
    parser.add_argument("--burn-in", type=float)
    parser.add_argument("--pace", type=float, default=2.0, help="least wall s per step")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    changes = {k: v for k, v in (("duration_s", args.duration), ("burn_in_s", args.burn_in)) if v}
    scenario = scenario.with_control(**changes) if changes else scenario
    spec = ControllerSpec.parse(args.controller)
    if spec.is_mpc and spec.model_path is None:
        shipped = default_model(scenario.name, MPC_KINDS[spec.law])
        if shipped is None:
            parser.error(f"{args.controller} needs a model file for {scenario.name}")
        spec = dataclasses.replace(spec, model_path=shipped)
    started = time.perf_counter()
    free = run_episode(scenario, spec, args.seed).metrics.tts_veh_h
    rows = []
    for name, inject in tqdm(cases(scenario.meter_ids[0], scenario.control.steps).items(),
                             desc="fault cases", unit="case"):  # fmt: skip
        out = args.out / name.replace(" ", "_").replace(",", "").replace("+", "and")
        endpoint = free_tcp_endpoint()
        faults = FaultPlan.parse(inject, scenario.meter_ids)
        config = LaunchConfig(spec, seed=args.seed, faults=faults, pace_s=args.pace,
                              bridge_grace_s=5.0, listen=(endpoint,))  # fmt: skip
        rogue = None
        if not inject:
            rogue = subprocess.Popen([sys.executable, str(ROGUE), "--connect", endpoint,
                                      "--meters", ",".join(scenario.meter_ids)],
                                     stdout=subprocess.PIPE)  # fmt: skip
            config = dataclasses.replace(config, fault_report=True)
        try:
            launch(scenario, config, out, progress=False, baseline_tts_veh_h=free)
        except BusError:
            pass  # the bridge-killed case ends this way; its report is written
        finally:
            if rogue is not None:
                rogue.wait(timeout=60)
        report = json.loads((out / "fault_report.json").read_text())
        rejected = {}
        for counts in report["rejected"].values():
            for reason, n in counts.items():
                rejected[reason] = rejected.get(reason, 0) + n
        rows.append({
            "case": name, "faults": "; ".join(report["faults"]) or "rogue publisher",
            "steps_run": f"{report['steps_run']}/{report['steps_planned']}",
            "local_fallback_steps": sum(report["local_fallback_steps"].values()),
            "mpc_steps": sum(s.get("mpc", 0) for s in report["sources_per_meter"].values()),
            "misses": sum(report["misses"].values()),
            "rejected": ", ".join(f"{k} {v}" for k, v in sorted(rejected.items())) or "0",
            "late_plans": report["late_plans"], "data_lost": report["data_lost"],
            "tts_veh_h": report["tts_veh_h"], "tts_fault_free_veh_h": free,
            "tts_change_pct": report.get("tts_change_pct"),
            "exit_codes": " ".join(f"{k}={v}" for k, v in report["exit_codes"].items()
                                   if v not in (0, None)) or "all 0",
        })  # fmt: skip
    table = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out / "fault_matrix.csv", index=False)
    cells = [[f"{v:.2f}" if isinstance(v, float) else str(v) for v in row]
             for row in table.itertuples(index=False)]  # fmt: skip
    text = tabulate(cells, list(table.columns), tablefmt="github", disable_numparse=True)
    (args.out / "fault_matrix.md").write_text(text + "\n")
    machine = {"platform": platform.platform(), "python": platform.python_version(),
               "cpus": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M"),
               "command": " ".join(sys.argv), "model": str(spec.model_path),
               "wall_s": round(time.perf_counter() - started, 1)}  # fmt: skip
    (args.out / "machine.json").write_text(json.dumps(machine, indent=1) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
