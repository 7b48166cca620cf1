"""The world's bridge to the bus: runs the SUMO world and trades measurements for applied rates.

Each control step the bridge publishes every ramp's
:class:`~rampnet.common.wire.protocol.RampMeasurement` and the network's
:class:`~rampnet.common.wire.protocol.NetworkState` for interval ``k``, then collects the agents'
:class:`~rampnet.common.wire.protocol.Applied` rates for step ``k`` until every live agent answered
or the deadline passed. A meter whose agent did not answer (or answered with an invalid rate) holds
the rate it had, as field hardware does; that is a miss, recorded with source ``hold``. Then it
advances the world one interval.

Every step is appended to ``steps.jsonl`` (one JSON object per line, flushed and fsynced), so a
run killed midway keeps all the steps it finished.
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rampnet.common.activation import zone_reading
from rampnet.common.errors import BusError, ConfigError, ProtocolError
from rampnet.common.rates import RateBounds
from rampnet.common.scenario import Scenario
from rampnet.common.wire.bus import BusConfig, Inbox, Outbox, Presence, RejectLog
from rampnet.common.wire.faults import FaultInjector, FaultSpec
from rampnet.common.wire.protocol import (
    Applied,
    Codec,
    EndOfRun,
    Keys,
    Layout,
    NetworkState,
    RampMeasurement,
    key_chunk,
)
from rampnet.networks import ScenarioRef
from rampnet.sim.backend import BackendName
from rampnet.sim.gui import GuiSettings, gui_settings
from rampnet.sim.measurement import IntervalMeasurement
from rampnet.sim.world import World

__all__ = ["BridgeConfig", "BridgeProcessConfig", "ramp_measurements", "read_steps", "run_bridge"]

log = logging.getLogger("rampnet.bridge")
STEPS_FILE = "steps.jsonl"


@dataclass(frozen=True)
class BridgeConfig:
    """Settings of the bridge.

    Parameters
    ----------
    seed : int
        SUMO seed.
    deadline_s : float
        Wall time after publishing a measurement that the bridge waits for applied rates (s).
    start_timeout_s : float
        How long to wait for every agent's (and the coordinator's) token before starting (s).
    expect_coordinator : bool
        Wait for a coordinator token before starting.
    pace_s : float
        Least wall time per step (s): with 0 the world runs as fast as the agents answer; with
        the control interval it runs in real time.
    gui : bool
        Run the world in ``sumo-gui`` over TraCI (``--gui``; :mod:`rampnet.sim.gui`), its
        settings file in the bridge's ``sumo/`` folder; needs a display (``$DISPLAY``). The run
        is the same as without it.
    gui_delay_ms : float
        The GUI's delay between SUMO steps (ms, ``--gui-delay``); only with ``gui``.
    """

    seed: int = 1
    deadline_s: float = 3.0
    start_timeout_s: float = 120.0
    expect_coordinator: bool = False
    pace_s: float = 0.0
    gui: bool = False
    gui_delay_ms: float = 0.0

    @property
    def gui_settings(self) -> GuiSettings | None:
        """The world's GUI settings; None without the GUI."""
        return gui_settings(self.gui, self.gui_delay_ms)

    def __post_init__(self) -> None:
        if not 0.0 <= self.pace_s <= 86400.0:
            raise ConfigError(f"bridge pace_s must be in [0, 86400] s, got {self.pace_s!r}")
        if not 0.0 < self.deadline_s <= 3600.0:
            raise ConfigError(f"bridge deadline_s must be in (0, 3600] s, got {self.deadline_s!r}")
        if not 0.0 < self.start_timeout_s <= 86400.0:
            raise ConfigError(
                f"start_timeout_s must be in (0, 86400] s, got {self.start_timeout_s!r}"
            )
        gui_settings(self.gui, self.gui_delay_ms)  # a bad delay, or one without the GUI


@dataclass(frozen=True)
class BridgeProcessConfig:
    """Everything one ``rampnet bridge`` process needs: the launcher writes it as a file
    (``--config FILE``), and the command's flags fill in the same object.

    Parameters
    ----------
    scenario : ScenarioRef
    bridge : BridgeConfig
    out : Path
        Folder for ``steps.jsonl`` and ``bridge.json``.
    bus : BusConfig
    faults : FaultSpec, optional
        Faults its fault layer injects into what it publishes.
    key_file : Path, optional
        The deployment key (default: ``$RAMPNET_KEY``).
    progress : bool
        Show a per-step progress bar.
    """

    scenario: ScenarioRef
    bridge: BridgeConfig
    out: Path
    bus: BusConfig = field(default_factory=BusConfig)
    faults: FaultSpec | None = None
    key_file: Path | None = None
    progress: bool = False


class _StepLog:
    """Appends one JSON line per step, flushed and fsynced."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = path.open("w", encoding="utf-8")

    def append(self, record: dict[str, Any]) -> None:
        self._fh.write(json.dumps(record) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()


def read_steps(path: Path) -> list[dict[str, Any]]:
    """The records of a bridge's ``steps.jsonl``; a torn last line (a killed bridge) is skipped.

    The first record (``k`` None) holds the last dark burn-in interval's measurement, measured
    before any agent acted (with ``[control] burn_in = "law"`` the burn-in's first interval, and
    the steps that follow include the burn-in's, k < 0); each later one a step: ``k`` of the
    measurement answered, per meter the applied rate's ``sources`` (an agent's
    ``Applied.source``: ``local`` or a plan's ``mpc``, ``metaline``, ``hero-master`` …; ``hold``
    for a miss), ``notes``, ``latency_s`` (publish → applied, s; None for a miss) and the
    ``measurement`` of the interval those rates ran.
    """
    records = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            break
        record["measurement"] = IntervalMeasurement.from_record(record["measurement"])
        records.append(record)
    return records


def run_layout(scenario: Scenario, first_k: int) -> Layout:
    """The run's :class:`Layout`, which the bridge answers observers' queries with.

    Parameters
    ----------
    scenario : Scenario
    first_k : int
        The first step the bridge publishes.
    """
    control = scenario.control
    return Layout(
        k=first_k,
        t_s=0.0,
        sender="bridge",
        scenario=scenario.name,
        scenario_file=str(scenario.path),
        station_ids=scenario.station_ids,
        target_occupancy_pct=tuple(control.target_occupancy_pct for _ in scenario.stations),
        meter_ids=scenario.meter_ids,
        meter_stations=tuple(m.station for m in scenario.meters),
        storage_veh=tuple(float(m.queue_limit_veh or 0.0) for m in scenario.meters),
        interval_s=float(control.interval_s),
        first_k=first_k,
        steps=control.steps,
    )


def _answer_layout(payload: bytes) -> Any:
    """A queryable callback that replies with ``payload`` (encoded once, beforehand): the one
    callback of the bridge that calls Zenoh, a non-blocking reply of ready bytes."""

    def on_query(query: Any) -> None:
        query.reply(query.key_expr, payload)

    return on_query


def ramp_measurements(scenario: Scenario, m: IntervalMeasurement) -> tuple[RampMeasurement, ...]:
    """Each meter's :class:`RampMeasurement` of interval ``m``, in scenario order.

    Its own station's occupancy and flow, its queue as the controllers see it, the rate applied,
    and the activation readings of its zone of stations
    (:attr:`~rampnet.common.scenario.Scenario.activation_zones`), by the same
    :func:`~rampnet.common.activation.zone_reading` as the in-process runs.

    Parameters
    ----------
    scenario : Scenario
    m : IntervalMeasurement
        The interval's measurement of the whole network.

    Returns
    -------
    tuple of RampMeasurement, shape (m,)
    """
    t_s = float(m.t_end_s)
    seen_queue_veh = m.seen_queue_veh
    out = []
    for i, (meter, zone) in enumerate(zip(scenario.meters, scenario.activation_zones, strict=True)):
        s = zone[0]  # the meter's own station
        reading = zone_reading(m.occupancy_pct, m.flow_veh_h, zone)
        out.append(
            RampMeasurement(
                k=m.k,
                t_s=t_s,
                sender="bridge",
                meter=meter.id,
                occupancy_pct=float(m.occupancy_pct[s]),
                flow_veh_h=float(m.flow_veh_h[s]),
                queue_veh=float(seen_queue_veh[i]),
                rate_veh_h=float(m.rate_veh_h[i]),
                activation_occupancy_pct=reading.occupancy_pct,
                activation_flow_veh_h=reading.flow_veh_h,
            )
        )
    return tuple(out)


def _publish(outbox: Outbox, keys: Keys, scenario: Scenario, m: IntervalMeasurement) -> None:
    t_s = float(m.t_end_s)
    for message in ramp_measurements(scenario, m):
        outbox.put(keys.measurement(message.meter), message)
    outbox.put(
        keys.state,
        NetworkState(
            k=m.k,
            t_s=t_s,
            sender="bridge",
            occupancy_pct=tuple(map(float, m.occupancy_pct)),
            flow_veh_h=tuple(map(float, m.flow_veh_h)),
            speed_m_s=tuple(None if math.isnan(v) else float(v) for v in m.speed_m_s),
            queue_veh=tuple(map(float, m.seen_queue_veh)),
            rate_veh_h=tuple(map(float, m.rate_veh_h)),
            backlog_veh=tuple(map(float, m.seen_backlog_veh)),
            served_veh_h=tuple(map(float, m.served_veh_h)),
        ),
    )


def run_bridge(
    scenario: Scenario,
    config: BridgeConfig,
    bus: BusConfig,
    out: Path,
    *,
    key: bytes | None = None,
    faults: FaultSpec | None = None,
    progress: bool = False,
) -> Path:
    """Run the world behind the bus for the scenario's burn-in and analysis window.

    Parameters
    ----------
    scenario : Scenario
    config : BridgeConfig
    bus : BusConfig
    out : Path
        Folder for ``steps.jsonl``, ``bridge.json`` (counters) and SUMO's outputs (``sumo/``).
    key : bytes, optional
        Deployment key (sign and check every message).
    faults : FaultSpec, optional
        Faults to inject into what the bridge publishes.
    progress : bool
        Show a per-step progress bar.

    Returns
    -------
    Path
        The ``steps.jsonl`` written.

    Raises
    ------
    BusError
        If the agents (or the coordinator) do not show up within ``start_timeout_s``.
    """
    keys = bus.keys
    codec = Codec(key)
    inbox = Inbox()
    agents = Presence(keys, "agent")
    coordinators = Presence(keys, "coordinator")
    control = scenario.control
    bounds = RateBounds(control.r_min_veh_h, control.r_max_veh_h)
    meter_ids = scenario.meter_ids
    chunks = {key_chunk(m): m for m in meter_ids}
    rejected = RejectLog(log, "bridge")
    misses: Counter[str] = Counter()
    injector = FaultInjector(faults) if faults is not None and faults.active else None
    steps_path = out / STEPS_FILE
    started = time.perf_counter()
    with bus.open() as session:
        subscribers: list[Any] = [
            session.declare_subscriber(keys.all_applied, inbox.callback("applied")),
            session.liveliness().declare_subscriber(
                keys.all_alive(), inbox.liveliness_callback(), history=True
            ),
        ]
        token = session.liveliness().declare_token(keys.alive("bridge", "world"))
        outbox = Outbox(session, codec, injector)
        _wait_for_peers(inbox, agents, coordinators, list(chunks), config)
        step_log = _StepLog(steps_path)
        try:
            gui = config.gui_settings
            backend: BackendName = "libsumo" if gui is None else "traci"
            world = World(scenario, output_dir=out / "sumo", backend=backend, gui=gui or False)
            with world:
                measurement = world.reset(seed=config.seed, burn_in=control.burn_in)
                layout = codec.encode(run_layout(scenario, measurement.k))
                subscribers.append(session.declare_queryable(keys.layout, _answer_layout(layout)))
                step_log.append({"k": None, "measurement": measurement.to_record()})
                steps = range(world.first_step, control.steps)
                if progress:
                    from tqdm import tqdm

                    steps = tqdm(steps, desc=f"bridge seed {config.seed}", unit="step")
                for _ in steps:
                    k = measurement.k
                    sent_at = time.monotonic()  # before: an answer can arrive while publishing
                    _publish(outbox, keys, scenario, measurement)
                    applied = _collect(
                        inbox,
                        codec,
                        agents,
                        coordinators,
                        chunks,
                        bounds,
                        k,
                        sent_at + config.deadline_s,
                        rejected,
                    )
                    rates = measurement.rate_veh_h.astype(float).copy()
                    dark = measurement.dark.astype(bool).copy()  # a held meter stays as it was
                    sources: list[str] = []
                    notes: list[list[str]] = []
                    latency: list[float | None] = []
                    for i, meter in enumerate(meter_ids):
                        if meter in applied:
                            msg, at = applied[meter]
                            rates[i] = msg.rate_veh_h
                            dark[i] = msg.source == "dark"
                            sources.append(msg.source)
                            latency.append(at - sent_at)
                            if msg.note:
                                notes.append([meter, msg.note])
                        else:
                            misses[meter] += 1
                            sources.append("hold")
                            latency.append(None)
                    measurement = world.step(rates, dark)
                    time.sleep(max(0.0, sent_at + config.pace_s - time.monotonic()))
                    step_log.append(
                        {
                            "k": k,
                            "sources": sources,
                            "notes": notes,
                            "latency_s": latency,
                            "measurement": measurement.to_record(),
                        }
                    )
            reason = "completed"
        except BaseException as exc:
            reason = f"aborted: {type(exc).__name__}: {exc}"
            raise
        finally:
            step_log.close()
            outbox.put(keys.control, EndOfRun(k=0, t_s=0.0, sender="bridge", reason=reason))
            time.sleep(0.2)  # let the end message leave before the session closes
            (out / "bridge.json").write_text(
                json.dumps(
                    {
                        "seed": config.seed,
                        "reason": reason,
                        "wall_s": time.perf_counter() - started,
                        "misses": dict(misses),
                        "rejected": dict(rejected.counts),
                        "sent": dict(outbox.sent),
                        "dropped": dict(outbox.dropped),
                    },
                    indent=1,
                )
            )
            token.undeclare()
            for sub in subscribers:
                sub.undeclare()
    return steps_path


def _wait_for_peers(
    inbox: Inbox,
    agents: Presence,
    coordinators: Presence,
    expected: list[str],
    config: BridgeConfig,
) -> None:
    give_up = time.monotonic() + config.start_timeout_s
    while True:
        missing = agents.missing(expected)
        need_coordinator = config.expect_coordinator and not coordinators.up
        if not missing and not need_coordinator:
            return
        if time.monotonic() >= give_up:
            raise BusError(
                f"bridge: after {config.start_timeout_s:g} s, no token from agents {missing}"
                + (" nor from a coordinator" if need_coordinator else "")
            )
        item = inbox.get(0.2)
        if item is not None and item.channel == "alive":
            agents.update(item) or coordinators.update(item)


def _collect(
    inbox: Inbox,
    codec: Codec,
    agents: Presence,
    coordinators: Presence,
    chunks: dict[str, str],
    bounds: RateBounds,
    k: int,
    deadline: float,
    rejected: RejectLog,
) -> dict[str, tuple[Applied, float]]:
    """Applied rates for step ``k`` from the agents, until all live ones answered or deadline."""
    applied: dict[str, tuple[Applied, float]] = {}
    while True:
        live = {chunks[c] for c in agents.up if c in chunks}
        if live and live <= set(applied):
            return applied
        remaining = deadline - time.monotonic()
        # With no live agent, only take what has already arrived (a token coming back, say):
        # nobody is going to answer, but a returning agent must be seen.
        item = inbox.get(0.0 if not live else max(0.0, remaining))
        if item is None:
            if remaining <= 0 or not live:
                return applied
            continue
        if item.channel == "alive":
            agents.update(item) or coordinators.update(item)
            continue
        try:
            msg = codec.decode(item.payload, Applied)
            if msg.meter not in chunks.values() or item.key.rsplit("/", 1)[-1] != key_chunk(
                msg.meter
            ):
                raise ProtocolError(
                    f"applied rate for unknown or mismatched meter {msg.meter!r} on {item.key}",
                    reason="meter",
                )
            if msg.k != k:
                raise ProtocolError(
                    f"applied rate for step {msg.k}, current step {k}", reason="stale"
                )
            if not bounds.contains(msg.rate_veh_h):
                raise ProtocolError(
                    f"applied rate {msg.rate_veh_h!r} veh/h for {msg.meter!r} is outside {bounds}",
                    reason="range",
                )
            if msg.meter in applied:
                raise ProtocolError(
                    f"second applied rate for {msg.meter!r} at step {k}", reason="duplicate"
                )
            applied[msg.meter] = (msg, item.received)
        except ProtocolError as exc:
            rejected.reject(exc.reason, item.channel, item.key, exc)
