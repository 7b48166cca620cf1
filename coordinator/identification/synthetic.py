"""Synthetic corridor data: a cell-transmission model with metered ramps, for tests and benchmarks.

Not a traffic simulator of record; it stands in for recorded SUMO runs where a test or a
benchmark needs corridor-like (occupancy, rate, flow) trajectories of any size in milliseconds.

Layout: n cells of ``cell_km`` along a ``lanes``-lane freeway; on-ramp i (meter ``M<i>``) merges
at the start of cell i, station ``S<i>`` measures cell i, an off-ramp at the end of cell i takes
the share ``exit_share`` of its outflow. The last cell discharges into a bottleneck of
``bottleneck_share`` of the capacity, so high demand congests the corridor from the end.
Triangular fundamental diagram (free speed, capacity, jam density); occupancy (%) is density
(veh/km/lane) times ``occ_per_density``. Ramps store their excess demand in a queue. Meters run
ALINEA on their station (K_R = 70 veh/h/%, ô = 15 %) plus a uniform dither, or random rates.

Each seed draws a demand level and its own noise; each run is one :class:`Trajectory` whose
first state is the last burn-in interval (meters dark at r_max), as the world records them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rampnet.common.checks import config_integer
from rampnet.common.errors import ConfigError
from rampnet.coordinator.identification.dataset import Dataset, Trajectory
from rampnet.coordinator.identification.topology import Topology

__all__ = ["CorridorConfig", "corridor_dataset", "corridor_topology", "simulate_corridor"]


@dataclass(frozen=True)
class CorridorConfig:
    """Settings of the synthetic corridor (units in the names).

    Attributes
    ----------
    n : int
        Cells = stations = meters.
    steps : int
        Control steps recorded after the burn-in.
    burn_in_steps : int
        Control steps with meters dark before recording (>= 1).
    interval_s, substep_s : float
        Control interval and simulation step (s); the step must divide the interval.
    controller : {"alinea", "random"}
    dither_veh_h : float
        Uniform dither added to ALINEA's rate (veh/h).
    demand_range : (float, float)
        Range of the per-seed demand multiplier.
    """

    n: int = 8
    steps: int = 30
    burn_in_steps: int = 5
    interval_s: float = 120.0
    substep_s: float = 10.0
    lanes: int = 3
    cell_km: float = 1.2
    v_free_km_h: float = 90.0
    capacity_veh_h_lane: float = 2000.0
    jam_density_veh_km_lane: float = 150.0
    occ_per_density: float = 0.65
    mainline_veh_h: float = 4800.0
    ramp_min_veh_h: float = 600.0
    ramp_max_veh_h: float = 900.0
    exit_share: float = 0.12
    bottleneck_share: float = 0.8
    demand_range: tuple[float, float] = (0.85, 1.15)
    occ_noise_pct: float = 0.3
    flow_noise_veh_h: float = 60.0
    controller: str = "alinea"
    dither_veh_h: float = 150.0
    gain_veh_h_pct: float = 70.0
    target_pct: float = 15.0
    r_min_veh_h: float = 200.0
    r_max_veh_h: float = 1800.0

    def __post_init__(self) -> None:
        config_integer("CorridorConfig", "n", self.n, low=1)
        if self.steps < 1 or self.burn_in_steps < 1:
            raise ConfigError("CorridorConfig.steps and burn_in_steps must be >= 1")
        ratio = self.interval_s / self.substep_s
        if self.substep_s <= 0 or abs(ratio - round(ratio)) > 1e-9:
            raise ConfigError("CorridorConfig.substep_s must divide interval_s")
        if self.v_free_km_h * self.substep_s / 3600.0 > self.cell_km:
            raise ConfigError("CorridorConfig: substep too long for the cell (CFL condition)")
        if self.controller not in ("alinea", "random"):
            raise ConfigError(
                f"CorridorConfig.controller must be 'alinea' or 'random', got {self.controller!r}"
            )
        if not 0 <= self.exit_share < 1 or not 0 < self.bottleneck_share <= 1:
            raise ConfigError("CorridorConfig: exit_share in [0, 1), bottleneck_share in (0, 1]")


def corridor_topology(n: int) -> Topology:
    """Chain topology of the synthetic corridor: S1 -> S2 -> ...; meter Mi feeds Si."""
    return Topology.chain([f"S{i}" for i in range(1, n + 1)], [f"M{i}" for i in range(1, n + 1)])


def _ramp_demand(n: int, low: float, high: float) -> np.ndarray:
    step = (7 * np.arange(1, n + 1)) % 4
    return low + step * (high - low) / 3.0


def simulate_corridor(config: CorridorConfig, seed: int) -> Trajectory:
    """One run of the synthetic corridor.

    Parameters
    ----------
    config : CorridorConfig
    seed : int
        Demand level, dither and noise.

    Returns
    -------
    Trajectory
        T = ``steps + 1`` states (x %, flow veh/h), ``steps`` rates (veh/h).
    """
    c = config
    rng = np.random.default_rng(seed)
    n, lanes = c.n, c.lanes
    dt_h = c.substep_s / 3600.0
    sub = round(c.interval_s / c.substep_s)
    q_max = c.capacity_veh_h_lane
    rho_c = q_max / c.v_free_km_h
    w = q_max / (c.jam_density_veh_km_lane - rho_c)
    level = rng.uniform(*c.demand_range)
    ramp_base = _ramp_demand(n, c.ramp_min_veh_h, c.ramp_max_veh_h) * level
    total = c.burn_in_steps + c.steps

    def profile(step: float) -> float:  # a demand peak in the middle of the record
        mid = c.burn_in_steps + 0.5 * c.steps
        return 1.0 + 0.15 * math.exp(-(((step - mid) / (0.25 * c.steps + 1)) ** 2))

    rho = np.full(n, 0.6 * rho_c)
    queue = np.zeros(n)
    rates = np.full(n, c.r_max_veh_h)
    xs, flows, applied = [], [], []
    for k in range(total):
        recording = k >= c.burn_in_steps - 1
        occ_sum = np.zeros(n)
        out_sum = np.zeros(n)
        for s in range(sub):
            factor = profile(k + s / sub)
            main_in = c.mainline_veh_h * level * factor
            ramp_dem = ramp_base * factor
            send = np.minimum(c.v_free_km_h * rho, q_max) * lanes  # veh/h
            recv = np.minimum(q_max, w * (c.jam_density_veh_km_lane - rho)) * lanes
            ramp_flow = np.minimum(np.minimum(rates, queue / dt_h + ramp_dem), recv)
            room = np.maximum(recv - ramp_flow, 0.0)
            through = np.empty(n)  # mainline flow entering each cell
            through[0] = min(main_in, room[0])
            through[1:] = np.minimum(send[:-1] * (1.0 - c.exit_share), room[1:])
            outflow = np.empty(n)
            outflow[:-1] = through[1:] / (1.0 - c.exit_share)
            outflow[-1] = min(send[-1], c.bottleneck_share * q_max * lanes)
            rho = rho + dt_h / c.cell_km * (through + ramp_flow - outflow) / lanes
            rho = np.clip(rho, 0.0, c.jam_density_veh_km_lane)
            queue = np.maximum(queue + dt_h * (ramp_dem - ramp_flow), 0.0)
            occ_sum += rho * c.occ_per_density
            out_sum += outflow
        occ = np.clip(occ_sum / sub + rng.normal(0.0, c.occ_noise_pct, n), 0.0, 100.0)
        flow = np.maximum(out_sum / sub + rng.normal(0.0, c.flow_noise_veh_h, n), 0.0)
        if recording:
            xs.append(occ)
            flows.append(flow)
        if k >= c.burn_in_steps - 1 and k < total - 1:
            if c.controller == "alinea":
                new = rates + c.gain_veh_h_pct * (c.target_pct - occ)
                new = new + rng.uniform(-c.dither_veh_h, c.dither_veh_h, n)
            else:
                new = rng.uniform(c.r_min_veh_h, c.r_max_veh_h, n)
            rates = np.clip(new, c.r_min_veh_h, c.r_max_veh_h)
            applied.append(rates.copy())
    return Trajectory(
        x=np.array(xs),
        u=np.array(applied),
        flow=np.array(flows),
        station_ids=tuple(f"S{i}" for i in range(1, n + 1)),
        meter_ids=tuple(f"M{i}" for i in range(1, n + 1)),
        interval_s=c.interval_s,
        scenario=f"synthetic-corridor:{n}",
        controller=c.controller
        if c.controller == "random"
        else ("alinea+dither" if c.dither_veh_h > 0 else "alinea"),
        seed=seed,
        extra={
            "generator": "rampnet.coordinator.identification.synthetic",
            "demand_level": level,
            "dither_veh_h": c.dither_veh_h,
        },
    )


def corridor_dataset(config: CorridorConfig, seeds: range | list[int]) -> Dataset:
    """One trajectory per seed (kept separate)."""
    return Dataset(tuple(simulate_corridor(config, s) for s in seeds))
