"""When each meter switched on, against when its station passed the target (``activation``).

Reads the ``runs/*.json`` of ``rampnet compare`` results folders on a scenario whose meters run
only when needed (``[control] activation``) and writes, per run and meter:

* the first step k at which the meter ran (its ``dark`` flag false), or none;
* the zone's reading that switched it on (the largest over its own station and its
  ``activation_stations``, of the interval before, %) and the station that gave it;
* its own station's reading then, and the first step whose interval its own station read at or
  above the target occupancy (the meter is *in time* when it runs in that interval, i.e. it
  switched on at or before it);
* the share of the window it was dark (%)::

    python benchmarks/activation_table.py results/roads/morning_zones --out activation.md

The scenario is the one the folder's ``runs.json`` names (its file where it still exists, else
the bundled spec).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from rampnet.common.errors import ConfigError, RampnetError
from rampnet.results.tables import markdown_table

__all__ = ["activation_frame", "activation_table"]


def activation_frame(
    runs: Sequence[dict],
    meters: Sequence[str],
    stations: Sequence[str],
    zones: Sequence[Sequence[int]],
    target_pct: float,
) -> pd.DataFrame:
    """One row per (controller, seed, meter): when it switched on and when its station passed.

    Parameters
    ----------
    runs : sequence of dict
        Run records (``runs/*.json``): ``controller``, ``seed`` and ``measurements`` with ``k``,
        ``dark`` (shape (m,)) and ``occupancy_pct`` (shape (n,), %).
    meters, stations : sequence of str
        The scenario's meter ids (m) and station ids (n), in order.
    zones : sequence of sequence of int, shape (m,)
        Each meter's stations (indices), its own first (``Scenario.activation_zones``).
    target_pct : float
        The target occupancy (%).

    Returns
    -------
    DataFrame
        controller, seed, meter, ``on_k`` (first step it ran, or NaN), ``reading_pct`` and
        ``by_station`` (what switched it), ``own_pct`` (its station then), ``target_k`` (first
        step whose interval its own station read ≥ target, or NaN), ``in_time`` (on_k ≤
        target_k; NaN where either is missing) and ``dark_share_pct``.
    """
    if len(zones) != len(meters):
        raise ConfigError(f"{len(zones)} zones for {len(meters)} meters")
    rows = []
    for run in runs:
        window = sorted((m for m in run["measurements"] if m["k"] >= 0), key=lambda m: m["k"])
        if not window:
            raise ConfigError(f"run {run.get('controller')!r} seed {run.get('seed')}: no steps")
        by_k = {m["k"]: m for m in run["measurements"]}
        dark = np.array([m["dark"] for m in window], dtype=bool)
        occupancy = np.array([m["occupancy_pct"] for m in window], dtype=float)
        ks = [m["k"] for m in window]
        for j, (meter, zone) in enumerate(zip(meters, zones, strict=True)):
            running = np.flatnonzero(~dark[:, j])
            on_k = ks[running[0]] if running.size else None
            reading = by_station = own = None
            if on_k is not None and on_k - 1 in by_k:
                before = by_k[on_k - 1]["occupancy_pct"]
                best = max(zone, key=lambda i: before[i])
                reading, by_station, own = before[best], stations[best], before[zone[0]]
            passed = np.flatnonzero(occupancy[:, zone[0]] >= target_pct)
            target_k = ks[passed[0]] if passed.size else None
            in_time = None if on_k is None or target_k is None else on_k <= target_k
            rows.append({
                "controller": run["controller"], "seed": int(run["seed"]), "meter": meter,
                "on_k": on_k, "reading_pct": reading, "by_station": by_station, "own_pct": own,
                "target_k": target_k, "in_time": in_time,
                "dark_share_pct": 100.0 * float(dark[:, j].mean()),
            })  # fmt: skip
    return pd.DataFrame(rows)


def activation_table(frame: pd.DataFrame) -> str:
    """The frame as markdown, one row per (controller, seed, meter)."""

    def cell(value: object, fmt: str = "{}") -> str:
        return (
            "—"
            if value is None or (isinstance(value, float) and np.isnan(value))
            else fmt.format(value)
        )

    rows = [
        (r.controller, r.seed, r.meter, cell(r.on_k, "{:.0f}"), cell(r.reading_pct, "{:.1f}"),
         cell(r.by_station), cell(r.own_pct, "{:.1f}"), cell(r.target_k, "{:.0f}"),
         cell(None if r.in_time is None else ("yes" if r.in_time else "**late**")),
         f"{r.dark_share_pct:.1f}")
        for r in frame.itertuples(index=False)
    ]  # fmt: skip
    header = ["controller", "seed", "meter", "runs from step", "reading that switched it (%)",
              "from station", "its own station then (%)", "own station ≥ target at step",
              "in time", "dark share (%)"]  # fmt: skip
    return markdown_table(rows, header)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", type=Path, nargs="+", help="rampnet compare results folders")
    parser.add_argument("--out", type=Path, help="markdown file to write (and .csv beside it)")
    args = parser.parse_args(argv)
    from rampnet.networks import load_scenario

    try:
        runs: list[dict] = []
        spec = None
        for folder in args.folders:
            files = sorted((folder / "runs").glob("*.json"))
            if not files:
                raise ConfigError(f"{folder}: no run files (runs/*.json)")
            runs += [json.loads(path.read_text()) for path in files]
            if spec is None:
                record = json.loads((folder / "runs.json").read_text())
                recorded = Path(record["scenario_file"])
                spec = str(recorded) if recorded.is_file() else record["scenario"]
        scenario = load_scenario(spec)
        frame = activation_frame(runs, [m.id for m in scenario.meters], scenario.station_ids,
                                 scenario.activation_zones,
                                 scenario.control.target_occupancy_pct)  # fmt: skip
    except (RampnetError, OSError, KeyError) as exc:
        parser.error(str(exc))  # exit code 2
    frame = frame.sort_values(["controller", "seed"], kind="stable").reset_index(drop=True)
    text = activation_table(frame)
    print(text, end="")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        frame.to_csv(args.out.with_suffix(".csv"), index=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
