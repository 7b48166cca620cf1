"""The figures of a soak run, from its files: memory, latency and file sizes per simulated hour,
and the accounting of every step's applied rate.

Used by ``benchmarks/soak.py``; works on the launcher's results folder and the sampler's
``soak_samples.csv`` after the run, so it can be rerun on a finished soak. A "period" is a
stretch of simulated time (``period_s``, an hour by default) counted from the start of the
simulation, burn-in included: period 1 is [0, period_s).

Targets (issue 18): no process grows by more than 10 % after its first period (its largest
resident memory in a later period against its largest in period 1), the plan latency's p99 flat
within 2x across the periods with steps (largest hourly p99 over the smallest), and zero steps
without an applied rate.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rampnet.common.scenario import Scenario
from rampnet.launch.fault_report import bridge_steps, coordinator_data_loss
from rampnet.sim.bridge import STEPS_FILE

__all__ = [
    "GROWTH_LIMIT_PCT",
    "P99_FLAT_RATIO",
    "account_steps",
    "latency_per_period",
    "memory_per_period",
    "rss_against_vehicles",
    "sizes_per_period",
    "targets",
]

#: Largest growth of a process's resident memory after its first period (%).
GROWTH_LIMIT_PCT = 10.0
#: Largest ratio of the hourly p99 plan latencies (largest over smallest).
P99_FLAT_RATIO = 2.0


def _period(t_s: pd.Series | np.ndarray, period_s: float) -> np.ndarray:
    return (np.asarray(t_s, dtype=float) // period_s).astype(int) + 1


def memory_per_period(samples: pd.DataFrame, period_s: float) -> pd.DataFrame:
    """Peak resident memory per process and period, and each process's growth after period 1.

    Only the samples taken while the bridge ran count for the periods and the growth; what the
    launcher holds afterwards, while it assembles the results files from the processes'
    records, is reported as ``results_peak_mib``.

    Parameters
    ----------
    samples : DataFrame
        The sampler's rows: ``wall_s`` (s), ``role``, ``pid``, ``sim_t_s`` (s), ``rss_mib``
        (MiB).
    period_s : float
        Length of a period of simulated time (s).

    Returns
    -------
    DataFrame
        Index: role; columns ``period_1`` … ``period_P`` (largest RSS seen in the period, MiB),
        ``first_mib`` (period 1's), ``later_max_mib`` (largest after period 1), ``growth_pct``
        (``100 (later_max / first - 1)``; NaN with one period), ``results_peak_mib`` (after the
        bridge ended), ``pids`` (processes seen under the role: more than one means it was
        restarted).
    """
    bridge_seen = samples.loc[samples["role"] == "bridge", "wall_s"]
    until = bridge_seen.max() if len(bridge_seen) else samples["wall_s"].max()
    running = samples[samples["wall_s"] <= until]
    frame = running.assign(period=_period(running["sim_t_s"], period_s))
    peak = frame.pivot_table(index="role", columns="period", values="rss_mib", aggfunc="max")
    peak.columns = [f"period_{int(c)}" for c in peak.columns]
    first = peak["period_1"] if "period_1" in peak else pd.Series(np.nan, index=peak.index)
    later = peak.drop(columns=["period_1"], errors="ignore").max(axis=1)
    out = peak.copy()
    out["first_mib"] = first
    out["later_max_mib"] = later
    out["growth_pct"] = 100.0 * (later / first - 1.0)
    out["results_peak_mib"] = samples[samples["wall_s"] > until].groupby("role")["rss_mib"].max()
    out["pids"] = samples.groupby("role")["pid"].nunique()
    return out


def rss_against_vehicles(
    samples: pd.DataFrame, period_s: float, role: str = "bridge"
) -> dict[str, float]:
    """Least-squares line of a process's RSS against the vehicles SUMO holds, and what is left.

    The bridge carries SUMO in-process (libsumo): every vehicle on the network or waiting to
    enter is an object in its memory, so its RSS follows the traffic, not only the framework.
    What the line does not explain is the growth to look at for a leak.

    Parameters
    ----------
    samples : DataFrame
        With ``role``, ``sim_t_s`` (s), ``rss_mib`` (MiB) and ``vehicles`` (running + waiting
        to enter, veh).
    period_s : float
    role : str

    Returns
    -------
    dict
        ``intercept_mib``, ``kib_per_vehicle``, ``r`` (Pearson), ``n`` (samples used) and
        ``residual_growth_pct``: the largest residual (RSS − line) after period 1 minus the
        largest in period 1, as a share of period 1's largest RSS (%); NaNs where there are
        fewer than 3 samples with a vehicle count.
    """
    rows = samples[(samples["role"] == role) & samples["vehicles"].notna()]
    if len(rows) < 3 or rows["vehicles"].nunique() < 2:
        return {"intercept_mib": math.nan, "kib_per_vehicle": math.nan, "r": math.nan,
                "n": float(len(rows)), "residual_growth_pct": math.nan}  # fmt: skip
    x, y = rows["vehicles"].to_numpy(float), rows["rss_mib"].to_numpy(float)
    slope, intercept = np.polyfit(x, y, 1)
    residual = y - (intercept + slope * x)
    first = _period(rows["sim_t_s"], period_s) == 1
    growth = math.nan
    if first.any() and (~first).any():
        growth = 100.0 * (residual[~first].max() - residual[first].max()) / y[first].max()
    return {"intercept_mib": float(intercept), "kib_per_vehicle": float(slope * 1024.0),
            "r": float(np.corrcoef(x, y)[0, 1]), "n": float(len(rows)),
            "residual_growth_pct": float(growth)}  # fmt: skip


def latency_per_period(run: Path, scenario: Scenario, period_s: float) -> pd.DataFrame:
    """Plan latency, solve time and sources per period.

    Parameters
    ----------
    run : Path
        The launcher's results folder (``bridge/steps.jsonl``, ``coordinator/solve_log.csv``).
    scenario : Scenario
    period_s : float

    Returns
    -------
    DataFrame
        Index: period (by the simulated time the step's rates were applied from); columns
        ``steps``, ``latency_p50_s`` / ``latency_p99_s`` / ``latency_max_s`` (measurement sent
        to applied rate back at the bridge, over every meter-step), ``solve_p50_ms`` /
        ``solve_p99_ms`` (the coordinator's solve time, over its plans), ``plan_share`` (share of
        meter-steps on the coordinator's plan), ``local`` and ``hold`` (meter-steps).
    """
    records, _ = bridge_steps(run / "bridge" / STEPS_FILE)
    rows = []
    for record in records:
        t = float(record["measurement"]["t_start_s"])
        for source, latency in zip(record["sources"], record["latency_s"], strict=False):
            rows.append({"period": int(t // period_s) + 1, "k": record["k"], "source": source,
                         "latency_s": latency})  # fmt: skip
    steps = pd.DataFrame(rows, columns=["period", "k", "source", "latency_s"])
    grouped = steps.groupby("period")
    table = pd.DataFrame({
        "steps": grouped["k"].nunique(),
        "latency_p50_s": grouped["latency_s"].quantile(0.5),
        "latency_p99_s": grouped["latency_s"].quantile(0.99),
        "latency_max_s": grouped["latency_s"].max(),
        "plan_share": grouped["source"].apply(lambda s: float(np.mean(~s.isin(["local", "hold"])))),
        "local": grouped["source"].apply(lambda s: int((s == "local").sum())),
        "hold": grouped["source"].apply(lambda s: int((s == "hold").sum())),
    })  # fmt: skip
    log = run / "coordinator" / "solve_log.csv"
    if log.is_file():
        solves = pd.read_csv(log)
        solves["period"] = _period(solves["t_s"], period_s)
        by = solves.groupby("period")["solve_time_s"]
        table["solve_p50_ms"] = 1000.0 * by.quantile(0.5)
        table["solve_p99_ms"] = 1000.0 * by.quantile(0.99)
    table.index.name = "period"
    return table


def sizes_per_period(samples: pd.DataFrame, period_s: float, columns: list[str]) -> pd.DataFrame:
    """Size of each watched file group at the end of each period (MiB).

    Parameters
    ----------
    samples : DataFrame
        One row per sample instant and process; ``sim_t_s`` and the byte columns ``columns``.
    period_s : float
    columns : list of str
        Byte-count columns (e.g. ``bytes_steps``).
    """
    frame = samples.drop_duplicates("wall_s")
    frame = frame.assign(period=_period(frame["sim_t_s"], period_s))
    last = frame.groupby("period")[columns].max() / 2**20
    last.columns = [c.replace("bytes_", "") + "_mib" for c in columns]
    return last


def account_steps(run: Path, scenario: Scenario) -> dict[str, Any]:
    """Check that every step is on disk with an applied rate for every meter.

    For step ``j`` the bridge's record holds each meter's source and the next measurement the
    rates that were applied during step ``j + 1``; this checks every step once, every rate
    finite and within [r_min, r_max], a held rate equal to the one before, and the results
    files (``timeseries.parquet``) giving the same rate and source per step and meter.

    Returns
    -------
    dict
        ``steps_planned``, ``steps_recorded``, ``missing_steps`` / ``duplicate_steps`` (lists of
        k), ``torn_lines``, ``steps_without_rate`` (meter-steps with no finite in-range rate),
        ``holds_changed`` (held meter-steps whose rate moved), ``results_mismatch`` (meter-steps
        where the results files differ from the bridge's record), ``coordinator`` (its data
        loss, :func:`rampnet.launch.fault_report.coordinator_data_loss`) and ``agents_steps`` (steps
        each agent answered).
    """
    control = scenario.control
    records, torn = bridge_steps(run / "bridge" / STEPS_FILE)
    ks = [r["measurement"]["k"] for r in records]
    planned = control.steps
    missing = sorted(set(range(planned)) - set(ks))
    duplicates = sorted({k for k in ks if ks.count(k) > 1})
    without, holds_changed = 0, 0
    applied: dict[tuple[int, str], tuple[float, str]] = {}
    previous: list[float] | None = None
    for record in records:
        rates = record["measurement"]["rate_veh_h"]
        sources = record["sources"]
        for i, meter in enumerate(scenario.meter_ids):
            rate = rates[i] if i < len(rates) else None
            source = sources[i] if i < len(sources) else None
            ok = rate is not None and math.isfinite(rate) and source is not None
            ok = ok and control.r_min_veh_h - 1e-6 <= rate <= control.r_max_veh_h + 1e-6
            without += not ok
            if source == "hold" and previous is not None and rate != previous[i]:
                holds_changed += 1
            applied[(int(record["measurement"]["k"]), meter)] = (rate, source)
        previous = rates
    mismatch = 0
    series = run / "timeseries.parquet"
    seen: set[tuple[int, str]] = set()
    if series.is_file():
        frame = pd.read_parquet(series)
        meters = frame[(frame["element"] == "meter") & (frame["k"] >= 0)]
        for row in meters.itertuples():
            seen.add((int(row.k), str(row.id)))
            rate, source = applied.get((int(row.k), str(row.id)), (None, None))
            if (
                rate is None
                or not math.isclose(row.rate_veh_h, rate, abs_tol=1e-6)
                or (row.source != source)
            ):
                mismatch += 1
    mismatch += len(set(applied) - seen)  # recorded by the bridge, absent from the results
    agents = {p.stem: json.loads(p.read_text()) for p in sorted((run / "agents").glob("*.json"))}
    return {
        "steps_planned": planned,
        "steps_recorded": len(records),
        "missing_steps": missing,
        "duplicate_steps": duplicates,
        "torn_lines": torn,
        "steps_without_rate": without,
        "holds_changed": holds_changed,
        "results_mismatch": mismatch,
        "coordinator": coordinator_data_loss(run / "coordinator"),
        "agents_steps": {a["meter"]: a["steps"] for a in agents.values()},
    }


def targets(memory: pd.DataFrame, latency: pd.DataFrame, accounting: dict[str, Any]) -> dict:
    """The issue's three targets, each with the figure it rests on and whether it is met.

    Memory growth is judged for every process; the p99 flatness over the periods with at least
    one step; "nothing lost" on the accounting (no step missing, duplicated or without a rate,
    no torn line, no held rate that moved, results equal to the records, no coordinator state
    lost).
    """
    growth = memory["growth_pct"].dropna()
    worst = growth.idxmax() if len(growth) else None
    p99 = latency.loc[latency["steps"] > 0, "latency_p99_s"]
    ratio = float(p99.max() / p99.min()) if len(p99) and p99.min() > 0 else math.nan
    lost = (len(accounting["missing_steps"]) + len(accounting["duplicate_steps"])
            + accounting["torn_lines"] + accounting["steps_without_rate"]
            + accounting["holds_changed"] + accounting["results_mismatch"]
            + int(accounting["coordinator"].get("lost", 0))
            + len(accounting["coordinator"].get("unreadable_segments", [])))  # fmt: skip
    over = sorted(growth[growth > GROWTH_LIMIT_PCT].index)
    return {
        "memory": {"limit_pct": GROWTH_LIMIT_PCT, "worst_role": worst,
                   "worst_growth_pct": float(growth.max()) if len(growth) else math.nan,
                   "over_limit": over, "met": bool(len(growth)) and not over},
        "latency_p99": {"limit_ratio": P99_FLAT_RATIO, "ratio": ratio,
                        "met": bool(ratio <= P99_FLAT_RATIO)},
        "nothing_lost": {"problems": lost, "steps_without_rate": accounting["steps_without_rate"],
                         "met": lost == 0},
    }  # fmt: skip
