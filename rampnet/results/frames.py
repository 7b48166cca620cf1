"""Turn episode results into the result files' tables (pandas DataFrames).

Column names here are the file format of ``rampnet compare``; the metric definitions themselves
live in :mod:`rampnet.sim.metrics`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from rampnet.control.episode import EpisodeResult

__all__ = [
    "LATER_COLUMNS",
    "METER_COLUMNS",
    "RENAMED_COLUMNS",
    "STATION_COLUMNS",
    "SUMMARY_COLUMNS",
    "meters_frame",
    "stations_frame",
    "summary_frame",
    "timeseries_frame",
    "upgrade_columns",
]

#: Network and per-meter columns of the ramps' waits and queues, added after the first result
#: files were written (:data:`LATER_COLUMNS`).
_SUMMARY_WAITS = [
    "max_ramp_queue_incl_backlog_veh",
    "ramp_time_per_served_s",
    "ramp_wait_mean_s",
    "ramp_wait_p95_s",
    "ramp_wait_max_s",
    "ramp_wait_over_limit_pct",
]
_METER_WAITS = [
    "ramp_time_per_served_s",
    "wait_mean_s",
    "wait_p95_s",
    "wait_max_s",
    "wait_limit_s",
    "wait_over_limit_pct",
    "oldest_wait_end_s",
]
SUMMARY_COLUMNS = [
    "controller",
    "seed",
    "tts_veh_h",
    "throughput_veh",
    "mean_occ_dev_pct",
    "mean_flow_veh_h",
    "mean_green_share_pct",
    "max_ramp_queue_veh",
    *_SUMMARY_WAITS,
    "teleports",
    "backlog_end_veh",
]
STATION_COLUMNS = ["controller", "seed", "station", "occ_dev_pct", "flow_veh_h"]
METER_COLUMNS = [
    "controller",
    "seed",
    "meter",
    "green_share_pct",
    "mean_rate_veh_h",
    "max_queue_veh",
    "max_queue_incl_backlog_veh",
    "backlog_end_veh",
    *_METER_WAITS,
]


#: Columns result files written before a metric existed lack (read as blank, NaN).
LATER_COLUMNS = tuple(
    dict.fromkeys(
        ["teleports", "backlog_end_veh", "max_queue_incl_backlog_veh", *_SUMMARY_WAITS,
         *_METER_WAITS]
    )
)  # fmt: skip
#: Old column names of result files and what they are called now.
RENAMED_COLUMNS = {"mean_ramp_delay_s": "ramp_time_per_served_s"}


def upgrade_columns(frame: pd.DataFrame, columns: Sequence[str]) -> pd.DataFrame:
    """A result file's frame in today's columns: renamed columns under their new names, and
    :data:`LATER_COLUMNS` it lacks added blank (NaN); other missing columns stay missing."""
    frame = frame.rename(columns={o: n for o, n in RENAMED_COLUMNS.items() if o in frame})
    for column in columns:
        if column not in frame.columns and column in LATER_COLUMNS:
            frame[column] = float("nan")
    return frame


def summary_frame(results: Sequence[EpisodeResult]) -> pd.DataFrame:
    """One row per (controller, seed): the network-level metrics."""
    rows = [{"controller": r.controller, "seed": r.seed, **r.metrics.summary()} for r in results]
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS)


def stations_frame(results: Sequence[EpisodeResult]) -> pd.DataFrame:
    """One row per (controller, seed, station)."""
    rows = []
    for r in results:
        m = r.metrics
        for i, sid in enumerate(m.station_ids):
            rows.append(
                {
                    "controller": r.controller,
                    "seed": r.seed,
                    "station": sid,
                    "occ_dev_pct": float(m.occ_dev_pct[i]),
                    "flow_veh_h": float(m.flow_veh_h[i]),
                }
            )
    return pd.DataFrame(rows, columns=STATION_COLUMNS)


def meters_frame(results: Sequence[EpisodeResult]) -> pd.DataFrame:
    """One row per (controller, seed, meter)."""
    rows = []
    for r in results:
        m = r.metrics
        for i, mid in enumerate(m.meter_ids):
            rows.append(
                {
                    "controller": r.controller,
                    "seed": r.seed,
                    "meter": mid,
                    "green_share_pct": float(m.green_share_pct[i]),
                    "mean_rate_veh_h": float(m.mean_rate_veh_h[i]),
                    "max_queue_veh": float(m.max_queue_veh[i]),
                    "max_queue_incl_backlog_veh": float(m.max_queue_incl_backlog_veh[i]),
                    "backlog_end_veh": float(m.backlog_end_veh[i]),
                    "ramp_time_per_served_s": float(m.ramp_time_per_served_s[i]),
                    "wait_mean_s": float(m.wait_mean_s[i]),
                    "wait_p95_s": float(m.wait_p95_s[i]),
                    "wait_max_s": float(m.wait_max_s[i]),
                    "wait_limit_s": float(m.wait_limit_s[i]),
                    "wait_over_limit_pct": float(m.wait_over_limit_pct[i]),
                    "oldest_wait_end_s": float(m.oldest_wait_end_s[i]),
                }
            )
    return pd.DataFrame(rows, columns=METER_COLUMNS)


def _solver_columns(result: EpisodeResult, j: int) -> dict[str, object]:
    """The solver record of ``result.measurements[j]`` (none for the first, dark one)."""
    if j < 1 or j > len(result.solver) or not result.solver[j - 1]:
        return {}
    info = result.solver[j - 1]
    return {
        "mpc_status": str(info.get("status", "")),
        "mpc_solve_ms": 1e3 * _number(info.get("solve_time_s")),
        "mpc_iterations": _number(info.get("iterations")),
        "model_version": _number(info.get("model_version")),
    }


def _predictions(result: EpisodeResult, k: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The MPC's 1-step and N-step predictions of ``measurements[k + 1]`` (%), NaN if none.

    ``solver[j]["x_pred"]`` is the plan that ran ``measurements[j + 1]``, made from
    ``measurements[j]``: its row l predicts ``measurements[j + l]``.
    """
    one = np.full(n, np.nan)
    far = np.full(n, np.nan)
    if k < 0 or not result.solver:
        return one, far
    first = result.solver[k] if k < len(result.solver) else {}
    if "x_pred" in first:
        pred = np.asarray(first["x_pred"], dtype=float)
        one = pred[1, :n]
        horizon = pred.shape[0] - 1
        j = k - horizon + 1
        if j >= 0 and "x_pred" in result.solver[j]:
            far = np.asarray(result.solver[j]["x_pred"], dtype=float)[horizon, :n]
    return one, far


def _number(value: object) -> float:
    """A solver-log number as float; NaN where the log has none."""
    return float(value) if isinstance(value, int | float) else float("nan")


def timeseries_frame(results: Sequence[EpisodeResult]) -> pd.DataFrame:
    """Long table, one row per (controller, seed, control step, element).

    ``element`` is ``station`` (occupancy, flow, speed, ``target_pct``: the target occupancy the
    controller tracked there, and for an MPC the model's 1-step and N-step predictions of the
    occupancy, ``mpc_pred1_pct`` / ``mpc_predN_pct``), ``meter`` (rate, queue, backlog,
    discharged vehicles, ``ramp_time_veh_s``: time spent on its queue edges or waiting to enter
    there (veh·s), green share and the rate's ``source``: ``dark`` during the burn-in,
    ``local`` for a local law or a fallback to ALINEA, ``mpc`` for an MPC plan, ``metaline``,
    ``hero-master``, ``hero-slave`` or ``hero`` (no role) for the network laws, ``policy``) or
    ``network`` (TTS, arrivals, vehicles running and waiting, and for MPC controllers the step's
    solve status and time).
    """
    rows = []
    for r in results:
        stations, meters = r.scenario.station_ids, r.scenario.meter_ids
        for j, m in enumerate(r.measurements):
            pred1, pred_n = _predictions(r, j - 1, len(stations))
            base = {
                "controller": r.controller,
                "seed": r.seed,
                "k": m.k,
                "t_start_s": m.t_start_s,
                "t_end_s": m.t_end_s,
            }
            for i, sid in enumerate(stations):
                rows.append(
                    {
                        **base,
                        "element": "station",
                        "id": sid,
                        "occupancy_pct": float(m.occupancy_pct[i]),
                        "flow_veh_h": float(m.flow_veh_h[i]),
                        "speed_m_s": float(m.speed_m_s[i]),
                        "mpc_pred1_pct": float(pred1[i]),
                        "mpc_predN_pct": float(pred_n[i]),
                        "target_pct": float(r.targets_pct[i]),
                    }
                )
            for i, mid in enumerate(meters):
                rows.append(
                    {
                        **base,
                        "element": "meter",
                        "id": mid,
                        "rate_veh_h": float(m.rate_veh_h[i]),
                        "queue_veh": float(m.queue_veh[i]),
                        "max_queue_veh": float(m.max_queue_veh[i]),
                        "backlog_veh": float(m.backlog_veh[i]),
                        "discharged_veh": float(m.discharged_veh[i]),
                        "ramp_time_veh_s": float(m.ramp_time_veh_s[i]),
                        "green_share_pct": float(m.green_share_pct[i]),
                        "queue_estimate_veh": float(m.queue_estimate_veh[i]),
                        "queue_between_loops_veh": float(m.queue_between_loops_veh[i]),
                        "source": "dark" if m.dark[i] else r.sources[j - 1][i],
                    }
                )
            rows.append(
                {
                    **base,
                    "element": "network",
                    "id": "",
                    "tts_veh_h": m.tts_veh_h,
                    "arrived_veh": float(m.arrived_veh),
                    "running_veh": float(m.running_veh),
                    "waiting_veh": float(m.waiting_veh),
                    "teleports": float(m.teleports),
                    **_solver_columns(r, j),
                }
            )
    return pd.DataFrame(rows)
