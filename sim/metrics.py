"""The metric definitions: the single place every table, test and report takes them from.

All metrics are over the analysis window, i.e. the measurements with k >= 0.

Per station
    ``occ_dev_pct``: mean over control steps of |occupancy − ô| (%);
    ``flow_veh_h``: mean flow (veh/h).
Per meter
    ``green_share_pct``: share of time the ramp links showed green (%), = r·M_G/3600 for a rate r;
    ``mean_rate_veh_h``: mean applied rate (veh/h);
    ``max_queue_veh``: largest number of vehicles on the meter's queue edges at any SUMO step;
    ``max_queue_incl_backlog_veh``: the same with the vehicles waiting to be inserted there;
    ``ramp_time_per_served_s``: all time spent on the ramp's queue edges or waiting to be
    inserted there, divided by the vehicles the meter served (s). Not a wait per vehicle: in a
    window whose queue grows it counts the time of vehicles not yet served (it was
    ``mean_ramp_delay_s``, a name that said otherwise);
    ``wait_mean_s``, ``wait_p95_s``, ``wait_max_s``: each vehicle's wait from wanting to join the
    ramp's queue to passing the meter (:mod:`rampnet.sim.ramp_waits`), over the vehicles that
    passed the meter in the window (s); ``wait_over_limit_pct``: the share of them that waited
    longer than the meter's limit (%); ``oldest_wait_end_s``: how long the longest-standing
    vehicle still on the ramp at the end of the window had stood there (s), the vehicles the
    wait figures cannot count yet;
    ``backlog_end_veh``: vehicles waiting to be inserted on the meter's queue edges at the end
    of the window.
Network
    the wait figures over every metered ramp's vehicles (``ramp_wait_*``);
    ``tts_veh_h``: total time spent, vehicles in the network plus those waiting to be inserted,
    integrated over the window (veh·h); ``throughput_veh``: vehicles that finished their trips;
    ``teleports``: vehicles SUMO teleported (jam resolution) during the window;
    ``backlog_end_veh``: vehicles waiting to be inserted anywhere at the end of the window.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rampnet.common.errors import ConfigError
from rampnet.sim.measurement import IntervalMeasurement

__all__ = ["RunMetrics", "flow_gain_veh_h", "run_metrics"]


@dataclass(frozen=True)
class RunMetrics:
    """Metrics of one run over its analysis window.

    Attributes
    ----------
    station_ids : tuple of str, shape (n,)
    meter_ids : tuple of str, shape (m,)
    occ_dev_pct, flow_veh_h : ndarray, shape (n,)
    green_share_pct, mean_rate_veh_h, max_queue_veh, ramp_time_per_served_s : ndarray, shape (m,)
    max_queue_incl_backlog_veh, wait_mean_s, wait_p95_s, wait_max_s : ndarray, shape (m,)
        NaN where nothing was measured (no vehicle passed; records from before waits were
        measured).
    wait_over_limit_pct, oldest_wait_end_s : ndarray, shape (m,)
    waits_s : tuple of ndarray, shape (m,) of (v_i,)
        Every vehicle's wait (s) per meter.
    backlog_end_veh : ndarray, shape (m,)
        Vehicles waiting for insertion on each meter's queue edges at the end of the window.
    tts_veh_h : float
    throughput_veh : int
    teleports : int
    network_backlog_end_veh : int
        Vehicles waiting for insertion in the whole network at the end of the window.
    steps : int
        Control steps in the window.
    """

    station_ids: tuple[str, ...]
    meter_ids: tuple[str, ...]
    occ_dev_pct: np.ndarray
    flow_veh_h: np.ndarray
    green_share_pct: np.ndarray
    mean_rate_veh_h: np.ndarray
    max_queue_veh: np.ndarray
    ramp_time_per_served_s: np.ndarray
    backlog_end_veh: np.ndarray
    tts_veh_h: float
    throughput_veh: int
    teleports: int
    network_backlog_end_veh: int
    steps: int
    ramp_time_veh_s: float
    served_veh: float
    max_queue_incl_backlog_veh: np.ndarray
    waits_s: tuple[np.ndarray, ...]
    wait_limit_s: np.ndarray
    oldest_wait_end_s: np.ndarray

    @property
    def wait_mean_s(self) -> np.ndarray:
        return np.array([_stat(w, np.mean) for w in self.waits_s])

    @property
    def wait_p95_s(self) -> np.ndarray:
        return np.array([_stat(w, lambda v: np.percentile(v, 95)) for w in self.waits_s])

    @property
    def wait_max_s(self) -> np.ndarray:
        return np.array([_stat(w, np.max) for w in self.waits_s])

    @property
    def wait_over_limit_pct(self) -> np.ndarray:
        return np.array(
            [_stat(np.asarray(w) > lim, _percent)
             for w, lim in zip(self.waits_s, self.wait_limit_s, strict=True)]
        )  # fmt: skip

    def summary(self) -> dict[str, float]:
        """Network-level figures: the columns of ``summary.csv``."""
        every = np.concatenate([np.asarray(w, dtype=float) for w in self.waits_s])
        over = np.concatenate(
            [np.asarray(w) > lim for w, lim in zip(self.waits_s, self.wait_limit_s, strict=True)]
        )
        return {
            "tts_veh_h": self.tts_veh_h,
            "throughput_veh": float(self.throughput_veh),
            "mean_occ_dev_pct": float(np.mean(self.occ_dev_pct)),
            "mean_flow_veh_h": float(np.mean(self.flow_veh_h)),
            "mean_green_share_pct": float(np.mean(self.green_share_pct)),
            "max_ramp_queue_veh": float(np.max(self.max_queue_veh)),
            "max_ramp_queue_incl_backlog_veh": _nanmax(self.max_queue_incl_backlog_veh),
            "ramp_time_per_served_s": (
                self.ramp_time_veh_s / self.served_veh if self.served_veh > 0 else float("nan")
            ),
            "ramp_wait_mean_s": _stat(every, np.mean),
            "ramp_wait_p95_s": _stat(every, lambda v: np.percentile(v, 95)),
            "ramp_wait_max_s": _stat(every, np.max),
            "ramp_wait_over_limit_pct": _stat(over, _percent),
            "teleports": float(self.teleports),
            "backlog_end_veh": float(self.network_backlog_end_veh),
        }


def run_metrics(
    measurements: Sequence[IntervalMeasurement],
    station_ids: Sequence[str],
    meter_ids: Sequence[str],
    target_pct: float | np.ndarray,
    wait_limit_s: float | Sequence[float] = np.inf,
) -> RunMetrics:
    """Compute a run's metrics from its interval measurements.

    Parameters
    ----------
    measurements : sequence of IntervalMeasurement
        Any mix of burn-in (k < 0) and analysis (k >= 0) intervals; only k >= 0 count.
    station_ids, meter_ids : sequence of str
        Names in scenario order (shape (n,) and (m,)).
    target_pct : float or ndarray of shape (n,)
        Desired occupancy ô per station (%).
    wait_limit_s : float or sequence of float, shape (m,)
        Each meter's wait limit (s; :attr:`rampnet.common.scenario.Scenario.wait_limits_s`);
        default none (no vehicle over it).

    Returns
    -------
    RunMetrics

    Raises
    ------
    ConfigError
        If no measurement lies in the analysis window.
    """
    window = [m for m in measurements if m.k >= 0]
    if not window:
        raise ConfigError("no measurement in the analysis window (k >= 0) to compute metrics on")
    occ = np.stack([m.occupancy_pct for m in window])
    served = np.stack([m.discharged_veh for m in window]).sum(axis=0)
    ramp_time = np.stack([m.ramp_time_veh_s for m in window]).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        delay = np.where(served > 0, ramp_time / np.maximum(served, 1), np.nan)
    return RunMetrics(
        station_ids=tuple(station_ids),
        meter_ids=tuple(meter_ids),
        occ_dev_pct=np.mean(np.abs(occ - np.asarray(target_pct, dtype=float)), axis=0),
        flow_veh_h=np.stack([m.flow_veh_h for m in window]).mean(axis=0),
        green_share_pct=np.stack([m.green_share_pct for m in window]).mean(axis=0),
        mean_rate_veh_h=np.stack([m.rate_veh_h for m in window]).mean(axis=0),
        max_queue_veh=np.stack([m.max_queue_veh for m in window]).max(axis=0),
        ramp_time_per_served_s=delay,
        backlog_end_veh=window[-1].backlog_veh.astype(float),
        tts_veh_h=float(sum(m.tts_veh_h for m in window)),
        throughput_veh=int(sum(m.arrived_veh for m in window)),
        teleports=int(sum(m.teleports for m in window)),
        network_backlog_end_veh=int(window[-1].waiting_veh),
        steps=len(window),
        ramp_time_veh_s=float(ramp_time.sum()),
        served_veh=float(served.sum()),
        max_queue_incl_backlog_veh=np.stack([m.max_queue_incl_backlog_veh for m in window]).max(
            axis=0
        ),
        waits_s=tuple(
            np.concatenate([np.asarray(m.ramp_waits_s[i], dtype=float) for m in window])
            for i in range(len(meter_ids))
        ),
        wait_limit_s=np.broadcast_to(np.asarray(wait_limit_s, dtype=float), (len(meter_ids),)),
        oldest_wait_end_s=np.asarray(window[-1].oldest_wait_s, dtype=float),
    )


def _stat(values: np.ndarray, fn: Callable[[np.ndarray], Any]) -> float:
    """``fn`` of the values, NaN for none (a wait nobody had is not 0 s)."""
    return float(fn(values)) if len(values) else float("nan")


def _percent(flags: np.ndarray) -> float:
    """The share of True among ``flags`` (%)."""
    return 100.0 * float(np.mean(flags))


def _nanmax(values: np.ndarray) -> float:
    return float(np.max(values)) if not np.all(np.isnan(values)) else float("nan")


def flow_gain_veh_h(flow_veh_h: np.ndarray, baseline_flow_veh_h: np.ndarray) -> np.ndarray:
    """Flow gain per station over a baseline run such as no control (veh/h), shape (n,)."""
    return np.asarray(flow_veh_h, dtype=float) - np.asarray(baseline_flow_veh_h, dtype=float)
