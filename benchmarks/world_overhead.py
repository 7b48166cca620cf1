"""Benchmark: wall time per simulated hour, and the world's overhead over raw libsumo stepping.

For each scenario, on the same SUMO inputs, options and seed, each variant in its own subprocess
(libsumo holds one simulation per process), one after the other, ``--repeat`` times:

* ``raw``: libsumo started on the scenario's files plus the world's generated loop file, every
  meter's light held at the state the world gives it at r_max (the light's held state with the
  ramp links green), advanced to the end by a single ``simulationStep(end)``: no per-step Python
  calls at all;
* ``env``: the PettingZoo ParallelEnv over the whole run (burn-in + analysis window) with every
  meter at r_max (no red), with all its per-step measurement, including the E1-equivalent
  occupancy reading (:mod:`rampnet.sim.loop_reading`), and per-interval actuation;
* ``env_no_e1``: the same env with the occupancy reading's per-step work switched off
  (``LoopIntervalReader.after_step`` replaced by a no-op in that subprocess; its occupancies are
  then wrong, the traffic is not affected): ``env`` − ``env_no_e1`` is what the reading costs;
* ``raw_steps`` (optional, ``--variants``): ``raw`` advanced one ``simulationStep()`` at a time
  with no other call: what stepping from Python costs by itself.

Like for like: every timed span starts before ``libsumo.start`` and ends after the last step, so
all variants include SUMO's start-up (network and route loading; reported separately for
``raw``) and none includes building the run files or closing SUMO. The same traffic is checked,
not assumed: every run writes SUMO's own ``--statistic-output`` (with
``--duration-log.statistics`` for the trip statistics, in every variant), and the vehicles loaded,
inserted, running, waiting, the teleports and the trip statistics (count, total duration, route
length, waiting time) must be equal across the variants of a scenario (``same_traffic``; a
difference is printed and the ratio is then not a clean overhead figure).

The runs go one after the other: one SUMO process at a time. Usage::

    python benchmarks/world_overhead.py --scenarios single,corridor:25,glendale --repeat 1 \\
        --out results/bench_world
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import statistics
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

_RAW = """
import json, pathlib, sys, tempfile, time
import libsumo
from rampnet.networks import load_scenario
from rampnet.networks.check import check_network
from rampnet.sim.backend import sumo_binary
from rampnet.sim.runfiles import write_run_files
scn = load_scenario(sys.argv[1])
index = check_network(scn)
add = write_run_files(scn, index, pathlib.Path(tempfile.mkdtemp()))
end = scn.control.burn_in_s + scn.control.duration_s
dt = scn.sumo.step_length_s
states = {}
for links in index.meters:  # the world's program at r_max: held state, ramp links green
    chars = list(states.get(links.tls, index.tls_held_state[links.tls]))
    for i in links.ramp_links:
        chars[i] = links.green_state
    states[links.tls] = "".join(chars)
t0 = time.perf_counter()
libsumo.start([sumo_binary(), "-n", str(scn.sumo.net),
               "-r", ",".join(map(str, scn.sumo.routes)), "-a", ",".join(map(str, add)),
               "--step-length", f"{dt:g}", "--begin", "0", "--end", f"{end:g}",
               "--seed", "1", "--no-step-log", "true", "--no-warnings", "true",
               "--duration-log.disable", "true", *scn.sumo.extra_args,
               "--statistic-output", sys.argv[2], "--duration-log.statistics", "true"])
for tls, state in states.items():
    libsumo.trafficlight.setRedYellowGreenState(tls, state)
t1 = time.perf_counter()
if sys.argv[3] == "steps":
    for _ in range(round(end / dt)):
        libsumo.simulationStep()
else:
    libsumo.simulationStep(end)
wall = time.perf_counter() - t0
libsumo.close()
print(json.dumps({"wall_s": wall, "startup_s": t1 - t0, "sim_s": end}))
"""

_ENV = """
import json, pathlib, sys, time
from rampnet import sim
if sys.argv[3] == "no_e1":
    from rampnet.sim.loop_reading import LoopIntervalReader
    LoopIntervalReader.after_step = lambda self, api, t_now_s: None
env = sim.parallel_env(sys.argv[1], sumo_args=("--statistic-output", sys.argv[2],
                                                "--duration-log.statistics", "true"))
# a world without an output folder drops SUMO's output options: give it the statistic file's
env.world.output_dir = pathlib.Path(sys.argv[2]).parent.resolve()
c = env.scenario.control
t0 = time.perf_counter()
env.reset(seed=1)
while env.agents:
    env.step({a: [c.r_max_veh_h] for a in env.agents})
wall = time.perf_counter() - t0
env.close()
print(json.dumps({"wall_s": wall, "startup_s": float("nan"), "sim_s": c.burn_in_s + c.duration_s}))
"""

#: What SUMO's statistic output must agree on between the variants of one scenario.
_TRAFFIC = {
    "vehicles": ("loaded", "inserted", "running", "waiting"),
    "teleports": ("total",),
    "vehicleTripStatistics": ("count", "routeLength", "duration", "waitingTime"),
}


def traffic(path: Path) -> dict[str, str]:
    """The traffic figures of a SUMO ``--statistic-output`` file (as SUMO wrote them)."""
    root = ET.parse(path).getroot()
    out = {}
    for tag, keys in _TRAFFIC.items():
        el = root.find(tag)
        if el is None:
            raise RuntimeError(f"{path}: no <{tag}> in SUMO's statistic output")
        out.update({f"{tag}.{k}": el.get(k, "") for k in keys})
    return out


def run_variant(variant: str, spec: str, out: Path, index: int) -> dict[str, object]:
    """One timed run in a subprocess; its wall time, start-up, traffic figures and load."""
    stats = out / f"{spec.replace(':', '_')}_{variant}_{index}.statistics.xml"
    code = _RAW if variant.startswith("raw") else _ENV
    mode = {"env_no_e1": "no_e1", "raw_steps": "steps"}.get(variant, "full")
    load0 = os.getloadavg()[0]
    done = subprocess.run([sys.executable, "-c", code, spec, str(stats), mode],
                          capture_output=True, text=True)  # fmt: skip
    if done.returncode:
        raise RuntimeError(f"{variant} on {spec} failed (rc {done.returncode}):\n{done.stderr}")
    row = json.loads(done.stdout.strip().splitlines()[-1])
    return {"scenario": spec, "variant": variant, "repeat": index, **row,
            "load_1min_before": load0, "load_1min_after": os.getloadavg()[0],
            **traffic(stats)}  # fmt: skip


def summarise(spec: str, runs: list[dict[str, object]]) -> dict[str, object]:
    """Medians per variant, the ratios, and whether every run had the same traffic."""
    variants = dict.fromkeys(r["variant"] for r in runs)
    by = {v: [r for r in runs if r["variant"] == v] for v in variants}
    med = {v: statistics.median(float(r["wall_s"]) for r in rs) for v, rs in by.items()}
    sim_h = float(runs[0]["sim_s"]) / 3600.0
    keys = [k for k in runs[0] if k.split(".")[0] in _TRAFFIC]
    reference = {k: runs[0][k] for k in keys}
    differing = sorted({k for r in runs for k in keys if r[k] != reference[k]})
    row: dict[str, object] = {
        "scenario": spec,
        "sim_h": sim_h,
        "runs_per_variant": len(by["raw"]),
        "raw_startup_s": statistics.median(float(r["startup_s"]) for r in by["raw"]),
    }
    for v, wall in med.items():
        row[f"{v}_s_per_sim_h"] = wall / sim_h
    for v, wall in med.items():
        if v != "raw":
            row[f"{v}_over_raw"] = wall / med["raw"]
    if "env" in med and "env_no_e1" in med:
        row["e1_reading_share_of_raw"] = (med["env"] - med["env_no_e1"]) / med["raw"]
    row["same_traffic"] = not differing
    row["differing"] = " ".join(differing)
    row.update({k: reference[k] for k in keys})
    loads = [float(r[k]) for r in runs for k in ("load_1min_before", "load_1min_after")]
    row["load_1min_range"] = f"{min(loads):.2f}-{max(loads):.2f}"
    return row


def _write_csv(path: Path, rows: list[dict[str, object]]) -> None:
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", default="single,corridor:25,glendale")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument(
        "--variants",
        default="raw,env,env_no_e1",
        help="comma-separated, raw first: raw, env, env_no_e1, raw_steps",
    )
    parser.add_argument("--out", type=Path, default=Path("results/bench_world"))
    args = parser.parse_args()
    from tqdm import tqdm

    from rampnet import networks

    args.out.mkdir(parents=True, exist_ok=True)
    variants = [v for v in args.variants.split(",") if v]
    unknown = set(variants) - {"raw", "env", "env_no_e1", "raw_steps"}
    if unknown or not variants or variants[0] != "raw":
        parser.error(f"--variants must start with raw and name known variants, got {variants}")
    specs = [s for s in args.scenarios.split(",") if s]
    for spec in specs:  # build the networks outside the timed runs
        networks.resolve(spec)
    machine = {
        "platform": platform.platform(), "python": platform.python_version(),
        "cpus": str(os.cpu_count()), "date": time.strftime("%Y-%m-%d %H:%M"),
        "command": " ".join(sys.argv),
    }  # fmt: skip
    (args.out / "machine.json").write_text(json.dumps(machine, indent=1) + "\n")
    runs, summary = [], []
    bar = tqdm(total=len(variants) * args.repeat * len(specs), desc="world overhead", unit="run")
    for spec in specs:
        mine = []
        for index in range(args.repeat):
            for variant in variants:  # alternating, so slow drifts in the load hit every variant
                bar.set_postfix_str(f"{spec} {variant}")
                mine.append(run_variant(variant, spec, args.out, index))
                bar.update()
                _write_csv(args.out / "runs.csv", runs + mine)
        runs += mine
        summary.append(summarise(spec, mine))
        _write_csv(args.out / "summary.csv", summary)
        print(json.dumps(summary[-1]), flush=True)
    bar.close()
    print(f"wrote {args.out / 'summary.csv'} and {args.out / 'runs.csv'}")


if __name__ == "__main__":
    main()
