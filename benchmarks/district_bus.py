"""The district MPC on the bus: one process per district, boundary messages over Zenoh.

Replays recorded network states (a ``rampnet compare`` run file's measurements, or the synthetic
corridor's) to K district nodes (:mod:`rampnet.coordinator.districts.node`), each in its own
process with its own Zenoh session (peers on explicit ``tcp/127.0.0.1`` endpoints, multicast
scouting off), and measures per step: the latency from publishing the state to the last
district's plan, the messages on the bus (boundary predictions and plans) and what each node
spent solving and waiting. The same states go through the in-process scheme with the same
settings (fixed iterations, tolerances 0), and the rates are compared: the bus version sends the
in-process version's message and should take its decisions.

Replayed, not closed-loop: the rates do not act on the recorded states, so the figure is the
control loop's cost per step, not its traffic result (that is ``rampnet compare``'s)::

    python benchmarks/district_bus.py --scenario corridor:6 --model model.json \\
        --run results/runs/<district-mpc run>.json --districts 2 --iterations 3 \\
        --out benchmarks/results/district_mpc_corridor6/bus.json
    python benchmarks/district_bus.py --synthetic 8 --districts 2 --steps 10   # no SUMO at all
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rampnet.common.wire.bus import BusConfig, Inbox, Outbox, free_tcp_endpoint
from rampnet.common.wire.protocol import Codec, EndOfRun, NetworkState, Plan
from rampnet.coordinator.districts.node import node_process
from rampnet.coordinator.districts.scheme import DistrictMPC, DistrictSettings
from rampnet.coordinator.districts.split import DistrictSplit
from rampnet.coordinator.mpc import MPCConfig
from rampnet.coordinator.mpc.planning import RampReadings

__all__ = ["State", "bus_run", "in_process", "recorded_states", "synthetic_case"]

#: One replayed step: (k, t_s, occupancy %, applied rates veh/h, ramp queues veh, served veh/h).
State = tuple[int, float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def recorded_states(run_file: Path, steps: int | None = None, first_k: int = 0) -> list[State]:
    """The measurements from step ``first_k`` on (default: the controlled steps, k >= 0; -1 adds
    the last burn-in interval) of a ``rampnet compare`` run file."""
    from rampnet.sim.measurement import IntervalMeasurement

    record = json.loads(Path(run_file).read_text(encoding="utf-8"))
    out: list[State] = []
    for raw in record["measurements"]:
        m = IntervalMeasurement.from_record(raw)
        if m.k < first_k:
            continue
        out.append((m.k, m.t_end_s, m.occupancy_pct, m.rate_veh_h, m.ramp_queue_veh,
                    m.served_veh_h))  # fmt: skip
    return out[:steps] if steps else out


def synthetic_case(n: int, k: int, steps: int) -> tuple[Any, MPCConfig, DistrictSplit, list[State]]:
    """A network-local SINDYc model of the synthetic n-cell corridor, the ramp-aware MPC, its
    split into ``k`` districts and ``steps`` states of a held-out run."""
    from rampnet.coordinator.districts.split import split_districts
    from rampnet.coordinator.identification.sindyc import SINDYcConfig, SINDYcModel
    from rampnet.coordinator.identification.synthetic import (
        CorridorConfig,
        corridor_dataset,
        corridor_topology,
        simulate_corridor,
    )

    config = CorridorConfig(n=n, steps=max(30, steps))
    top = corridor_topology(n)
    model = SINDYcModel.fit(corridor_dataset(config, range(8)),
                            SINDYcConfig(library="local", neighbourhood=2), top)  # fmt: skip
    meters = dict(zip(top.meter_ids, top.station_ids, strict=True))
    split = split_districts([list(top.station_ids)], meters, top, k, distance=4)
    mpc = MPCConfig(horizon=4, target=15.0, ramp_queues=True, queue_limits=60.0,
                    queue_penalty=5.0, queue_limits_where="reachable")  # fmt: skip
    traj = simulate_corridor(config, 200)
    states = [(t, 120.0 * (t + 1), traj.x[t], traj.u[t], np.full(n, 10.0), traj.u[t] * 0.95)
              for t in range(steps)]  # fmt: skip
    return model, mpc, split, states


def in_process(
    model: Any, config: MPCConfig, split: DistrictSplit, settings: DistrictSettings,
    states: Sequence[State],
) -> tuple[np.ndarray, list[dict[str, object]]]:  # fmt: skip
    """The in-process scheme's rates (steps, m) and solver records on ``states``."""
    mpc = DistrictMPC(model, config, split, settings)
    rates, records = [], []
    for k, t_s, occ, applied, queue, served in states:
        step = mpc.plan(occ, applied, RampReadings(queue, served), k=k, t_s=t_s)
        rates.append(step.rates_veh_h)
        records.append(step.solver)
    return np.array(rates), records


def bus_run(
    model: Any, config: MPCConfig, split: DistrictSplit, settings: DistrictSettings,
    states: Sequence[State], *, wait_s: float = 10.0, settle_s: float = 2.0,
) -> dict[str, Any]:  # fmt: skip
    """Run one node per district in its own process and replay ``states`` to them.

    Returns
    -------
    dict
        ``rates`` (steps, m) as the plans gave them, ``latency_s`` per step (state published
        to the last plan received), ``bus_messages`` per step (boundary predictions and plans
        the nodes published), ``nodes`` (each node's stats) and ``missing_plans``.
    """
    driver_ep = free_tcp_endpoint()
    endpoints = [free_tcp_endpoint() for _ in split.districts]
    prefix = f"district-bench-{int(time.time() * 1000) % 10**9}"
    ctx = mp.get_context("spawn")
    ids = [d.id for d in split.districts]
    with ctx.Pool(len(ids)) as pool:
        jobs = []
        for i, did in enumerate(ids):
            others = tuple(e for j, e in enumerate(endpoints) if j != i) + (driver_ep,)
            bus = BusConfig(mode="peer", listen=(endpoints[i],), connect=others,
                            multicast_scouting=False, prefix=prefix)  # fmt: skip
            jobs.append(pool.apply_async(node_process, (model, config, split, settings, did, bus),
                                         {"wait_s": wait_s}))  # fmt: skip
        bus = BusConfig(mode="peer", listen=(driver_ep,), connect=tuple(endpoints),
                        multicast_scouting=False, prefix=prefix)  # fmt: skip
        keys, codec, inbox = bus.keys, Codec(), Inbox()
        rates = np.full((len(states), len(split.meter_ids)), np.nan)
        latency, missing = [], 0
        with bus.open() as session:
            sub = session.declare_subscriber(keys.plan, inbox.callback("plan"))
            alive = session.liveliness().declare_subscriber(
                keys.all_alive("coordinator"), inbox.liveliness_callback(), history=True
            )
            outbox = Outbox(session, codec)
            up: set[str] = set()
            deadline = time.monotonic() + 120.0
            while len(up) < len(ids) and time.monotonic() < deadline:
                item = inbox.get(1.0)
                if item is not None and item.alive:
                    up.add(item.key)
            time.sleep(settle_s)  # let every node's subscriptions reach the others
            index = {m: j for j, m in enumerate(split.meter_ids)}
            for row, (k, t_s, occ, applied, queue, served) in enumerate(states):
                n = len(occ)
                state = NetworkState(
                    k=k, t_s=t_s, sender="driver", occupancy_pct=tuple(map(float, occ)),
                    flow_veh_h=(0.0,) * n, speed_m_s=(None,) * n,
                    queue_veh=tuple(map(float, queue)), rate_veh_h=tuple(map(float, applied)),
                    backlog_veh=(0.0,) * len(queue), served_veh_h=tuple(map(float, served)),
                )  # fmt: skip
                t0 = time.perf_counter()
                outbox.put(keys.state, state)
                got: set[str] = set()
                until = time.monotonic() + wait_s * (settings.iterations + 2)
                while len(got) < len(ids) and time.monotonic() < until:
                    item = inbox.get(until - time.monotonic())
                    if item is None or item.channel != "plan":
                        continue
                    plan = codec.decode(item.payload, Plan)
                    if plan.k != k:
                        continue
                    got.add(plan.sender)
                    for mid, rate in zip(plan.meter_ids, plan.rates_veh_h, strict=False):
                        rates[row, index[mid]] = rate
                latency.append(time.perf_counter() - t0)
                missing += len(ids) - len(got)
            outbox.put(keys.control, EndOfRun(k=states[-1][0], t_s=states[-1][1],
                                              sender="driver", reason="completed"))  # fmt: skip
            nodes = [job.get(timeout=60) for job in jobs]
            sub.undeclare()
            alive.undeclare()
    published = sum(int(n["published"]) for n in nodes)  # type: ignore[call-overload]
    return {
        "rates": rates,
        "latency_s": latency,
        "bus_messages_per_step": (published + len(ids) * len(states)) / len(states),
        "boundary_messages_per_step": published / len(states),
        "nodes": nodes,
        "missing_plans": missing,
    }


def _scenario_case(
    scenario_spec: str, model_path: Path, k: int
) -> tuple[Any, MPCConfig, DistrictSplit]:
    from rampnet.control.districts import model_districts
    from rampnet.coordinator.identification.model_io import read_model_file
    from rampnet.coordinator.presets import mpc_config
    from rampnet.networks import load_scenario

    scenario = load_scenario(scenario_spec)
    saved = read_model_file(model_path, expect_stations=scenario.station_ids,
                            expect_meters=scenario.meter_ids)  # fmt: skip
    config = mpc_config("rampnet", scenario, model_path, saved=saved)
    return saved.model, config, model_districts(scenario, saved.model, k)  # type: ignore[arg-type]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", help="bundled scenario of the model and the run")
    parser.add_argument("--model", type=Path, help="SINDYc model file (local library)")
    parser.add_argument("--run", type=Path, help="a rampnet compare run file to replay")
    parser.add_argument("--synthetic", type=int, help="the synthetic corridor of N cells instead")
    parser.add_argument("--districts", type=int, default=2)
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--steps", type=int, default=None, help="replay at most this many steps")
    parser.add_argument("--out", type=Path, help="JSON file for the figures")
    args = parser.parse_args()
    if args.synthetic:
        model, config, split, states = synthetic_case(args.synthetic, args.districts,
                                                      args.steps or 10)  # fmt: skip
    else:
        if not (args.scenario and args.model and args.run):
            parser.error("give --scenario, --model and --run, or --synthetic N")
        model, config, split = _scenario_case(args.scenario, args.model, args.districts)
        states = recorded_states(args.run, args.steps)
    settings = DistrictSettings(iterations=args.iterations, tolerance_pct=0.0, tolerance_veh_h=0.0)
    started = time.perf_counter()
    reference, records = in_process(model, config, split, settings, states)
    in_process_s = time.perf_counter() - started
    started = time.perf_counter()
    bus = bus_run(model, config, split, settings, states)
    bus_s = time.perf_counter() - started
    diff = np.abs(bus["rates"] - reference)
    lat = np.array(bus["latency_s"])
    inproc_latency = np.array([float(r["latency_s"]) for r in records])
    inproc_wall = np.array([float(r["wall_s"]) for r in records])
    waits = [w for n in bus["nodes"] for w in n["wait_s"]]
    solves = [w for n in bus["nodes"] for w in n["solve_s"]]
    figures = {
        "case": f"synthetic corridor:{args.synthetic}" if args.synthetic else args.scenario,
        "districts": len(split.districts), "iterations": args.iterations, "steps": len(states),
        "bus_latency_ms": {"median": 1e3 * float(np.median(lat)),
                           "p95": 1e3 * float(np.percentile(lat, 95)),
                           "max": 1e3 * float(lat.max())},
        "in_process_latency_ms_median": 1e3 * float(np.median(inproc_latency)),
        "in_process_wall_ms_median": 1e3 * float(np.median(inproc_wall)),
        "bus_messages_per_step": bus["bus_messages_per_step"],
        "boundary_messages_per_step": bus["boundary_messages_per_step"],
        "in_process_messages_per_step": float(np.mean([r["messages"] for r in records])),
        "max_rate_difference_veh_h": float(np.nanmax(diff)) if np.isfinite(diff).any() else None,
        "missing_plans": bus["missing_plans"],
        "late_predictions": sum(int(n["late"]) for n in bus["nodes"]),
        "node_wait_ms_median": 1e3 * float(np.median(waits)),
        "node_solve_ms_median": 1e3 * float(np.median(solves)),
        "wall_s": {"in_process": in_process_s, "bus": bus_s},
    }  # fmt: skip
    text = json.dumps(figures, indent=2)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
