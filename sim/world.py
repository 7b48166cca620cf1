"""The SUMO world: advance one control interval at a time, actuate meters, measure stations.

One :meth:`World.step` applies a metering rate per meter for one control interval and returns an
:class:`~rampnet.sim.measurement.IntervalMeasurement`. Meter programs are handed to SUMO once per
interval; per SUMO step the world only advances the simulation, reads a few subscribed values
(SUMO's running and waiting totals, the vehicles built, inserted, arrived and teleported in the
step, vehicles on each ramp edge), keeps the ramps' insertion backlog and the vehicles in the
network from them (:mod:`rampnet.sim.step_counts`) and integrates the loops' occupied time
(:mod:`rampnet.sim.loop_reading`), so that station occupancy is SUMO's E1 output value. A meter
that declares a queue and a passage loop has its queue estimated from them each interval
(:mod:`rampnet.sim.queue_estimate`); that is the queue its controllers read.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from rampnet.common.errors import ConfigError, RateOutOfRangeError, SimulationError
from rampnet.common.scenario import BURN_IN_MODES, Scenario
from rampnet.networks import load_scenario
from rampnet.networks.check import NetworkIndex, check_network
from rampnet.networks.sumo_options import command_line, parse_args
from rampnet.sim.backend import Backend, BackendName
from rampnet.sim.gui import (
    GUI_OPTIONS,
    VIEW_ID,
    GuiSettings,
    gui_options,
    meter_view,
    require_display,
    write_gui_settings,
)
from rampnet.sim.loop_reading import LoopIntervalReader, LoopReadings
from rampnet.sim.measurement import IntervalMeasurement
from rampnet.sim.meter import MeterClock, check_rate, program_phases
from rampnet.sim.queue_estimate import LoopCounts, QueueEstimator
from rampnet.sim.ramp_waits import VEHICLE_ID_LIST, RampWaitTracker
from rampnet.sim.runfiles import meter_loop_ids, write_run_files
from rampnet.sim.step_counts import InsertionBacklog, NetworkCount, uses_depart_edge
from rampnet.sim.sumo_log import log_options

__all__ = ["World"]

# TraCI variable ids (traci.constants), inlined so that importing this module loads no SUMO code.
_LAST_STEP_VEHICLE_NUMBER = 0x10
_VAR_LOADED_VEHICLES_IDS = 0x72
_VAR_DEPARTED_VEHICLES_IDS = 0x74
_VAR_ARRIVED_VEHICLES_NUMBER = 0x79
_VAR_ARRIVED_VEHICLES_IDS = 0x7A
_VAR_TELEPORT_STARTING_VEHICLES_NUMBER = 0x75
_VAR_TELEPORT_STARTING_VEHICLES_IDS = 0x76
_VAR_TELEPORT_ENDING_VEHICLES_IDS = 0x78
_PROGRAM_ID = "rampnet"
#: SUMO options every run gets unless the scenario sets them; a run with an output folder also
#: logs SUMO's messages, warnings included, to its ``sumo.log`` (:mod:`rampnet.sim.sumo_log`).
_SUMO_DEFAULTS = (("no-step-log", "true"), ("no-warnings", "true"),
                  ("duration-log.disable", "true"))  # fmt: skip


class World:
    """A scenario's SUMO simulation with its meters and detector stations.

    Parameters
    ----------
    scenario : Scenario, str or Path
        A loaded scenario, a bundled spec (``"single"``, ``"corridor:25"``) or a scenario file.
    backend : {"libsumo", "traci"}
        SUMO API; libsumo allows one simulation per process.
    gui : bool or GuiSettings
        Run the world in ``sumo-gui`` (needs ``backend="traci"``): with these settings, or
        :class:`~rampnet.sim.gui.GuiSettings`'s defaults for True. SUMO starts at once and
        quits at the run's end; its settings file goes into ``output_dir`` (else the run's
        temporary folder) and the view is zoomed onto the meters (:mod:`rampnet.sim.gui`).
        The simulation is the same as without the GUI.
    sumo_args : sequence of str
        Extra SUMO options on top of the scenario's own (its configuration's and
        ``extra_args``).
    output_dir : Path, optional
        Folder for SUMO's own outputs of each run (the stations' E1 file
        ``e1_stations.xml``, the scenario's other detector files, and every output an option
        names, such as ``--statistic-output``), and SUMO's messages with its warnings in
        ``sumo.log`` (:mod:`rampnet.sim.sumo_log`; unless the scenario sets ``message-log`` or
        ``error-log`` itself); created if missing. None (default) keeps none, and SUMO's
        warnings are not shown (``--no-warnings``).

    Raises
    ------
    ConfigError
        A scenario that does not fit its network, a bad option, the GUI on libsumo or without
        a display (:func:`rampnet.sim.gui.require_display`), or a scenario that sets a SUMO
        option the GUI needs (:data:`rampnet.sim.gui.GUI_OPTIONS`).

    Notes
    -----
    The network is checked against the scenario in the constructor, before SUMO starts.
    """

    def __init__(
        self,
        scenario: Scenario | str | Path,
        *,
        backend: BackendName = "libsumo",
        gui: bool | GuiSettings = False,
        sumo_args: Sequence[str] = (),
        output_dir: Path | None = None,
    ) -> None:
        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        self.index: NetworkIndex = check_network(self.scenario)
        #: The GUI's settings; None for a world without GUI.
        self.gui: GuiSettings | None = (
            gui if isinstance(gui, GuiSettings) else GuiSettings() if gui else None
        )
        self._backend = Backend(backend, self.gui is not None)
        self._sumo_args = parse_args(tuple(sumo_args), "World sumo_args") if sumo_args else []
        if self.gui is not None:
            taken = [s for s in [*self.index.sumo_options, *self._sumo_args]
                     if s.option.name in GUI_OPTIONS]  # fmt: skip
            if taken:
                raise ConfigError(
                    f"with the GUI rampnet sets SUMO option --{taken[0].option.name} itself; "
                    f"remove it from {taken[0].source} (value {taken[0].value!r})"
                )
            require_display()
        self.output_dir = None if output_dir is None else Path(output_dir).resolve()
        if self.output_dir is not None:
            if ":" in str(self.output_dir):
                raise ConfigError(
                    f"output_dir {str(self.output_dir)!r} has a ':', which SUMO reads as a "
                    f"host:port socket address; choose a folder without one"
                )
            self.output_dir.mkdir(parents=True, exist_ok=True)
        self._workdir = Path(tempfile.mkdtemp(prefix="rampnet-world-"))
        self._additional = write_run_files(
            self.scenario, self.index, self._workdir, self.output_dir
        )
        control = self.scenario.control
        self._dt = self.scenario.sumo.step_length_s
        self._steps_per_interval = round(control.interval_s / self._dt)
        self._green_steps = max(1, round(control.green_s / self._dt))
        self._station_loops = [s.loops for s in self.scenario.stations]
        self._meter_loops = [
            meter_loop_ids(i, links.ramp_lanes) for i, links in enumerate(self.index.meters)
        ]
        self._queue_edges = [e for m in self.scenario.meters for e in m.queue_edges]
        incidence = np.zeros((len(self.scenario.meters), len(self._queue_edges)))
        col = 0
        for i, meter in enumerate(self.scenario.meters):
            incidence[i, col : col + len(meter.queue_edges)] = 1.0
            col += len(meter.queue_edges)
        self._edge_to_meter = incidence
        self._tls = sorted({links.tls for links in self.index.meters})
        #: Meters whose queue the loops estimate, and their (queue, passage) loop ids.
        self._estimated = [i for i, q in enumerate(self.index.queue_loops) if q is not None]
        queue_groups = [
            [q.queue_loop.id, q.passage_loop.id] for q in self.index.queue_loops if q is not None
        ]
        groups = [*self._station_loops, *self._meter_loops, *queue_groups]
        ends = np.cumsum([len(g) for g in groups])
        parts = [slice(int(e) - len(g), int(e)) for g, e in zip(groups, ends, strict=True)]
        self._station_parts = parts[: self.n_stations]  # each station's loops in the reader
        self._meter_parts = parts[self.n_stations : self.n_stations + self.n_meters]
        self._queue_parts = parts[self.n_stations + self.n_meters :]
        self._loops = LoopIntervalReader([d for g in groups for d in g], self._dt)
        #: The last interval's per-loop readings: the stations' loops in scenario order, the
        #: meters' stop-line loops, then each estimated meter's queue and passage loops (None
        #: before the first interval).
        self.last_loop_readings: LoopReadings | None = None
        self._estimators: list[QueueEstimator] = []
        self._last_green = np.zeros(self.n_meters, dtype=bool)
        #: The last interval's estimator input per meter (None for a meter without queue loops).
        self.last_queue_inputs: list[LoopCounts | None] = [None] * self.n_meters
        self._clocks: list[MeterClock] = []
        self._waits = RampWaitTracker([m.queue_edges for m in self.scenario.meters], self._dt)
        sumo = self.scenario.sumo
        self._ask_backlog = uses_depart_edge([*sumo.routes, *sumo.additional])
        self._backlog = InsertionBacklog(self._queue_edges, ask_every_step=self._ask_backlog)
        self._in_network = NetworkCount()
        #: The last interval's finished waits per meter: each vehicle's ``(id, start_s, end_s)``
        #: (:meth:`rampnet.sim.ramp_waits.RampWaitTracker.take`; empty before the first one).
        self.last_ramp_waits: list[list[tuple[str, float, float]]] = [
            [] for _ in self.scenario.meters
        ]
        self._step = 0  # absolute SUMO step
        self.k: int | None = None  # next control step to run; None before reset

    # ----------------------------------------------------------------- life cycle
    @property
    def n_stations(self) -> int:
        return len(self.scenario.stations)

    @property
    def n_meters(self) -> int:
        return len(self.scenario.meters)

    @property
    def first_step(self) -> int:
        """The control step the next :meth:`step` runs (k < 0 in a ``law`` burn-in).

        Raises
        ------
        SimulationError
            Before :meth:`reset`.
        """
        if self.k is None:
            raise SimulationError("the world has not been reset")
        return self.k

    @property
    def done(self) -> bool:
        """True once the analysis window has been run (or before the first reset)."""
        return self.k is None or self.k >= self.scenario.control.steps

    @property
    def time_s(self) -> float:
        """Current simulation time (s)."""
        return self._step * self._dt

    def reset(self, seed: int = 0, *, burn_in: str = "dark") -> IntervalMeasurement:
        """Start a fresh simulation with SUMO's ``--seed`` and run the burn-in's dark part.

        Parameters
        ----------
        seed : int
            SUMO random seed (arrivals, driver imperfection).
        burn_in : {"dark", "law", "alinea"}
            ``dark``: run the whole burn-in with the meters dark; ``law`` or ``alinea``: only its
            first interval, so that the caller meters the rest with :meth:`step` (k < 0), as a
            scenario's ``[control] burn_in`` asks (with its controller's law or with ALINEA).

        Returns
        -------
        IntervalMeasurement
            The last interval run: k = -1 for a dark burn-in, k = -burn_in_steps otherwise;
            either way the first measurement a law acts on.
        """
        control = self.scenario.control
        if burn_in not in BURN_IN_MODES:
            raise ConfigError(f"burn_in must be one of {list(BURN_IN_MODES)}, got {burn_in!r}")
        if control.burn_in_steps < 1:
            raise SimulationError(
                f"scenario {self.scenario.name!r}: burn_in_s must be at least one control "
                f"interval ({control.interval_s} s) so that the first step has a measurement"
            )
        sumo = self.scenario.sumo
        end_s = control.burn_in_s + control.duration_s
        args = [
            "-n", str(sumo.net),
            "-r", ",".join(str(p) for p in sumo.routes),
            "-a", ",".join(str(p) for p in self._additional),
            "--step-length", f"{self._dt:g}",
            "--begin", "0",
            "--end", f"{end_s:g}",
            "--seed", str(int(seed)),
            *command_line([*self.index.sumo_options, *self._sumo_args], self.output_dir,
                          defaults=(*_SUMO_DEFAULTS, *log_options(self.output_dir))),
        ]  # fmt: skip
        if self.gui is not None:
            folder = self._workdir if self.output_dir is None else self.output_dir
            args += gui_options(self.gui, write_gui_settings(folder, self.gui))
        api = self._backend.start(args)
        if self.gui is not None:
            lanes = [lane for links in self.index.meters for lane in links.ramp_lanes]
            api.gui.setBoundary(VIEW_ID, *meter_view(api.lane.getShape(lane) for lane in lanes))
        self._step = 0
        self._clocks = [MeterClock(self._green_steps, self._dt) for _ in self.scenario.meters]
        self._waits = RampWaitTracker([m.queue_edges for m in self.scenario.meters], self._dt)
        self._backlog = InsertionBacklog(self._queue_edges, ask_every_step=self._ask_backlog)
        self._in_network = NetworkCount()
        self._estimators = [
            QueueEstimator(q.length_m, self.scenario.queue_estimate)
            for q in self.index.queue_loops
            if q is not None
        ]
        self._last_green[:] = False
        self.last_queue_inputs = [None] * self.n_meters
        for edge in self._queue_edges:
            api.edge.subscribe(edge, [_LAST_STEP_VEHICLE_NUMBER, VEHICLE_ID_LIST])
        api.simulation.subscribe(
            [
                _VAR_LOADED_VEHICLES_IDS,
                _VAR_DEPARTED_VEHICLES_IDS,
                _VAR_ARRIVED_VEHICLES_NUMBER,
                _VAR_ARRIVED_VEHICLES_IDS,
                _VAR_TELEPORT_STARTING_VEHICLES_NUMBER,
                _VAR_TELEPORT_STARTING_VEHICLES_IDS,
                _VAR_TELEPORT_ENDING_VEHICLES_IDS,
            ]
        )
        self._loops.subscribe(api)
        dark_steps = control.burn_in_steps if burn_in == "dark" else 1
        last = None
        for b in range(dark_steps):
            last = self._run_interval(k=b - control.burn_in_steps, rates=None)
        self.k = dark_steps - control.burn_in_steps
        assert last is not None  # burn_in_steps >= 1 checked above
        return last

    def screenshot(self, path: Path) -> None:
        """Save the GUI's view as an image (PNG for ``.png``) once the next SUMO step is drawn.

        SUMO takes it at the end of the next simulation step, so the file is there after the
        next :meth:`step` (or :meth:`reset`'s burn-in).

        Parameters
        ----------
        path : Path
            The image file (its suffix picks the format).

        Raises
        ------
        SimulationError
            Without the GUI, or before :meth:`reset`.
        """
        if self.gui is None:
            raise SimulationError("World.screenshot() needs the GUI (World(..., gui=True))")
        if not self._backend.running:
            raise SimulationError("World.screenshot() before reset()")
        self._backend.api.gui.screenshot(VIEW_ID, str(Path(path).resolve()))

    def close(self) -> None:
        """Stop SUMO and remove the run's temporary files."""
        self._backend.close()
        self.k = None
        shutil.rmtree(self._workdir, ignore_errors=True)

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ----------------------------------------------------------------- control
    def rates_vector(self, rates: Mapping[str, float] | Sequence[float] | np.ndarray) -> np.ndarray:
        """Validate rates given by meter id or in scenario order; shape (m,), veh/h.

        Raises
        ------
        RateOutOfRangeError
            If a meter is missing or unknown, or a rate is not finite or outside [r_min, r_max].
        """
        control = self.scenario.control
        ids = self.scenario.meter_ids
        if isinstance(rates, Mapping):
            unknown = set(rates) - set(ids)
            if unknown:
                raise RateOutOfRangeError(f"rates given for unknown meter(s) {sorted(unknown)}")
            missing = [m for m in ids if m not in rates]
            if missing:
                raise RateOutOfRangeError(f"no rate given for meter(s) {missing}")
            values = [rates[m] for m in ids]
        else:
            values = list(np.asarray(rates, dtype=object).ravel())
            if len(values) != len(ids):
                raise RateOutOfRangeError(
                    f"expected {len(ids)} rates (one per meter {list(ids)}), got {len(values)}"
                )
        return np.array(
            [
                check_rate(m, v, control.r_min_veh_h, control.r_max_veh_h)
                for m, v in zip(ids, values, strict=True)
            ]
        )

    def step(
        self,
        rates: Mapping[str, float] | Sequence[float] | np.ndarray,
        dark: Sequence[bool] | np.ndarray | None = None,
    ) -> IntervalMeasurement:
        """Apply one rate per meter for one control interval and measure it.

        Parameters
        ----------
        rates : mapping of meter id to veh/h, or array-like of shape (m,)
            Rates in [r_min, r_max] veh/h; anything else is rejected before SUMO advances.
        dark : array-like of bool, shape (m,), optional
            Meters switched off for the interval (all green; their rate is not applied and the
            measurement reports r_max, as for the burn-in's dark meters). Default: none.

        Returns
        -------
        IntervalMeasurement
        """
        if self.k is None or not self._backend.running:
            raise SimulationError("World.step() before reset()")
        if self.done:
            raise SimulationError(
                f"the analysis window of {self.scenario.control.steps} steps is over; reset()"
            )
        vector = self.rates_vector(rates)
        off = np.zeros(self.n_meters, dtype=bool) if dark is None else np.asarray(dark, bool)
        if off.shape != (self.n_meters,):
            raise RateOutOfRangeError(
                f"dark must hold one flag per meter {list(self.scenario.meter_ids)}, got "
                f"{np.asarray(dark).tolist()!r}"
            )
        measurement = self._run_interval(self.k, vector, off)
        self.k += 1
        return measurement

    # ----------------------------------------------------------------- internals
    def _apply(
        self, rates: np.ndarray | None, dark: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, list[int | None]]:
        n = self._steps_per_interval
        masks = []
        for i, clock in enumerate(self._clocks):
            if rates is None or dark[i]:
                masks.append(clock.dark(self._step, n))
            else:
                masks.append(clock.plan(self._step, n, float(rates[i])))
        api = self._backend.api
        tl = api.trafficlight
        for tls in self._tls:
            entries = [
                (links.ramp_links, links.green_state, masks[i])
                for i, links in enumerate(self.index.meters)
                if links.tls == tls
            ]
            phases = program_phases(self.index.tls_held_state[tls], entries, self._dt)
            logic = tl.Logic(_PROGRAM_ID, 0, 0, [tl.Phase(d, s) for d, s in phases])
            tl.setProgramLogic(tls, logic)
            tl.setProgram(tls, _PROGRAM_ID)
            tl.setPhase(tls, 0)
        green_share = np.array([100.0 * m.mean() for m in masks])
        r_max = self.scenario.control.r_max_veh_h
        applied = np.full(self.n_meters, r_max) if rates is None else np.where(dark, r_max, rates)
        greens: list[int | None] = []
        for i, mask in enumerate(masks):
            before = np.concatenate([[self._last_green[i]], mask[:-1]])
            # a dark meter, or one at a rate that leaves no red, offers no greens to count
            off = rates is None or bool(dark[i]) or bool(mask.all())
            greens.append(None if off else int(np.sum(mask & ~before)))
            self._last_green[i] = bool(mask[-1])
        return applied, green_share, greens

    def _run_interval(
        self, k: int, rates: np.ndarray | None, dark: np.ndarray | None = None
    ) -> IntervalMeasurement:
        api = self._backend.api
        n = self._steps_per_interval
        t_start = self.time_s
        dark = np.full(self.n_meters, rates is None) if dark is None else dark
        applied, green_share, greens = self._apply(rates, dark)
        edge_veh = np.zeros((n, len(self._queue_edges)))
        edge_pending = np.zeros((n, len(self._queue_edges)))
        in_system = np.zeros(n)
        arrived = teleports = 0
        sim, vehicle, edges = api.simulation, api.vehicle, self._queue_edges
        stat = sim.getParameter
        try:
            for s in range(n):
                api.simulationStep()
                self._step += 1
                self._loops.after_step(api, self.time_s)
                results = api.edge.getAllSubscriptionResults()
                for j, edge in enumerate(edges):
                    edge_veh[s, j] = results[edge][_LAST_STEP_VEHICLE_NUMBER]
                counts = sim.getSubscriptionResults()
                waiting = int(stat("", "stats.vehicles.waiting"))
                edge_pending[s] = self._backlog.after_step(
                    api,
                    counts[_VAR_LOADED_VEHICLES_IDS],
                    counts[_VAR_DEPARTED_VEHICLES_IDS],
                    int(stat("", "stats.vehicles.loaded")),
                    waiting,
                )
                arrived_ids = counts[_VAR_ARRIVED_VEHICLES_IDS]
                self._waits.after_step(results, vehicle, arrived_ids, self.time_s)
                arrived += counts[_VAR_ARRIVED_VEHICLES_NUMBER]
                teleports += counts[_VAR_TELEPORT_STARTING_VEHICLES_NUMBER]
                running = self._in_network.after_step(
                    api,
                    int(stat("", "stats.vehicles.running")),
                    counts[_VAR_TELEPORT_STARTING_VEHICLES_IDS],
                    counts[_VAR_TELEPORT_ENDING_VEHICLES_IDS],
                    arrived_ids,
                )
                in_system[s] = running + waiting
        except Exception as exc:
            self.k = None
            raise SimulationError(f"SUMO failed at t = {self.time_s} s: {exc}") from exc
        sumo_running = vehicle.getIDCount()  # once per interval: the kept count checked
        if sumo_running != running:
            self.k = None
            raise SimulationError(
                f"at t = {self.time_s} s the world counted {running} vehicles in the network, "
                f"SUMO {sumo_running} (rampnet.sim.step_counts.NetworkCount)"
            )
        waits = self._waits.take()
        self.last_ramp_waits = waits
        readings = self.last_loop_readings = self._loops.finish(api, self.time_s, n * self._dt)
        occupancy = np.array([readings.occupancy_pct[p].mean() for p in self._station_parts])
        loop_counts = [readings.count_veh[p] for p in self._station_parts]
        loop_speeds = [readings.speed_m_s[p] for p in self._station_parts]
        flow = np.array([c.sum() for c in loop_counts]) * 3600.0 / (n * self._dt)
        speed = np.array(
            [
                float(np.sum(c[c > 0] * v[c > 0]) / c.sum()) if c.sum() > 0 else np.nan
                for c, v in zip(loop_counts, loop_speeds, strict=True)
            ]
        )
        discharged = np.array([readings.count_veh[p].sum() for p in self._meter_parts])
        queue_per_step = edge_veh @ self._edge_to_meter.T  # (n, m)
        backlog_per_step = edge_pending @ self._edge_to_meter.T
        estimate, between = self._estimate_queues(readings, greens)
        return IntervalMeasurement(
            k=k,
            t_start_s=t_start,
            t_end_s=self.time_s,
            occupancy_pct=occupancy,
            flow_veh_h=flow,
            speed_m_s=speed,
            rate_veh_h=applied,
            dark=dark.copy(),
            green_share_pct=green_share,
            queue_veh=queue_per_step[-1].copy(),
            max_queue_veh=queue_per_step.max(axis=0),
            max_queue_incl_backlog_veh=(queue_per_step + backlog_per_step).max(axis=0),
            backlog_veh=backlog_per_step[-1].copy(),
            discharged_veh=discharged,
            ramp_time_veh_s=(queue_per_step + backlog_per_step).sum(axis=0) * self._dt,
            tts_veh_h=float(in_system.sum() * self._dt / 3600.0),
            arrived_veh=int(arrived),
            running_veh=int(running),
            waiting_veh=waiting,
            teleports=int(teleports),
            ramp_waits_s=tuple(np.array([end - start for _, start, end in done]) for done in waits),
            oldest_wait_s=self._waits.oldest_s(self.time_s),
            queue_estimate_veh=estimate,
            queue_between_loops_veh=between,
        )

    def _estimate_queues(
        self, readings: LoopReadings, greens: list[int | None]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Each estimated meter's estimate and the true vehicles between its loops (veh), NaN
        for the other meters; stores the estimators' input in :attr:`last_queue_inputs`."""
        estimate = np.full(self.n_meters, np.nan)
        between = np.full(self.n_meters, np.nan)
        inputs: list[LoopCounts | None] = [None] * self.n_meters
        for i, part, estimator in zip(self._estimated, self._queue_parts, self._estimators,
                                      strict=True):  # fmt: skip
            c_in, c_out = readings.count_veh[part]
            counts = LoopCounts(
                count_in_veh=float(c_in),
                count_out_veh=float(c_out),
                occupancy_in_pct=float(readings.occupancy_pct[part][0]),
                greens=greens[i],
                passage_speed_m_s=float(readings.speed_m_s[part][1]),
            )
            inputs[i] = counts
            estimate[i] = estimator.update(counts)
            between[i] = self._vehicles_between_loops(i)
        self.last_queue_inputs = inputs
        return estimate, between

    def _vehicles_between_loops(self, i: int) -> float:
        """Vehicles whose back is past meter ``i``'s queue loop and not yet past its passage
        loop (the loops count a vehicle when its back leaves them), now."""
        loops = self.index.queue_loops[i]
        assert loops is not None  # only estimated meters are asked
        api = self._backend.api
        first, last = loops.edges[0], loops.edges[-1]
        q_pos, p_pos = loops.queue_loop.pos_m, loops.passage_loop.pos_m
        n = 0
        for edge in loops.edges:
            for vid in api.edge.getLastStepVehicleIDs(edge):
                if edge not in (first, last):
                    n += 1
                    continue
                back = api.vehicle.getLanePosition(vid) - api.vehicle.getLength(vid)
                if (edge != first or back >= q_pos) and (edge != last or back < p_pos):
                    n += 1
        # on a junction between two of the edges: past the queue loop and not yet the passage
        # loop (a vehicle whose front is past a junction is on the next edge)
        for lane in loops.junction_lanes:
            n += len(api.lane.getLastStepVehicleIDs(lane))
        return float(n)
