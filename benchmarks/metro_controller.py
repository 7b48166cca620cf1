"""Benchmark: the coordinator's figures on a large network from one recorded run folder.

Three measurements, each in its own process so its memory is its own:

``identify``
    ``rampnet identify --library local`` on the folder's trajectories (one seed held out), timed
    from start to exit: wall and CPU time (s), the process's peak RSS (MiB), whether validation
    accepted the model, and its held-out 1- and 7-step RMSE against persistence (mean over
    stations, %).
``central:PRESET``
    The coordinator's step (:meth:`rampnet.coordinator.mpc.planning.Planner.plan`: estimators,
    linearisation, QP solves) on the held-out run's recorded states (its run file's
    measurements, written as soon as the run ends), one after the other as in
    the loop, timed around the call (``step_ms``) beside the solver's own time (``solve_ms``).
    Replayed, not closed loop: the plans do not act on the recorded states.
``district:K:PRESET``
    The same MPC in ``K`` districts (:class:`rampnet.coordinator.districts.scheme.DistrictMPC`,
    Jacobi, its default settings), all in one process: ``step_ms`` is every district's work in
    turn on one core, ``latency_ms`` the scheme's latency with one core per district (the
    slowest district per iteration, summed), as K district coordinators on the bus would see it
    before message delays.

The first state of every replay is left out of the step statistics (it builds the solver). Memory
per MPC mode: RSS after the imports, after loading the model, after building the planner(s),
and the peak (``ru_maxrss``), i.e. the coordinator's model and MPC without its Zenoh session::

    python benchmarks/metro_controller.py --folder results/metro_rec --holdout 102 \\
        --modes central:study,central:rampnet,district:8:rampnet --out results/metro_controller
    python benchmarks/metro_controller.py --table-from results/metro_controller

Writes ``<out>/identify.json``, ``<out>/steps.csv`` (one row per mode and state),
``<out>/memory.csv`` (one row per mode), ``<out>/run.json`` (command, machine, load, wall) and
``<out>/table.md`` (rebuilt from those files by ``--table-from``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))  # district_bus

STEP_FIELDS = (
    "mode",
    "k",
    "step_ms",
    "solve_ms",
    "latency_ms",
    "status",
    "iterations",
    "district_iterations",
    "messages",
)


def _rss_mib() -> float:
    import psutil

    return psutil.Process().memory_info().rss / 2**20


def parse_mode(mode: str) -> tuple[str, int, str]:
    """``central:PRESET`` or ``district:K:PRESET`` as (kind, districts, preset)."""
    parts = mode.split(":")
    if len(parts) == 2 and parts[0] == "central":
        return "central", 1, parts[1]
    if len(parts) == 3 and parts[0] == "district" and parts[1].isdigit() and int(parts[1]) >= 1:
        return "district", int(parts[1]), parts[2]
    raise ValueError(f"mode {mode!r}: expected central:PRESET or district:K:PRESET")


def _child(opts: argparse.Namespace) -> int:
    """One MPC mode on the recorded states; JSON lines on stdout (memory, then one per state)."""
    rss_start = _rss_mib()
    from district_bus import recorded_states

    from rampnet import networks
    from rampnet.control.districts import model_districts
    from rampnet.coordinator.districts.scheme import DistrictMPC
    from rampnet.coordinator.identification.model_io import load_model
    from rampnet.coordinator.mpc.planning import Planner, RampReadings
    from rampnet.coordinator.presets import mpc_config
    from rampnet.results.run_records import run_path

    kind, k_districts, preset = parse_mode(opts.child)
    path = run_path(opts.folder, opts.controller, opts.seed)
    scenario = networks.load_scenario(json.loads(path.read_text())["scenario_file"])
    states = recorded_states(path, opts.steps, first_k=-1)
    rss_imports = _rss_mib()
    model = load_model(opts.model)
    rss_model = _rss_mib()
    config = mpc_config(preset, scenario, opts.model)
    t = time.perf_counter()
    if kind == "central":
        planner: Any = Planner(model, config, linear=False)
    else:
        # boundaries as compare's district-mpc draws them (the default, cooperative scheme)
        planner = DistrictMPC(model, config, model_districts(scenario, model, k_districts))
    build_s = time.perf_counter() - t
    memory = {"mode": opts.child, "rss_start_mib": rss_start, "rss_imports_mib": rss_imports,
              "rss_model_mib": rss_model, "rss_built_mib": _rss_mib(), "build_s": build_s,
              "stations": len(scenario.station_ids), "meters": len(scenario.meter_ids)}  # fmt: skip
    print(json.dumps(memory), flush=True)
    for k, t_s, occ, applied, queue, served in states:
        ramps = RampReadings(queue, served)
        t = time.perf_counter()
        if kind == "central":
            solver = planner.plan(occ, applied, ramps).solver
        else:
            solver = planner.plan(occ, applied, ramps, k=k, t_s=t_s).solver
        step_s = time.perf_counter() - t
        row = {"mode": opts.child, "k": k, "step_ms": 1e3 * step_s,
               "solve_ms": 1e3 * float(solver.get("solve_time_s", np.nan)),
               "latency_ms": 1e3 * float(solver.get("latency_s", step_s)),
               "status": solver.get("status"), "iterations": solver.get("iterations"),
               "district_iterations": solver.get("district_iterations"),
               "messages": solver.get("messages")}  # fmt: skip
        print(json.dumps(row), flush=True)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"mode": opts.child, "peak_rss_mib": peak, "rss_end_mib": _rss_mib()}))
    return 0


def identify_outcome(model_out: Path) -> dict[str, Any]:
    """What ``rampnet identify`` wrote for ``model_out``: accepted or not, the validation's
    reasons and held-out mean RMSE (model and persistence, %), the fit's own time (s), the model
    file, its size and its library terms."""
    accepted = model_out.exists()
    stem = model_out.stem if accepted else f"{model_out.stem}.rejected"
    fitted = model_out if accepted else model_out.with_name(f"{stem}.json")
    report_file = model_out.with_name(f"{stem}.validation.json")
    report = json.loads(report_file.read_text()) if report_file.exists() else {}
    validation = report.get("validation", {})
    outcome: dict[str, Any] = {
        "accepted": accepted,
        "fit_time_s": report.get("fit_time_s"),
        "reasons": validation.get("reasons"),
        "mean_rmse_pct": validation.get("mean_rmse_pct"),
        "mean_persistence_rmse_pct": validation.get("mean_persistence_rmse_pct"),
        "model_file": str(fitted) if fitted.exists() else None,
        "model_bytes": fitted.stat().st_size if fitted.exists() else None,
    }
    info = report.get("fit_info", {})
    outcome["n_candidate_terms"] = info.get("n_candidate_terms")
    outcome["n_nonzero"] = info.get("n_nonzero")
    return outcome


def _identify(opts: argparse.Namespace, out: Path) -> dict[str, Any]:
    """Run ``rampnet identify`` on the folder's trajectories; its wall, CPU and peak memory."""
    import psutil

    exe = shutil.which("rampnet") or str(Path(sys.executable).with_name("rampnet"))
    model_out = out / "model" / "sindyc_local.json"
    model_out.parent.mkdir(parents=True, exist_ok=True)
    from rampnet.results.run_records import run_path

    spec = json.loads(run_path(opts.folder, opts.controller, opts.holdout).read_text())[
        "scenario_file"
    ]
    cmd = [exe, "identify", "--data", str(opts.folder / "trajectories"), "--library", "local",
           "--holdout", str(opts.holdout), "--threshold", str(opts.threshold),
           "--scenario", spec, "--out", str(model_out)]  # fmt: skip
    load = os.getloadavg()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    peak = 0.0
    with (out / "identify.log").open("w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
        handle = psutil.Process(proc.pid)
        while proc.poll() is None:
            try:
                peak = max(peak, handle.memory_info().rss / 2**20)
            except psutil.Error:
                pass
            time.sleep(0.2)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    result = {
        "command": cmd,
        "returncode": proc.returncode,
        "wall_s": wall,
        "cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
        "peak_rss_mib": max(peak, after.ru_maxrss / 1024),
        "load_average_before": list(load),
        "load_average_after": list(os.getloadavg()),
        **identify_outcome(model_out),
    }
    (out / "identify.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


def _run_mode(opts: argparse.Namespace, mode: str, model: Path) -> tuple[list[dict], dict]:
    cmd = [sys.executable, __file__, "--child", mode, "--folder", str(opts.folder),
           "--seed", str(opts.holdout), "--controller", opts.controller, "--model", str(model),
           "--steps", str(opts.steps)]  # fmt: skip
    rows: list[dict] = []
    memory: dict[str, Any] = {}
    load = os.getloadavg()
    t = time.perf_counter()
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True) as child:
        for line in child.stdout or ():
            if not line.startswith("{"):
                continue
            record = json.loads(line)
            if "step_ms" in record:
                rows.append(record)
                print(f"{mode} k={record['k']}: {record['step_ms']:.0f} ms", flush=True)
            else:
                memory.update(record)
    # a mode that fails or is stopped keeps the steps it timed, marked incomplete
    memory.update(wall_s=time.perf_counter() - t, load_before=list(load),
                  load_after=list(os.getloadavg()), returncode=child.returncode)  # fmt: skip
    if child.returncode != 0:
        print(f"mode {mode} exited with {child.returncode} after {len(rows)} states",
              file=sys.stderr)  # fmt: skip
    return rows, memory


def table(out: Path) -> str:
    """The Markdown table of a results folder (identify.json, steps.csv, memory.csv)."""
    lines = []
    ident_file = out / "identify.json"
    if ident_file.exists():
        ident = json.loads(ident_file.read_text())
        rmse = ident.get("mean_rmse_pct") or {}
        pers = ident.get("mean_persistence_rmse_pct") or {}
        lines += [
            "| identification | wall s | CPU s | peak RSS MiB | accepted | terms / non-zero | "
            "held-out RMSE 1 / 7 steps (persistence) % |",
            "|---|---|---|---|---|---|---|",
            f"| local library | {ident['wall_s']:.1f} | {ident['cpu_s']:.1f} | "
            f"{ident['peak_rss_mib']:.0f} | {'yes' if ident['accepted'] else 'no'} | "
            f"{ident.get('n_candidate_terms')} / {ident.get('n_nonzero')} | "
            f"{_pct(rmse.get('1'))} / {_pct(rmse.get('7'))} "
            f"({_pct(pers.get('1'))} / {_pct(pers.get('7'))}) |",
            "",
        ]
    steps_file = out / "steps.csv"
    if steps_file.exists():
        steps = pd.read_csv(steps_file)
        memory = pd.read_csv(out / "memory.csv").set_index("mode")
        lines += [
            "| MPC | steps | step median / p99 / max ms | solver median ms | latency, a core per "
            "district, median / p99 ms | statuses | RSS: model / built / peak MiB |",
            "|---|---|---|---|---|---|---|",
        ]
        for mode, rows in steps.groupby("mode", sort=False):
            timed = rows.iloc[1:]  # the first state builds the solver
            st, lat = timed["step_ms"].to_numpy(), timed["latency_ms"].to_numpy()
            statuses = ", ".join(f"{s}: {c}" for s, c in timed["status"].value_counts().items())
            mem = memory.loc[mode]
            code = mem.get("returncode", 0)
            stopped = " (stopped)" if pd.notna(code) and code != 0 else ""
            lines.append(
                f"| {mode}{stopped} | {len(timed)} | {np.median(st):.0f} / "
                f"{np.percentile(st, 99):.0f} / "
                f"{st.max():.0f} | {timed['solve_ms'].median():.0f} | "
                f"{np.median(lat):.0f} / {np.percentile(lat, 99):.0f} | {statuses} | "
                f"{mem['rss_model_mib']:.0f} / {mem['rss_built_mib']:.0f} / "
                f"{mem['peak_rss_mib']:.0f} |"
            )
    return "\n".join(lines) + "\n"


def _pct(value: float | None) -> str:
    return "–" if value is None else f"{value:.2f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--folder", type=Path,
                        help="rampnet compare results folder (ALINEA + dither)")  # fmt: skip
    parser.add_argument("--holdout", type=int, help="the seed held out of the fit and replayed")
    parser.add_argument("--controller", default="alinea", help="the recorded runs' controller")
    parser.add_argument("--threshold", default="2", help="identify's --threshold (default 2)")
    parser.add_argument("--modes", default="central:study,central:rampnet",
                        help="comma-separated central:PRESET and district:K:PRESET")  # fmt: skip
    parser.add_argument("--model", type=Path, help="a model file instead of identifying one")
    parser.add_argument("--steps", type=int, default=1000, help="most states replayed per mode")
    parser.add_argument("--out", type=Path, help="results folder")
    parser.add_argument("--table-from", type=Path, help="rebuild table.md of a results folder")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    parser.add_argument("--seed", type=int, help=argparse.SUPPRESS)
    opts = parser.parse_args(argv)
    if opts.child is not None:
        return _child(opts)
    if opts.table_from is not None:
        text = table(opts.table_from)
        (opts.table_from / "table.md").write_text(text)
        print(text, end="")
        return 0
    if opts.folder is None or opts.holdout is None or opts.out is None:
        parser.error("--folder, --holdout and --out are required (or --table-from)")
    modes = [m for m in opts.modes.split(",") if m]
    for mode in modes:
        try:
            parse_mode(mode)
        except ValueError as exc:
            parser.error(str(exc))
    opts.out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    run = {"argv": sys.argv, "machine": {"platform": platform.platform(),
           "cpus": os.cpu_count(), "python": platform.python_version()},
           "load_average_before": list(os.getloadavg())}  # fmt: skip
    model = opts.model
    if model is None:
        ident = _identify(opts, opts.out)
        print(json.dumps({k: ident[k] for k in ("wall_s", "cpu_s", "peak_rss_mib", "accepted")}))
        if ident["model_file"] is None:
            print("identify wrote no model: see identify.log", file=sys.stderr)
            return 1
        model = Path(ident["model_file"])
    rows, memory = [], []
    for mode in modes:
        mode_rows, mode_memory = _run_mode(opts, mode, model)
        rows += mode_rows
        memory.append(mode_memory)
        pd.DataFrame(rows, columns=list(STEP_FIELDS)).to_csv(opts.out / "steps.csv", index=False)
        pd.DataFrame(memory).to_csv(opts.out / "memory.csv", index=False)
    run.update(wall_s=time.perf_counter() - started, load_average_after=list(os.getloadavg()),
               model=str(model))  # fmt: skip
    (opts.out / "run.json").write_text(json.dumps(run, indent=2) + "\n")
    text = table(opts.out)
    (opts.out / "table.md").write_text(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
