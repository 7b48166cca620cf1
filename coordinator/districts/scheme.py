"""The distributed MPC: one MPC per district, iterating on each other's boundary predictions.

The scheme is the iterative distributed MPC of Camponogara, Jia, Krogh & Talukdar ("Distributed
model predictive control", IEEE Control Systems Magazine 22(1), 2002), in the two orders
Negenborn, De Schutter & Hellendoorn compare for transport networks ("Multi-agent model
predictive control for transportation networks: serial versus parallel schemes", Engineering
Applications of Artificial Intelligence 21(3), 2008). Each control step k:

1. Every district takes the measurement of its own stations and ramps, and the boundary
   stations' measured occupancy (stage 0). Its first guess of the boundary's trajectories over
   the horizon is what its neighbours predicted at the step before, shifted by one stage (the
   last stage held); at the first step, the measured occupancies and inputs held.
2. Iteration p = 1 … P: each district solves its MPC (:class:`~rampnet.coordinator.mpc.SQPMPC`
   on its :class:`~rampnet.coordinator.districts.model.DistrictModel`, every iteration warm
   started from the step's shifted previous plan) with the boundary trajectories it holds and
   publishes its prediction of the stations and meters on its neighbours' boundaries
   (:class:`~rampnet.common.wire.protocol.BoundaryPrediction`, encoded and decoded by the
   wire codec here too). ``jacobi`` (parallel): all districts solve on the predictions of
   iteration p - 1, then exchange. ``gauss-seidel`` (serial): the districts solve in turn, each
   on the latest predictions, its predecessors' of this iteration included. A district takes
   ``relaxation`` of a new prediction and keeps the rest of the trajectory it held (1: the new
   one as it is).
3. The iterations stop after ``iterations`` or once no boundary prediction moved by more than
   ``tolerance_pct`` (occupancy) and ``tolerance_veh_h`` (inputs) from the previous iteration's.
   Every district applies the first move of its last plan.

What is counted per step: messages published (one per district and iteration, when it has
something on a neighbour's boundary), deliveries (a message read by each neighbour that needs
it), their bytes, the iterations, the solve time of every district and the latency of the
scheme when the districts run in parallel (Jacobi: the slowest district per iteration, summed;
Gauss-Seidel: every solve in turn).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from rampnet.common.checks import config_integer, config_nonnegative, config_positive
from rampnet.common.errors import ConfigError, MeasurementError, RateOutOfRangeError
from rampnet.common.wire.protocol import BoundaryPrediction, Codec
from rampnet.coordinator.districts.model import DistrictModel, district_mpc_config
from rampnet.coordinator.districts.split import District, DistrictSplit
from rampnet.coordinator.model import DynamicsModel
from rampnet.coordinator.mpc import MPCConfig, MPCResult
from rampnet.coordinator.mpc.planning import Planner, RampReadings

__all__ = [
    "SCHEMES",
    "DistrictCoordinator",
    "DistrictMPC",
    "DistrictSettings",
    "DistrictStep",
    "prediction_change",
    "shifted_predictions",
]

#: The iteration orders.
SCHEMES = ("jacobi", "gauss-seidel")


@dataclass(frozen=True)
class DistrictSettings:
    """How the districts iterate.

    Attributes
    ----------
    scheme : {"jacobi", "gauss-seidel"}
        Parallel or serial iterations (module docstring).
    iterations : int
        Most iterations per step (>= 1).
    tolerance_pct : float
        Stop when no boundary occupancy prediction moved more than this (%, >= 0).
    tolerance_veh_h : float
        … and no boundary input prediction more than this (veh/h, >= 0).
    relaxation : float
        Share of a new prediction a district takes, in (0, 1].
    cooperative : bool
        Each district also predicts the neighbours' stations its own stations and meters act
        on, and weighs their tracking as the network MPC does (the cooperative district cost);
        False: each weighs its own stations only (the non-cooperative one). The cooperative
        districts' models read twice as far: split with twice the library's hops.
    """

    scheme: Literal["jacobi", "gauss-seidel"] = "jacobi"
    iterations: int = 3
    tolerance_pct: float = 0.5
    tolerance_veh_h: float = 20.0
    relaxation: float = 1.0
    cooperative: bool = True

    def __post_init__(self) -> None:
        owner = "DistrictSettings"
        if self.scheme not in SCHEMES:
            raise ConfigError(f"{owner}.scheme must be one of {SCHEMES}, got {self.scheme!r}")
        object.__setattr__(
            self, "iterations", config_integer(owner, "iterations", self.iterations, low=1)
        )
        for name in ("tolerance_pct", "tolerance_veh_h"):
            object.__setattr__(self, name, config_nonnegative(owner, name, getattr(self, name)))
        relaxation = config_positive(owner, "relaxation", self.relaxation)
        if relaxation > 1.0:
            raise ConfigError(f"{owner}.relaxation must be in (0, 1], got {relaxation!r}")
        object.__setattr__(self, "relaxation", relaxation)
        if not isinstance(self.cooperative, bool):
            raise ConfigError(
                f"{owner}.cooperative must be true or false, got {self.cooperative!r}"
            )


@dataclass(frozen=True)
class DistrictStep:
    """One step of the district MPC.

    Attributes
    ----------
    rates_veh_h : ndarray, shape (m,)
        Rates for the next interval (veh/h), network order; NaN for the meters of a district
        without a usable plan.
    planned : ndarray of bool, shape (m,)
        Which meters have a planned rate.
    solver : dict
        The step's record: ``status`` (``optimal`` … as the worst district's, or
        ``rejected_input``), ``solve_time_s`` (all solves), ``latency_s``, ``iterations`` (SQP
        iterations, all solves), ``district_iterations``, ``converged``, ``messages``,
        ``deliveries``, ``message_bytes``, ``boundary_change_pct`` / ``_veh_h`` (the last
        iteration's), ``districts`` (per district: status, solve time, SQP iterations) and
        ``x_pred`` (the districts' predictions in the network's order, occupancies then queues).
    """

    rates_veh_h: np.ndarray
    planned: np.ndarray
    solver: dict[str, object] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return bool(self.planned.all())


class DistrictCoordinator:
    """One district's MPC and what it knows of the network's order.

    Parameters
    ----------
    district : District
    split : DistrictSplit
    model : DynamicsModel
        The network's identified (SINDYc) model.
    config : MPCConfig
        The network MPC's configuration (restricted here to the district).
    cooperative : bool
        The cooperative district cost (:class:`DistrictSettings`).
    """

    def __init__(
        self,
        district: District,
        split: DistrictSplit,
        model: DynamicsModel,
        config: MPCConfig,
        *,
        cooperative: bool = False,
    ) -> None:
        self.district = district
        self.model = DistrictModel(
            model, district, config.horizon, 50.0 / config.r_max, cooperative=cooperative
        )
        self.config = district_mpc_config(config, split.station_ids, split.meter_ids, self.model)
        self.planner = Planner(self.model, self.config, linear=False)
        s_index = {s: i for i, s in enumerate(split.station_ids)}
        m_index = {m: i for i, m in enumerate(split.meter_ids)}
        self.own_s = np.array([s_index[s] for s in district.station_ids], dtype=int)
        self.pred_s = np.array(
            [s_index[s] for s in self.model.own_stations + self.model.acted_stations], dtype=int
        )
        self.own_m = np.array([m_index[m] for m in district.meter_ids], dtype=int)
        self.bnd_s = np.array([s_index[s] for s in self.model.boundary_stations], dtype=int)
        self.bnd_m = np.array([m_index[m] for m in self.model.boundary_meters], dtype=int)
        self._station_owner = {s: d.id for d in split.districts for s in d.station_ids}
        self._meter_owner = {m: d.id for d in split.districts for m in d.meter_ids}
        self.set_exports((), ())
        self._step: tuple[np.ndarray, np.ndarray] | None = None
        self._held: tuple[np.ndarray, np.ndarray] | None = None
        self._state: np.ndarray | None = None
        self._applied: np.ndarray | None = None
        self._warm: tuple[np.ndarray | None, tuple[np.ndarray, np.ndarray] | None] | None = None

    def set_exports(self, stations: tuple[str, ...], meters: tuple[str, ...]) -> None:
        """The own stations and meters its boundary messages carry (those a neighbour's model
        reads)."""
        self.export_s = tuple(stations)
        self.export_m = tuple(meters)
        self._exp_s = np.array([self.district.station_ids.index(s) for s in stations], dtype=int)
        self._exp_m = np.array([self.district.meter_ids.index(m) for m in meters], dtype=int)

    @property
    def horizon(self) -> int:
        return self.model.horizon

    @property
    def queue_slice(self) -> slice:
        """Where its ramp queues sit in its state (after the predicted stations and the
        register)."""
        return slice(self.model.n_pred + self.model.n_register, None)

    @property
    def reads(self) -> tuple[str, ...]:
        """The districts whose predictions its model reads, in the split's order."""
        owners = {self._station_owner[s] for s in self.model.boundary_stations}
        owners |= {self._meter_owner[m] for m in self.model.boundary_meters}
        return tuple(d for d in dict.fromkeys(self._station_owner.values()) if d in owners)

    def measured_inputs(self, applied_veh_h: np.ndarray, ramps: RampReadings | None) -> np.ndarray:
        """Every meter's measured model input (m,): the served flows where the model is fed
        them (the ramp-aware MPC), else the applied rates (veh/h)."""
        if self.planner.feeds_served_flow and ramps is not None:
            return np.asarray(ramps.served_veh_h, dtype=float)
        return np.asarray(applied_veh_h, dtype=float)

    def trajectories(
        self,
        occupancy: np.ndarray,
        measured_inputs: np.ndarray,
        messages: Mapping[str, BoundaryPrediction],
    ) -> tuple[np.ndarray, np.ndarray]:
        """The boundary trajectories it reads from ``messages`` (by district), stage 0 of the
        stations the measurement; (N, n_E) %, (N, m_E) veh/h. Without a message: the
        measurement held."""
        n_h = self.horizon
        stations = np.tile(occupancy[self.bnd_s], (n_h, 1))
        inputs = np.tile(measured_inputs[self.bnd_m], (n_h, 1))
        for j, sid in enumerate(self.model.boundary_stations):
            msg = messages.get(self._station_owner[sid])
            if msg is not None and sid in msg.station_ids:
                col = msg.station_ids.index(sid)
                for stage in range(1, n_h):
                    stations[stage, j] = msg.occupancy_pct[min(stage, msg.horizon)][col]
        for j, mid in enumerate(self.model.boundary_meters):
            msg = messages.get(self._meter_owner[mid])
            if msg is not None and mid in msg.meter_ids:
                col = msg.meter_ids.index(mid)
                for stage in range(n_h):
                    inputs[stage, j] = msg.input_veh_h[min(stage, msg.horizon - 1)][col]
        return stations, inputs

    def start(
        self,
        occupancy_pct: np.ndarray,
        applied_veh_h: np.ndarray,
        ramps: RampReadings | None,
        messages: Mapping[str, BoundaryPrediction],
    ) -> None:
        """Begin step k from the network's measurement and the first guesses ``messages``
        (the step before's predictions shifted, :func:`shifted_predictions`).

        Raises
        ------
        MeasurementError, RateOutOfRangeError
            A measurement its MPC cannot use.
        """
        occ = np.asarray(occupancy_pct, dtype=float)
        measured = self.measured_inputs(np.asarray(applied_veh_h, dtype=float), ramps)
        self._step = (occ, measured)
        self._held = self.trajectories(occ, measured, messages)
        self.begin(occ, applied_veh_h, ramps, self.model.register(*self._held))

    def iterate(
        self, messages: Mapping[str, BoundaryPrediction], relaxation: float = 1.0
    ) -> MPCResult | None:
        """One iteration of step k: its MPC on the trajectories ``messages`` give (``relaxation``
        of them, the rest the trajectories of its last iteration); None without a usable plan."""
        if self._step is None or self._held is None:
            raise ConfigError(f"district {self.district.id!r}: iterate before start")
        s, u = self.trajectories(*self._step, messages)
        if relaxation < 1.0:
            old_s, old_u = self._held
            s, u = (
                relaxation * s + (1 - relaxation) * old_s,
                relaxation * u + (1 - relaxation) * old_u,
            )
        self._held = (s, u)
        try:
            result = self.solve(self.model.register(s, u))
        except (MeasurementError, RateOutOfRangeError):
            return None
        return result if result.ok else None

    def _ramps(self, ramps: RampReadings | None) -> RampReadings | None:
        if ramps is None:
            return None
        return RampReadings(np.asarray(ramps.queue_veh, dtype=float)[self.own_m],
                            np.asarray(ramps.served_veh_h, dtype=float)[self.own_m])  # fmt: skip

    def observe(
        self,
        occupancy_pct: np.ndarray,
        applied_veh_h: np.ndarray,
        ramps: RampReadings | None,
        register: np.ndarray,
    ) -> None:
        """A burn-in measurement for the estimators (no plan)."""
        occ = np.concatenate([np.asarray(occupancy_pct, dtype=float)[self.pred_s], register])
        self.planner.observe(occ, np.asarray(applied_veh_h, dtype=float)[self.own_m],
                             self._ramps(ramps))  # fmt: skip

    def begin(
        self,
        occupancy_pct: np.ndarray,
        applied_veh_h: np.ndarray,
        ramps: RampReadings | None,
        register: np.ndarray,
    ) -> None:
        """Take step k's measurement (network order) with the first register guess.

        Raises
        ------
        MeasurementError, RateOutOfRangeError
            A measurement its MPC cannot use.
        """
        applied = np.asarray(applied_veh_h, dtype=float)[self.own_m]
        occ = np.concatenate([np.asarray(occupancy_pct, dtype=float)[self.pred_s], register])
        self._state = self.planner.estimate(occ, applied, self._ramps(ramps))
        self._applied = applied
        self._warm = self.planner.mpc.warm_state()  # type: ignore[union-attr]

    def solve(self, register: np.ndarray) -> MPCResult:
        """Solve step k's MPC with the boundary register ``register``, from the step's warm
        start (so every iteration of a step starts alike)."""
        if self._state is None or self._applied is None or self._warm is None:
            raise ConfigError(f"district {self.district.id!r}: solve before begin")
        state = self._state.copy()
        npr = self.model.n_pred
        state[npr : npr + self.model.n_register] = register
        self.planner.mpc.set_warm_state(self._warm)  # type: ignore[union-attr]
        return self.planner.solve(state, self._applied)[1]

    def inputs(self, result: MPCResult) -> np.ndarray:
        """What its plan feeds the model per stage (N, m_D, veh/h): the served flows with the
        ramp-aware MPC's capped queues, else the rates."""
        u = np.asarray(result.u_plan, dtype=float)
        if not self.planner.feeds_served_flow:
            return u
        demand = self.planner.demand_veh_h
        w = np.asarray(result.x_pred, dtype=float)[:, self.queue_slice]
        if demand is None or w.shape[1] != u.shape[1]:
            return u
        hours = self.config.interval_s / 3600.0
        return np.maximum(0.0, demand + (w[:-1] - w[1:]) / hours)

    def message(self, k: int, t_s: float, iteration: int, result: MPCResult) -> BoundaryPrediction:
        """Its boundary message of iteration ``iteration`` from the plan ``result``."""
        x = np.clip(np.asarray(result.x_pred, dtype=float)[:, : self.model.n_own], 0.0, 100.0)
        u = self.inputs(result)
        return BoundaryPrediction(
            k=int(k), t_s=max(0.0, float(t_s)), sender=f"district:{self.district.id}",
            district=self.district.id, iteration=int(iteration), station_ids=self.export_s,
            occupancy_pct=tuple(tuple(map(float, row)) for row in x[:, self._exp_s]),
            meter_ids=self.export_m,
            input_veh_h=tuple(tuple(map(float, row)) for row in u[:, self._exp_m]),
        )  # fmt: skip


class DistrictMPC:
    """The network's MPC split into districts (module docstring).

    Parameters
    ----------
    model : DynamicsModel
        The network's identified SINDYc model (network-local library).
    config : MPCConfig
        The network MPC's configuration (a preset's), applied to every district.
    split : DistrictSplit
        The districts; its stations and meters must be the model's, in order.
    settings : DistrictSettings, optional
    codec : Codec, optional
        The codec the boundary messages pass through (default: unsigned).

    Raises
    ------
    ConfigError
        A split of other stations or meters than the model's, or a model whose equations read
        beyond a district's boundary.
    """

    def __init__(
        self,
        model: DynamicsModel,
        config: MPCConfig,
        split: DistrictSplit,
        settings: DistrictSettings | None = None,
        codec: Codec | None = None,
    ) -> None:
        if (
            tuple(model.station_ids) != split.station_ids
            or tuple(model.meter_ids) != split.meter_ids
        ):
            raise ConfigError("the district split's stations and meters are not the model's")
        self.split = split
        self.settings = settings or DistrictSettings()
        self.codec = codec or Codec()
        self.config = config
        self.n, self.m = len(split.station_ids), len(split.meter_ids)
        self.coordinators = [
            DistrictCoordinator(d, split, model, config, cooperative=self.settings.cooperative)
            for d in split.districts
        ]
        read_s = {s for c in self.coordinators for s in c.model.boundary_stations}
        read_m = {m for c in self.coordinators for m in c.model.boundary_meters}
        self._readers: dict[str, int] = {}
        for c in self.coordinators:
            d = c.district
            c.set_exports(tuple(s for s in d.station_ids if s in read_s),
                          tuple(m for m in d.meter_ids if m in read_m))  # fmt: skip
            self._readers[d.id] = sum(
                1
                for o in self.coordinators
                if o is not c
                and (set(o.model.boundary_stations) & set(d.station_ids)
                     or set(o.model.boundary_meters) & set(d.meter_ids))
            )  # fmt: skip
        self._last: dict[str, BoundaryPrediction] = {}

    @property
    def feeds_served_flow(self) -> bool:
        """Whether the districts' models are fed the served flows (the ramp-aware MPC)."""
        return self.coordinators[0].planner.feeds_served_flow

    def _send(self, message: BoundaryPrediction) -> tuple[BoundaryPrediction, int]:
        """The message as its readers receive it (through the codec) and its size (bytes)."""
        payload = self.codec.encode(message)
        return self.codec.decode(payload, BoundaryPrediction), len(payload)

    # -------------------------------------------------------------------------- steps
    def observe(
        self, occupancy_pct: np.ndarray, applied_veh_h: np.ndarray, ramps: RampReadings | None
    ) -> None:
        """A burn-in measurement whose rates another law set: every district's estimators
        take it in (the boundary held at its measurement)."""
        occ = np.asarray(occupancy_pct, dtype=float)
        for c in self.coordinators:
            measured = c.measured_inputs(np.asarray(applied_veh_h, dtype=float), ramps)
            s, u = c.trajectories(occ, measured, {})
            c.observe(occ, applied_veh_h, ramps, c.model.register(s, u))
        self._last = {}

    def plan(
        self,
        occupancy_pct: np.ndarray,
        applied_veh_h: np.ndarray,
        ramps: RampReadings | None = None,
        *,
        k: int = 0,
        t_s: float = 0.0,
    ) -> DistrictStep:
        """One step of the scheme from the network's measurement (network order).

        Parameters
        ----------
        occupancy_pct : ndarray, shape (n,)
        applied_veh_h : ndarray, shape (m,)
        ramps : RampReadings, optional
            Required with the ramp-aware MPC.
        k, t_s : int, float
            The step and its simulation time (s), for the messages.
        """
        started = time.perf_counter()
        settings = self.settings
        occ = np.asarray(occupancy_pct, dtype=float)
        applied = np.asarray(applied_veh_h, dtype=float)
        rates = np.full(self.m, np.nan)
        planned = np.zeros(self.m, dtype=bool)
        try:
            if occ.shape != (self.n,) or applied.shape != (self.m,):
                raise MeasurementError(
                    f"the district MPC needs {self.n} occupancies and {self.m} rates, got "
                    f"{occ.shape} and {applied.shape}"
                )
            # the latest prediction of every district this step: first the step before's, shifted
            messages = shifted_predictions(self._last, self.split.station_ids, occ, k)
            for c in self.coordinators:
                c.start(occ, applied, ramps, messages)
        except (MeasurementError, RateOutOfRangeError) as exc:
            self._last = {}
            return DistrictStep(rates, planned, {"status": "rejected_input", "message": str(exc)})
        results: dict[str, MPCResult] = {}
        times = {c.district.id: 0.0 for c in self.coordinators}
        latency = 0.0
        sent = deliveries = size = sqp_iterations = 0
        change_pct = change_veh_h = float("inf")
        iterations = 0
        converged = False
        for p in range(1, settings.iterations + 1):
            iterations = p
            seen = dict(messages)  # Jacobi reads the previous iteration's
            fresh: dict[str, BoundaryPrediction] = {}
            slowest = 0.0
            relaxation = settings.relaxation if p > 1 else 1.0
            for c in self.coordinators:
                did = c.district.id
                source = seen if settings.scheme == "jacobi" else {**messages, **fresh}
                t0 = time.perf_counter()
                result = c.iterate(source, relaxation)
                spent = time.perf_counter() - t0
                times[did] += spent
                slowest = max(slowest, spent)
                latency += spent if settings.scheme == "gauss-seidel" else 0.0
                if result is None:
                    results.pop(did, None)
                    continue
                sqp_iterations += result.iterations
                results[did] = result
                if c.export_s or c.export_m:
                    received, nbytes = self._send(c.message(k, t_s, p, result))
                    fresh[did] = received
                    sent += 1
                    size += nbytes
                    deliveries += self._readers[did]
            if settings.scheme == "jacobi":
                latency += slowest
            change_pct, change_veh_h = prediction_change(messages, fresh)
            messages.update(fresh)
            if change_pct <= settings.tolerance_pct and change_veh_h <= settings.tolerance_veh_h:
                converged = True
                break
        statuses: dict[str, object] = {}
        width = self.n + (self.m if self.config.ramp_queues else 0)
        x_pred = np.full((self.config.horizon + 1, width), np.nan)
        for c in self.coordinators:
            did = c.district.id
            final = results.get(did)
            statuses[did] = {
                "status": "failed" if final is None else final.status.value,
                "solve_time_s": times[did],
            }
            if final is None:
                continue
            rates[c.own_m] = np.asarray(final.rates, dtype=float)
            planned[c.own_m] = True
            xp = np.asarray(final.x_pred, dtype=float)
            x_pred[:, c.own_s] = xp[:, : c.model.n_own]
            if self.config.ramp_queues:
                x_pred[:, self.n + c.own_m] = xp[:, c.queue_slice]
        self._last = {did: msg for did, msg in messages.items() if did in results}
        worst = "optimal"
        for entry in statuses.values():
            status = entry["status"]  # type: ignore[index]
            if status != "optimal":
                worst = status if worst == "optimal" or status == "failed" else worst
        solver: dict[str, object] = {
            "status": worst,
            "solve_time_s": float(sum(times.values())),
            "latency_s": float(latency),
            "wall_s": time.perf_counter() - started,
            "iterations": int(sqp_iterations),
            "district_iterations": int(iterations),
            "converged": bool(converged),
            "messages": int(sent),
            "deliveries": int(deliveries),
            "message_bytes": int(size),
            "boundary_change_pct": _finite(change_pct),
            "boundary_change_veh_h": _finite(change_veh_h),
            "districts": statuses,
            "x_pred": np.where(np.isfinite(x_pred), x_pred, 0.0).tolist(),
        }
        return DistrictStep(rates, planned, solver)


def shifted_predictions(
    previous: Mapping[str, BoundaryPrediction],
    station_ids: Sequence[str],
    occupancy_pct: np.ndarray,
    k: int,
) -> dict[str, BoundaryPrediction]:
    """The districts' last predictions of the step before as first guesses for step ``k``
    (iteration 0): one stage on, the last stage held, stage 0 the measurement (network order
    ``station_ids``)."""
    index = {sid: i for i, sid in enumerate(station_ids)}
    out = {}
    for did, message in previous.items():
        n_h = message.horizon
        occ = [tuple(float(occupancy_pct[index[s]]) for s in message.station_ids)]
        occ += [message.occupancy_pct[min(stage + 1, n_h)] for stage in range(1, n_h + 1)]
        inputs = [message.input_veh_h[min(stage + 1, n_h - 1)] for stage in range(n_h)]
        out[did] = BoundaryPrediction(
            k=k, t_s=message.t_s, sender=message.sender, district=message.district, iteration=0,
            station_ids=message.station_ids, occupancy_pct=tuple(occ),
            meter_ids=message.meter_ids, input_veh_h=tuple(inputs),
        )  # fmt: skip
    return out


def prediction_change(
    old: Mapping[str, BoundaryPrediction], new: Mapping[str, BoundaryPrediction]
) -> tuple[float, float]:
    """Largest move of a boundary prediction between ``old`` and ``new`` (%, veh/h); inf
    for a district whose prediction is new (or of another shape)."""
    pct = veh = 0.0
    for did, msg in new.items():
        before = old.get(did)
        if (
            before is None
            or before.station_ids != msg.station_ids
            or (before.meter_ids != msg.meter_ids)
        ):
            return float("inf"), float("inf")
        if msg.station_ids:
            moved = np.abs(np.subtract(msg.occupancy_pct, before.occupancy_pct))
            pct = max(pct, float(moved.max()))
        if msg.meter_ids:
            moved = np.abs(np.subtract(msg.input_veh_h, before.input_veh_h))
            veh = max(veh, float(moved.max()))
    return pct, veh


def _finite(value: float) -> float | None:
    return value if np.isfinite(value) else None
