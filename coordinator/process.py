"""The coordinator process: records the network's data, learns its model, plans every step.

Life cycle (:class:`Phase`):

* ``COLLECTING``: every :class:`~rampnet.common.wire.protocol.NetworkState` is recorded as
  (x(k), u(k)) while the agents run their local laws; the coordinator answers each step with a
  ``no_plan`` so the agents need not wait for their deadline.
* ``FITTING`` (fit, then validation): once ``min_steps`` are recorded, a background thread fits
  the model (:func:`~rampnet.coordinator.identification.identify.identify`) on the recorded data
  cut into chunks and validates it on the last ones, held out; recording and answering go on
  meanwhile. The validation verdict takes the coordinator to ``CONTROLLING`` (accepted) or back
  to ``COLLECTING`` (rejected, reasons logged); both steps run in the one thread, so the solve
  log shows ``fitting`` for the whole time.
* ``CONTROLLING``: an accepted model drives the MPC, which plans every step. With
  ``refit_every`` the model is refitted on the data collected since, and replaced when the new
  one is accepted.

Started with a model file the coordinator goes straight to ``CONTROLLING``. So does a coordinator
whose planner is a network law (``CoordinatorConfig.planner`` HERO or METALINE, built by the
application and handed in, :mod:`rampnet.coordinator.planner`): it plans every step from the network
state alone, records the data as ever, and fits nothing.

Everything it learns is on disk in its state folder as it goes: ``data/segment_*.npz`` (one
trajectory per uninterrupted run of steps, rewritten atomically each step), ``model.json`` (the
accepted model, written atomically), ``mpc_config.json`` (every setting of the MPC it plans with),
``solve_log.csv`` (one flushed line per step: phase, solver status, solve time, the plan's
incarnation and sequence number, the model version, a network law's notes as ``detail``, and with
the MPC's wait rows the meters they apply to, bind at, overrun and had soft, with the largest
overrun in vehicles). A coordinator
restarted on the same folder resumes: it loads the accepted model (back to planning at once) and
keeps the data it had, starting a new segment.

Each start draws a new random incarnation id; its plans carry it with a sequence number counted
from 0 (:class:`PlanStamps`), which is how agents tell a fresh plan from a replay without a clock.
"""

from __future__ import annotations

import csv
import dataclasses
import enum
import json
import logging
import os
import secrets
import shutil
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rampnet.common.configfile import write_config
from rampnet.common.errors import ConfigError, RampnetError
from rampnet.common.scenario import Scenario
from rampnet.common.wire.bus import (
    BusConfig,
    Inbox,
    InboxItem,
    Outbox,
    Presence,
    RejectLog,
    on_the_bus,
)
from rampnet.common.wire.faults import FaultInjector, FaultSpec
from rampnet.common.wire.protocol import (
    Codec,
    CoordinatorStatus,
    EndOfRun,
    Keys,
    NetworkState,
    Plan,
)
from rampnet.coordinator.config import CoordinatorConfig
from rampnet.coordinator.identification.dataset import Trajectory, load_trajectory, save_trajectory
from rampnet.coordinator.identification.model_io import load_model
from rampnet.coordinator.identification.online import OnlineLearner
from rampnet.coordinator.mpc.planning import Planner, PlanOutcome, RampReadings
from rampnet.coordinator.planner import StepPlanner, learn_step, plan_sources
from rampnet.coordinator.presets import mpc_config as preset_config

if TYPE_CHECKING:
    from rampnet.coordinator.identification.identify import IdentifyResult

__all__ = [
    "CoordinatorCore",
    "CoordinatorRun",
    "Phase",
    "PlanStamps",
    "StepAnswer",
    "run_coordinator",
]

log = logging.getLogger("rampnet.coordinator")

SOLVE_LOG = "solve_log.csv"
MPC_CONFIG_FILE = "mpc_config.json"
_LOG_FIELDS = (
    "k",
    "t_s",
    "phase",
    "status",
    "solve_time_s",
    "iterations",
    "objective",
    "seq",
    "wall_s",
    "detail",
    "incarnation",
    "model_version",
    "wait_on",
    "wait_active",
    "wait_violated",
    "wait_soft",
    "wait_over_veh",
)
#: The solver record's per-meter wait flags, written to the solve log as the meters' ids where
#: they hold (``;``-separated, empty for none).
_WAIT_FLAGS = ("wait_on", "wait_active", "wait_violated", "wait_soft")
#: Longest wait of a step for the online learner's candidate fit started at the step before (s);
#: a fit takes milliseconds, so it is in by then, and a slow one is taken at a later step.
ONLINE_FIT_WAIT_S = 0.2
#: One JSON line per candidate the online learner's gate judged (swapped in or rejected).
MODEL_EVENTS_FILE = "model_events.jsonl"


class Phase(enum.Enum):
    COLLECTING = "collecting"
    FITTING = "fitting"
    CONTROLLING = "controlling"


@dataclass
class PlanStamps:
    """Numbers one incarnation's plans: a random id drawn at start, and a count from 0.

    No clock is read, so a wall clock stepped back (or a restart on another host) cannot make a
    fresh plan look old.
    """

    incarnation: str = field(default_factory=lambda: secrets.token_hex(8))
    seq: int = -1

    def next(self) -> int:
        """The next plan's sequence number."""
        self.seq += 1
        return self.seq


@dataclass(frozen=True)
class CoordinatorRun:
    """How a coordinator process ended.

    Attributes
    ----------
    phase : Phase
        The phase it ended in.
    exit_reason : str
        ``end of run: …`` (the bridge's end message), ``bridge gone`` or ``interrupted``.
    plans : int
        Plans with rates it published.
    recorded_steps : int
        (x, u) pairs in its data, earlier segments included.
    incarnation : str
    """

    phase: Phase
    exit_reason: str
    plans: int
    recorded_steps: int
    incarnation: str


class _DataStore:
    """Recorded network states, one trajectory file per uninterrupted segment."""

    def __init__(self, folder: Path, scenario: Scenario) -> None:
        self.folder = folder
        self.scenario = scenario
        folder.mkdir(parents=True, exist_ok=True)
        self.segments = [load_trajectory(p) for p in sorted(folder.glob("segment_*.npz"))]
        self._path = folder / f"segment_{len(self.segments):04d}.npz"
        self._rows: list[NetworkState] = []

    @property
    def steps(self) -> int:
        """Recorded (x, u) pairs over every segment."""
        return sum(len(t.u) for t in self.segments) + max(0, len(self._rows) - 1)

    def record(self, state: NetworkState) -> None:
        if self._rows and state.k != self._rows[-1].k + 1:
            self._close_segment()
        self._rows.append(state)
        if len(self._rows) >= 2:
            tmp = self._path.with_suffix(".tmp")
            save_trajectory(self._trajectory(self._rows), tmp)
            os.replace(tmp, self._path)

    def _close_segment(self) -> None:
        if len(self._rows) >= 2:
            self.segments.append(self._trajectory(self._rows))
        self._path = self.folder / f"segment_{len(self.segments):04d}.npz"
        self._rows = []

    def _trajectory(self, rows: list[NetworkState], seed: int = 0) -> Trajectory:
        return Trajectory(
            x=np.array([r.occupancy_pct for r in rows], float),
            u=np.array([r.rate_veh_h for r in rows[1:]], float),
            flow=np.array([r.flow_veh_h for r in rows], float),
            station_ids=self.scenario.station_ids,
            meter_ids=self.scenario.meter_ids,
            interval_s=self.scenario.control.interval_s,
            scenario=self.scenario.name,
            controller="coordinator",
            seed=seed,
        )

    def write_chunks(self, folder: Path, chunk_steps: int) -> int:
        """Cut every segment into chunks (numbered in time order) for fitting; returns count."""
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir(parents=True)
        trajectories = list(self.segments)
        if len(self._rows) >= 2:
            trajectories.append(self._trajectory(self._rows))
        n = 0
        for traj in trajectories:
            for start in range(0, len(traj.u) - chunk_steps + 1, chunk_steps):
                stop = start + chunk_steps
                chunk = Trajectory(
                    x=traj.x[start : stop + 1],
                    u=traj.u[start:stop],
                    flow=traj.flow[start : stop + 1],
                    station_ids=traj.station_ids,
                    meter_ids=traj.meter_ids,
                    interval_s=traj.interval_s,
                    scenario=traj.scenario,
                    controller=traj.controller,
                    seed=n,
                )
                save_trajectory(chunk, folder / f"chunk_{n:04d}.npz")
                n += 1
        return n


class _SolveLog:
    def __init__(self, path: Path) -> None:
        new = not path.exists()
        self._fh = path.open("a", newline="", encoding="utf-8")
        self._writer = csv.DictWriter(self._fh, _LOG_FIELDS)
        if new:
            self._writer.writeheader()

    def write(self, **row: object) -> None:
        self._writer.writerow({k: row.get(k, "") for k in _LOG_FIELDS})
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


class _Fitter(threading.Thread):
    """Fits and validates a model in the background; the loop picks up :attr:`result`."""

    def __init__(
        self, chunks: Path, out: Path, scenario: Scenario, config: CoordinatorConfig, steps: int
    ) -> None:
        super().__init__(daemon=True, name="rampnet-fit")
        self.chunks, self.out, self.scenario, self.config = chunks, out, scenario, config
        self.steps = steps
        self.result: IdentifyResult | None = None
        self.error: str | None = None

    def run(self) -> None:
        from rampnet.coordinator.identification.identify import identify

        try:
            self.result = identify(
                [self.chunks],
                self.out,
                kind=self.config.kind,
                library=self.config.library,
                holdout_seeds=0.25,
                scenario=self.scenario,
            )
        except Exception as exc:  # noqa: BLE001 - a failed fit must not stop the coordinator
            self.error = f"{type(exc).__name__}: {exc}"


@dataclass(frozen=True)
class StepAnswer:
    """The coordinator's answer to one network state.

    Attributes
    ----------
    plan : Plan
        Rates for every meter, or ``no_plan``.
    solver : dict
        The solver's record of the step (status, solve time, iterations, objective).
    """

    plan: Plan
    solver: dict[str, object]


class CoordinatorCore:
    """The coordinator without the bus: its data, model, planner, fits and solve log.

    The process loop hands it each network state (:meth:`answer`, then :meth:`log_step`) and lets
    it take a finished fit (:meth:`take_fit`) or start one (:meth:`start_fit_if_due`).

    Parameters
    ----------
    scenario : Scenario
    config : CoordinatorConfig
    state_dir : Path
    planner : StepPlanner, optional
        The network law to plan with, required when ``config.planner`` is ``hero`` or
        ``metaline`` (the application builds it); None for the MPC, which the core builds from
        its model.

    Raises
    ------
    ConfigError
        If ``planner`` is missing for a network law, or given for the MPC.
    """

    def __init__(
        self,
        scenario: Scenario,
        config: CoordinatorConfig,
        state_dir: Path,
        planner: StepPlanner | None = None,
    ) -> None:
        if (planner is None) != (config.planner == "mpc"):
            raise ConfigError(
                f"coordinator planner {config.planner!r}: "
                + ("the MPC is built from its model, give no planner" if planner is not None
                   else "give the network law built from the scenario (`rampnet coordinator` "
                        "builds it)")
            )  # fmt: skip
        self.scenario, self.config, self.state_dir = scenario, config, state_dir
        state_dir.mkdir(parents=True, exist_ok=True)
        self.store = _DataStore(state_dir / "data", scenario)
        self.solve_log = _SolveLog(state_dir / SOLVE_LOG)
        self.model_file = state_dir / "model.json"
        self.stamps = PlanStamps()
        self.planner: StepPlanner | None = planner
        self.learner: OnlineLearner | None = None
        self.fitter: _Fitter | None = None
        self.planned = 0
        self.models_loaded = 0
        self.refits_accepted = 0
        self.refits_rejected = 0
        self.model_note = ""
        if planner is None:
            self._resume()
        self.phase = Phase.CONTROLLING if self.planner is not None else Phase.COLLECTING
        self.fitted_at = self.store.steps if self.planner is not None else -1
        if config.learn_online:
            import rampnet.coordinator.identification.identify  # noqa: F401 - now, not in the first fit's time

    def _resume(self) -> None:
        """Plan with the model of an earlier run on this folder, else with the given one."""
        if self.model_file.is_file():
            self._load(self.model_file)
            log.info("coordinator: resumed with the model in %s", self.model_file)
        elif self.config.model_path is not None:
            self._load(self.config.model_path)
            _copy_atomic(self.config.model_path, self.model_file)

    def _load(self, path: Path) -> None:
        scenario, config = self.scenario, self.config
        model = load_model(
            path,
            expect_stations=scenario.station_ids,
            expect_meters=scenario.meter_ids,
            expect_kind=config.kind,
            expect_interval_s=scenario.control.interval_s,
        )
        mpc_config = config.mpc or preset_config(config.mpc_preset, scenario, path)
        self.planner = Planner(model, mpc_config, linear=config.kind == "dmdc")
        self.models_loaded += 1
        if config.online is not None:
            self.learner = OnlineLearner(model, config.online, wait_s=ONLINE_FIT_WAIT_S)
        write_config(self.state_dir / MPC_CONFIG_FILE, mpc_config)
        log.info("coordinator: %s MPC, horizon %d, settings in %s", config.kind,
                 mpc_config.horizon, self.state_dir / MPC_CONFIG_FILE)  # fmt: skip

    def answer(self, state: NetworkState) -> StepAnswer:
        """Record ``state`` and answer it: a plan (or no plan) and the solver's record."""
        self.store.record(state)
        if state.k + 1 < 0 and self.scenario.control.burn_in == "alinea":
            # the study's start: ALINEA meters the burn-in's intervals (state k sets k + 1's);
            # the MPC's estimators and a learner take them in, as in-process
            if isinstance(self.planner, Planner):
                self.planner.observe(np.array(state.occupancy_pct), np.array(state.rate_veh_h),
                                     self._ramps(state))  # fmt: skip
            learning = self._learn(state)
            if self.learner is not None:
                self.learner.start_if_due(state.k)
            outcome = PlanOutcome(None, {"status": "burn-in", **learning})
        elif self.planner is not None:
            ramps = self._ramps(state)
            learning = self._learn(state)
            outcome = self.planner.plan(
                np.array(state.occupancy_pct), np.array(state.rate_veh_h), ramps
            )
            if learning:
                outcome = dataclasses.replace(outcome, solver={**outcome.solver, **learning})
            if self.learner is not None:
                self.learner.start_if_due(state.k)
        else:
            outcome = PlanOutcome(None, {"status": self.phase.value})
        status = f"{outcome.solver.get('status')}"
        rates = outcome.rates_veh_h
        plan = Plan(
            k=state.k,
            t_s=state.t_s,
            sender="coordinator",
            incarnation=self.stamps.incarnation,
            seq=self.stamps.next(),
            status="ok" if rates is not None else "no_plan",
            meter_ids=self.scenario.meter_ids,
            rates_veh_h=() if rates is None else tuple(map(float, rates)),
            detail=status if rates is not None else f"coordinator {self.phase.value}: {status}",
            sources=plan_sources(outcome),
        )
        self.planned += plan.status == "ok"
        return StepAnswer(plan, outcome.solver)

    @staticmethod
    def _ramps(state: NetworkState) -> RampReadings:
        """What the ramp-aware MPC reads of each ramp: queue (on it and waiting) and served flow."""
        return RampReadings(
            np.array(state.queue_veh) + np.array(state.backlog_veh), np.array(state.served_veh_h)
        )

    def _learn(self, state: NetworkState) -> dict[str, object]:
        """Record the state for the online learner and take its candidate (as in-process)."""
        if self.learner is None or not isinstance(self.planner, Planner):
            return {}
        event, record = learn_step(self.learner, self.planner, state.k,
                                   np.array(state.occupancy_pct), np.array(state.rate_veh_h),
                                   np.array(state.served_veh_h))  # fmt: skip
        if event is not None:
            with (self.state_dir / MODEL_EVENTS_FILE).open("a", encoding="utf-8") as fh:
                fh.write(json.dumps(event.to_dict(), default=float) + "\n")
            verdict = "accepted" if event.accepted else "rejected"
            self._count_refit(event.accepted, f"step {state.k}: {verdict}: {event.reason}")
            log.info("coordinator: model candidate %s at step %d: %s", verdict, state.k,
                     event.reason)  # fmt: skip
        return record

    def log_step(self, answer: StepAnswer, wall_s: float) -> None:
        """One flushed solve-log line for the step just answered."""
        plan = answer.plan
        record = dict(answer.solver)
        for name in _WAIT_FLAGS:
            flags = record.get(name)
            if isinstance(flags, (list, tuple)):
                record[name] = ";".join(m for m, on in zip(self.scenario.meter_ids, flags,
                                                           strict=True) if on)  # fmt: skip
        self.solve_log.write(k=plan.k, t_s=plan.t_s, phase=self.phase.value, seq=plan.seq,
                             incarnation=plan.incarnation, wall_s=wall_s,
                             **record)  # fmt: skip

    def start_fit_if_due(self) -> None:
        if self.fitter is None and _fit_due(self.config, self.phase, self.store.steps,
                                            self.fitted_at):  # fmt: skip
            self.fitter = _start_fit(self.store, self.state_dir, self.scenario, self.config)
            if self.phase is not Phase.CONTROLLING:
                self.phase = Phase.FITTING

    def take_fit(self) -> None:
        """Take a finished fit: its model if validation accepted it; the next phase."""
        fitter = self.fitter
        if fitter is None or fitter.is_alive():
            return
        self.fitter = None
        self.fitted_at = fitter.steps
        keep = self.phase if self.phase is Phase.CONTROLLING else Phase.COLLECTING
        if fitter.error is not None or fitter.result is None:
            log.warning("coordinator: fit failed: %s", fitter.error)
            self.phase = keep
        elif not fitter.result.accepted:
            log.warning("coordinator: model rejected: %s", fitter.result.validation.summary())
            self._count_refit(False, f"fit rejected: {fitter.result.validation.summary()}")
            self.phase = keep
        else:
            _copy_atomic(fitter.result.model_path, self.model_file)
            self._count_refit(True, f"fit on {fitter.steps} steps accepted")
            self._load(self.model_file)
            log.info("coordinator: model accepted, controlling")
            self.phase = Phase.CONTROLLING

    def _count_refit(self, accepted: bool, note: str) -> None:
        if accepted:
            self.refits_accepted += 1
        else:
            self.refits_rejected += 1
        self.model_note = note

    @property
    def model_version(self) -> int:
        """The version of the model that plans: the online learner's, else the count of models
        loaded (0 for the first); -1 without a model (collecting, or a network law)."""
        if self.learner is not None:
            return int(self.learner.version)
        return self.models_loaded - 1

    def status(self, plan: Plan) -> CoordinatorStatus:
        """What an observer sees of the coordinator after ``plan`` (:class:`CoordinatorStatus`)."""
        return CoordinatorStatus(k=plan.k, t_s=plan.t_s, sender="coordinator",
                                 incarnation=self.stamps.incarnation, phase=self.phase.value,
                                 planner=self.config.planner, model_version=self.model_version,
                                 refits_accepted=self.refits_accepted,
                                 refits_rejected=self.refits_rejected,
                                 note=self.model_note[:500])  # fmt: skip

    def close(self, exit_reason: str, counters: Mapping[str, object]) -> CoordinatorRun:
        """Close the solve log, write ``coordinator.json`` (with the bus ``counters``); how the
        run ended."""
        self.solve_log.close()
        stats = {"phase": self.phase.value, "exit_reason": exit_reason, "plans": self.planned,
                 "recorded_steps": self.store.steps, "incarnation": self.stamps.incarnation,
                 **counters}  # fmt: skip
        (self.state_dir / "coordinator.json").write_text(json.dumps(stats, indent=1))
        return CoordinatorRun(self.phase, exit_reason, self.planned, self.store.steps,
                              self.stamps.incarnation)  # fmt: skip


def _copy_atomic(source: Path, target: Path) -> None:
    tmp = target.with_suffix(".tmp")
    shutil.copyfile(source, tmp)
    os.replace(tmp, target)


def run_coordinator(
    scenario: Scenario,
    config: CoordinatorConfig,
    bus: BusConfig,
    state_dir: Path,
    *,
    key: bytes | None = None,
    faults: FaultSpec | None = None,
    planner: StepPlanner | None = None,
) -> CoordinatorRun:
    """Run the coordinator until the bridge ends the run (or is gone for ``bridge_grace_s``).

    Parameters
    ----------
    scenario : Scenario
    config : CoordinatorConfig
    bus : BusConfig
    state_dir : Path
        Its data, model and logs (see the module docstring); reused on restart.
    key : bytes, optional
        Deployment key (sign plans, check what arrives).
    faults : FaultSpec, optional
        Faults its outbox injects into what it publishes.
    planner : StepPlanner, optional
        The network law of ``config.planner`` (see :class:`CoordinatorCore`).
    """
    coordinator = CoordinatorCore(scenario, config, state_dir, planner)
    keys = bus.keys
    codec = Codec(key)
    inbox = Inbox()
    rejected = RejectLog(log, "coordinator")
    injector = FaultInjector(faults) if faults is not None and faults.active else None
    exit_reason = "interrupted"
    with bus.open() as session:
        subscribers = [
            session.declare_subscriber(keys.state, inbox.callback("state")),
            session.declare_subscriber(keys.control, inbox.callback("control")),
            session.liveliness().declare_subscriber(
                keys.all_alive("bridge"), inbox.liveliness_callback(), history=True
            ),
        ]
        token = session.liveliness().declare_token(
            keys.alive("coordinator", coordinator.stamps.incarnation)
        )
        outbox = Outbox(session, codec, injector)
        log.info("coordinator %s up in phase %s, planning with %s",
                 coordinator.stamps.incarnation, coordinator.phase.value,
                 config.planner)  # fmt: skip
        try:
            exit_reason = _serve(coordinator, inbox, codec, outbox, keys,
                                 Presence(keys, "bridge"), rejected,
                                 lambda: on_the_bus(session))  # fmt: skip
        finally:
            counters = {"rejected": dict(rejected.counts), "sent": dict(outbox.sent),
                        "dropped": dict(outbox.dropped)}  # fmt: skip
            run = coordinator.close(exit_reason, counters)
            token.undeclare()
            for sub in subscribers:
                sub.undeclare()
    return run


def _serve(
    coordinator: CoordinatorCore,
    inbox: Inbox,
    codec: Codec,
    outbox: Outbox,
    keys: Keys,
    bridges: Presence,
    rejected: RejectLog,
    connected: Callable[[], bool],
) -> str:
    """Answer every network state until the run ends; the exit reason.

    The bridge counts as gone after ``bridge_grace_s`` without its token while ``connected()``
    (on the bus); cut off from the bus, the coordinator waits for its link.
    """
    grace_s = coordinator.config.bridge_grace_s
    bridge_gone_at: float | None = None
    cut_off = False
    while True:
        coordinator.take_fit()
        if bridge_gone_at is not None and time.monotonic() - bridge_gone_at > grace_s:
            if not connected():
                if not cut_off:
                    log.warning("coordinator: cut off from the bus, waiting for the link")
                cut_off, bridge_gone_at = True, time.monotonic()
                continue
            log.warning("coordinator: bridge gone for %.0f s, exiting", grace_s)
            return "bridge gone"
        item = inbox.get(0.5)
        if item is None:
            continue
        if item.channel == "alive":
            bridges.update(item)
            bridge_gone_at = None if bridges.up else time.monotonic()
            cut_off = cut_off and not bridges.up
            continue
        try:
            message = _decode(item, codec, coordinator.scenario)
        except RampnetError as exc:
            rejected.reject(getattr(exc, "reason", type(exc).__name__), item.channel, item.key,
                            exc)  # fmt: skip
            continue
        if isinstance(message, EndOfRun):
            return f"end of run: {message.reason}"
        started = time.perf_counter()
        answer = coordinator.answer(message)
        outbox.put(keys.plan, answer.plan)
        coordinator.log_step(answer, time.perf_counter() - started)
        # For observers, after the plan and its log line: never on the plan's path.
        outbox.put(keys.coordinator_status, coordinator.status(answer.plan))
        coordinator.start_fit_if_due()


def _decode(item: InboxItem, codec: Codec, scenario: Scenario) -> NetworkState | EndOfRun:
    """The bridge's end message, or a network state of the scenario's sizes."""
    if item.channel == "control":
        return codec.decode(item.payload, EndOfRun)
    state = codec.decode(item.payload, NetworkState)
    state.check_sizes(len(scenario.station_ids), len(scenario.meter_ids))
    return state


def _fit_due(config: CoordinatorConfig, phase: Phase, steps: int, fitted_at: int) -> bool:
    if not config.learn_online or steps < config.min_steps:
        return False
    if phase is Phase.COLLECTING:
        return fitted_at < 0 or steps - fitted_at >= max(config.chunk_steps, config.refit_every)
    return (
        phase is Phase.CONTROLLING
        and config.refit_every > 0
        and steps - fitted_at >= config.refit_every
    )


def _start_fit(
    store: _DataStore, state_dir: Path, scenario: Scenario, config: CoordinatorConfig
) -> _Fitter:
    chunks = state_dir / "fit" / "chunks"
    count = store.write_chunks(chunks, config.chunk_steps)
    log.info(
        "coordinator: fitting a %s model on %d chunks (%d steps)", config.kind, count, store.steps
    )
    fitter = _Fitter(chunks, state_dir / "fit" / "candidate.json", scenario, config, store.steps)
    fitter.start()
    return fitter
