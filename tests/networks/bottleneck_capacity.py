"""The capacity drop of the ``bottleneck`` scenario, from what the world measured under no control.

Run as a script on the folder of a ``rampnet compare --scenario bottleneck --controllers none``
run (it reads ``timeseries.parquet``)::

    python tests/networks/bottleneck_capacity.py results/bottleneck_drop --out drop.md

It prints (and writes to ``--out``) one row per seed and the mean over seeds. Per run, on the
world's 120 s intervals:

- breakdown: the first of three consecutive intervals in which the station upstream of the lane
  drop (``S4``, the last ramp's) reads more than 15 % occupancy: the drop's queue has reached it
  and stays;
- before: the mean flow at the bottleneck station ``SB`` (just downstream of the drop) over the
  three intervals before the breakdown;
- after: the mean flow at ``SB`` from two intervals after the breakdown (the queue has settled)
  until the end of the queue: the first interval starting after the peak in which ``S4`` reads
  15 % or less.

A run whose upstream station never congests, or congests within its first three intervals,
has no figure (``None``). Run with a short burn-in (``--burn-in 120``) so that the intervals
before the breakdown are recorded.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

#: Station upstream of the drop, and the bottleneck station downstream of it.
UPSTREAM_STATION, BOTTLENECK_STATION = "S4", "SB"
#: Occupancy (%) above which the upstream station counts as congested.
CONGESTED_PCT = 15.0
#: Consecutive congested intervals that make a breakdown; intervals averaged before it; intervals
#: skipped after it.
RUN, BEFORE, SETTLE = 3, 3, 2


@dataclass(frozen=True)
class CapacityDrop:
    """Flow through the bottleneck before and after its breakdown in one run.

    Attributes
    ----------
    breakdown_s : float
        End time (s) of the first congested interval at the upstream station.
    before_veh_h, after_veh_h : float
        Mean bottleneck flow (veh/h) before the breakdown and while its queue discharged.
    after_intervals : int
        Intervals averaged for ``after_veh_h``.
    """

    breakdown_s: float
    before_veh_h: float
    after_veh_h: float
    after_intervals: int

    @property
    def drop_pct(self) -> float:
        """Capacity drop (%): 100 (1 - after / before)."""
        return 100.0 * (1.0 - self.after_veh_h / self.before_veh_h)


def capacity_drop(
    t_end_s: Sequence[float],
    upstream_occupancy_pct: Sequence[float],
    bottleneck_flow_veh_h: Sequence[float],
    peak_end_s: float,
) -> CapacityDrop | None:
    """The capacity drop of one run (see the module docstring for the definitions).

    Parameters
    ----------
    t_end_s : sequence of float, shape (K,)
        End time (s) of each interval, increasing.
    upstream_occupancy_pct : sequence of float, shape (K,)
        Occupancy (%) at the station upstream of the drop.
    bottleneck_flow_veh_h : sequence of float, shape (K,)
        Flow (veh/h) at the bottleneck station.
    peak_end_s : float
        End of the peak demand (s).

    Returns
    -------
    CapacityDrop or None
        None if the upstream station never congests or congests before ``BEFORE`` intervals.
    """
    t = np.asarray(t_end_s, dtype=float)
    occ = np.asarray(upstream_occupancy_pct, dtype=float)
    flow = np.asarray(bottleneck_flow_veh_h, dtype=float)
    if not (t.shape == occ.shape == flow.shape) or t.ndim != 1:
        raise ValueError(f"shapes differ: t {t.shape}, occupancy {occ.shape}, flow {flow.shape}")
    congested = occ > CONGESTED_PCT
    start = next(
        (k for k in range(len(t) - RUN + 1) if congested[k : k + RUN].all()),
        None,
    )
    if start is None or start < BEFORE:
        return None
    interval = t[1] - t[0]
    end = next(
        (
            k
            for k in range(start + SETTLE, len(t))
            if t[k] - interval >= peak_end_s and not congested[k]
        ),
        len(t),
    )
    after = flow[start + SETTLE : end]
    if len(after) == 0:
        return None
    return CapacityDrop(
        breakdown_s=float(t[start]),
        before_veh_h=float(flow[start - BEFORE : start].mean()),
        after_veh_h=float(after.mean()),
        after_intervals=len(after),
    )


def drops_from_timeseries(
    timeseries: pd.DataFrame, peak_end_s: float
) -> dict[tuple[str, int], CapacityDrop | None]:
    """:func:`capacity_drop` of every (controller, seed) run in a ``timeseries.parquet`` table."""
    stations = timeseries[timeseries["element"] == "station"]
    out: dict[tuple[str, int], CapacityDrop | None] = {}
    for (controller, seed), run in stations.groupby(["controller", "seed"], sort=True):
        up = run[run["id"] == UPSTREAM_STATION].sort_values("t_end_s")
        down = run[run["id"] == BOTTLENECK_STATION].sort_values("t_end_s")
        out[(str(controller), int(seed))] = capacity_drop(
            up["t_end_s"].to_numpy(),
            up["occupancy_pct"].to_numpy(),
            down["flow_veh_h"].to_numpy(),
            peak_end_s,
        )
    return out


def table(drops: dict[tuple[str, int], CapacityDrop | None]) -> str:
    """Markdown table: one row per run, then the mean over runs with a figure."""
    lines = [
        "| controller | seed | breakdown (s) | before (veh/h) | after (veh/h) | drop (%) |",
        "|---|---|---|---|---|---|",
    ]
    for (controller, seed), d in drops.items():
        if d is None:
            lines.append(f"| {controller} | {seed} | none | | | |")
            continue
        lines.append(
            f"| {controller} | {seed} | {d.breakdown_s:.0f} | {d.before_veh_h:.0f} "
            f"| {d.after_veh_h:.0f} | {d.drop_pct:.1f} |"
        )
    found = [d for d in drops.values() if d is not None]
    if found:
        before = np.array([d.before_veh_h for d in found])
        after = np.array([d.after_veh_h for d in found])
        pct = np.array([d.drop_pct for d in found])
        spread = f" ± {pct.std(ddof=1):.1f}" if len(found) > 1 else ""
        lines.append(
            f"| mean of {len(found)} | | | {before.mean():.0f} | {after.mean():.0f} "
            f"| {100.0 * (1.0 - after.mean() / before.mean()):.1f} (per run {pct.mean():.1f}"
            f"{spread}) |"
        )
    return "\n".join(lines) + "\n"


def main() -> int:
    from rampnet.networks.bottleneck import BottleneckLayout

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folder", type=Path, help="rampnet compare results folder")
    parser.add_argument("--out", type=Path, help="markdown file to write")
    args = parser.parse_args()
    timeseries = pd.read_parquet(args.folder / "timeseries.parquet")
    text = table(drops_from_timeseries(timeseries, BottleneckLayout().peak_s[1]))
    print(text, end="")
    if args.out is not None:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
