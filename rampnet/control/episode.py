"""Run one controller on one seed in this process: the world plus one local law per meter."""

from __future__ import annotations

import dataclasses
import functools
import time
from dataclasses import InitVar, dataclass, field
from pathlib import Path

import numpy as np

from rampnet.common.activation import MeterActivation
from rampnet.common.checks import config_nonnegative
from rampnet.common.errors import ConfigError
from rampnet.common.scenario import Scenario
from rampnet.control.specs import ControllerSpec
from rampnet.sim.backend import BackendName
from rampnet.sim.gui import GuiSettings
from rampnet.sim.measurement import IntervalMeasurement
from rampnet.sim.metrics import RunMetrics, run_metrics
from rampnet.sim.world import World

__all__ = ["EpisodeResult", "run_episode"]


@dataclass
class EpisodeResult:
    """Everything one (controller, seed) run produced.

    Attributes
    ----------
    controller : str
        The controller's label.
    seed : int
    scenario : Scenario
        The scenario as run (with any duration / burn-in override).
    measurements : list of IntervalMeasurement
        The intervals the run kept: the last dark burn-in interval, then every metered one
        (with ``[control] burn_in = "law"`` or ``"alinea"`` those of the burn-in too, k < 0).
    notes : list of (k, meter id, note)
        What the laws reported (held rates on bad measurements, active queue overrides), with
        the step k of the interval the rate ran.
    sources : list of tuple of str
        Where each meter's rate came from (``local`` or ``mpc``), one entry per metered
        interval: ``sources[j]`` ran ``measurements[j + 1]``.
    solver : list of dict
        Per metered interval as ``sources``, the MPC's status, solve time (s), iterations
        (empty for laws).
    wall_s : float
        Wall time of the run (s).
    station_targets_pct : ndarray of shape (n,), optional (init only)
        The per-station targets the controller tracked (%), from
        :meth:`ControllerSpec.station_targets`; None for the scenario's one target (allowed only
        under ``target = "fixed"``).
    targets_pct : ndarray, shape (n,)
        The targets every metric, table and plot measures from (%).
    """

    controller: str
    seed: int
    scenario: Scenario
    measurements: list[IntervalMeasurement]
    notes: list[tuple[int, str, str]] = field(default_factory=list)
    sources: list[tuple[str, ...]] = field(default_factory=list)
    solver: list[dict[str, object]] = field(default_factory=list)
    wall_s: float = 0.0
    station_targets_pct: InitVar[np.ndarray | None] = None
    targets_pct: np.ndarray = field(init=False)

    def __post_init__(self, station_targets_pct: np.ndarray | None) -> None:
        control, n = self.scenario.control, len(self.scenario.station_ids)
        if station_targets_pct is None:
            if control.target == "auto":
                raise ConfigError(
                    f'{self.controller!r} on {self.scenario.name!r}: target = "auto" needs the '
                    f"per-station targets the controller tracked (station_targets_pct)"
                )
            station_targets_pct = np.full(n, control.target_occupancy_pct)
        targets = np.array(station_targets_pct, dtype=float)
        if targets.shape != (n,):
            raise ConfigError(
                f"station_targets_pct has shape {targets.shape}, expected ({n},) (stations)"
            )
        self.targets_pct = targets

    @functools.cached_property
    def metrics(self) -> RunMetrics:
        """The run's metrics (computed once; every result table reads them), the occupancy
        deviation measured from the targets the controller tracked."""
        return run_metrics(
            self.measurements,
            self.scenario.station_ids,
            self.scenario.meter_ids,
            self.targets_pct,
            self.scenario.wait_limits_s,
        )


def run_episode(
    scenario: Scenario,
    controller: ControllerSpec,
    seed: int,
    *,
    dither_veh_h: float = 0.0,
    dither_seed: int | None = None,
    progress: bool = False,
    output_dir: Path | None = None,
    gui: GuiSettings | None = None,
) -> EpisodeResult:
    """Run ``controller`` over ``scenario``'s burn-in and analysis window with SUMO seed ``seed``.

    The meters are dark during the burn-in, or from the burn-in's second interval on metered by
    the controller (``[control] burn_in = "law"``) or by ALINEA whatever the controller
    (``"alinea"``, the study's start; the controller takes over at k = 0, source ``local`` before).
    With ``[control] activation`` a meter is dark (source ``dark``) until its station, or the
    largest reading of its zone of stations (``activation_stations``,
    :attr:`rampnet.common.scenario.Scenario.activation_zones`), calls for it
    (:class:`rampnet.common.activation.MeterActivation`, from its first metered interval on);
    its controller decides every step regardless, so its state follows the run.

    Parameters
    ----------
    scenario : Scenario
    controller : ControllerSpec
    seed : int
    dither_veh_h : float
        Excitation for identification: a uniform pseudo-random offset in
        [-dither, +dither] veh/h added to every law's rate each step, then clipped to the bounds
        (0: none). The law starts its next step from the dithered rate actually applied.
    dither_seed : int, optional
        Seed of the dither sequence (default: ``seed``).
    progress : bool
        Show a per-step progress bar (tqdm).
    output_dir : Path, optional
        Folder for SUMO's outputs of the run (see :class:`rampnet.sim.world.World`); None keeps
        none.
    gui : GuiSettings, optional
        Run the world in ``sumo-gui`` over TraCI with these settings (its settings file goes
        into ``output_dir``; :mod:`rampnet.sim.gui`); None (default): ``sumo`` on libsumo. The
        run is the same either way.

    Returns
    -------
    EpisodeResult
    """
    dither_veh_h = config_nonnegative("run_episode", "dither_veh_h", dither_veh_h)
    started = time.perf_counter()
    step_controller = controller.build(scenario)
    control = scenario.control
    burn_in_controller = (
        ControllerSpec.parse("alinea").build(scenario) if control.burn_in == "alinea" else None
    )
    rng = np.random.default_rng(seed if dither_seed is None else dither_seed)
    settings = control.activation_settings
    switches = [MeterActivation(settings) for _ in scenario.meters]
    zones = scenario.activation_zones
    notes: list[tuple[int, str, str]] = []
    sources: list[tuple[str, ...]] = []
    solver: list[dict[str, object]] = []
    backend: BackendName = "libsumo" if gui is None else "traci"
    with World(scenario, output_dir=output_dir, backend=backend, gui=gui or False) as world:
        measurement = world.reset(seed=seed, burn_in=control.burn_in)
        history = [measurement]
        steps = range(world.first_step, control.steps)
        if progress:
            from tqdm import tqdm

            steps = tqdm(steps, desc=f"{controller.label} seed {seed}", unit="step", leave=False)
        for k in steps:
            if burn_in_controller is None or k >= 0:
                decision = step_controller.decide(measurement)
            else:
                seen = step_controller.observe(measurement)
                decision = burn_in_controller.decide(measurement)
                if seen:
                    decision = dataclasses.replace(decision, solver={**decision.solver, **seen})
            rates = decision.rates_veh_h.copy()
            notes += [(k, meter, note) for meter, note in decision.notes]
            sources.append(decision.sources)
            solver.append(decision.solver)
            if dither_veh_h > 0:
                rates += rng.uniform(-dither_veh_h, dither_veh_h, size=rates.shape)
                np.clip(rates, control.r_min_veh_h, control.r_max_veh_h, out=rates)
            dark = np.array(
                [
                    not switch.update_zone(measurement.occupancy_pct, measurement.flow_veh_h, zone)
                    for switch, zone in zip(switches, zones, strict=True)
                ]
            )
            if dark.any():
                sources[-1] = tuple(
                    "dark" if off else s for off, s in zip(dark, sources[-1], strict=True)
                )
            measurement = world.step(rates, dark)
            history.append(measurement)
    return EpisodeResult(
        controller=controller.label,
        seed=seed,
        scenario=scenario,
        measurements=history,
        notes=notes,
        sources=sources,
        solver=solver,
        wall_s=time.perf_counter() - started,
        station_targets_pct=step_controller.station_targets_pct,
    )
