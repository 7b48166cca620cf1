"""Diagnosis of an MPC against ALINEA along their closed loops, from a ``rampnet compare`` folder.

For every seed the folder holds both controllers on, it writes into ``--out``:

* ``rates_<mpc>_seed<k>.png``: per meter and step, the rate each controller applied, with the
  station occupancy its meter's local law reads and the ramp queue (on the ramp plus waiting to be
  inserted) beside the meter's storage;
* ``prediction_<mpc>_seed<k>.png``: per station, the occupancy that followed against the model's
  1-step and N-step predictions along the MPC's own run (and the plan's own);
* ``diagnosis.md``, ``diagnosis_prediction.csv`` and ``diagnosis_meters.csv``: per station and
  model version, the closed-loop 1-step and N-step RMSE of the model and of persistence
  (:func:`rampnet.results.diagnosis.diagnose_folder`, the figures ``rampnet report`` shows), and
  per meter the mean rate of each controller, the share of steps at r_min, and the mean queue
  and final backlog::

    python benchmarks/diagnose_mpc.py results/diag --mpc sindyc-mpc --reference alinea \
        --out results/diag/diagnosis
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from rampnet.common.errors import RampnetError
from rampnet.results.diagnosis import diagnose_folder

__all__ = ["meter_figures"]


def meter_figures(meters: pd.DataFrame, r_min: float) -> pd.DataFrame:
    """Per (controller, meter): mean rate, share of steps at r_min, mean queue incl. backlog and
    the final backlog, averaged over seeds."""
    window = meters[meters["k"] >= 0].copy()
    window["total_queue_veh"] = window["queue_veh"] + window["backlog_veh"]
    window["at_r_min"] = window["rate_veh_h"] <= r_min + 1.0
    last = window["k"] == window.groupby(["controller", "seed"])["k"].transform("max")
    final = window[last].groupby(["controller", "id"])["backlog_veh"].mean()
    out = window.groupby(["controller", "id"]).agg(
        mean_rate_veh_h=("rate_veh_h", "mean"),
        share_at_r_min=("at_r_min", "mean"),
        mean_queue_veh=("total_queue_veh", "mean"),
    )
    out["final_backlog_veh"] = final
    return out.reset_index()


def _plot_rates(series: pd.DataFrame, seed: int, names: list[str], meter_station: dict[str, str],
                storage: dict[str, float], path: Path) -> None:  # fmt: skip
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    meters = list(meter_station)
    fig, axes = plt.subplots(len(meters), 3, figsize=(15, 2.6 * len(meters)), squeeze=False)
    run = series[series["seed"] == seed]
    for row, mid in enumerate(meters):
        for name in names:
            r = run[run["controller"] == name]
            m = r[(r["element"] == "meter") & (r["id"] == mid)].sort_values("k")
            s = r[(r["element"] == "station") & (r["id"] == meter_station[mid])].sort_values("k")
            axes[row, 0].step(m["k"], m["rate_veh_h"], where="post", label=name)
            axes[row, 1].plot(s["k"], s["occupancy_pct"], label=name)
            axes[row, 2].plot(m["k"], m["queue_veh"] + m["backlog_veh"], label=name)
        axes[row, 0].set_ylabel(f"{mid}\nrate (veh/h)")
        axes[row, 0].ticklabel_format(useOffset=False)
        axes[row, 1].set_ylabel(f"{meter_station[mid]}\noccupancy (%)")
        axes[row, 2].axhline(storage.get(mid, np.nan), color="k", ls=":", label="storage")
        axes[row, 2].set_ylabel("queue + backlog (veh)")
    for ax in axes[-1]:
        ax.set_xlabel("control step k")
    axes[0, 0].legend(fontsize="small")
    axes[0, 2].legend(fontsize="small")
    fig.suptitle(f"seed {seed}: rates, the occupancy each meter's law reads, ramp queues")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _plot_predictions(predictions: pd.DataFrame, seed: int, horizon: int, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ids = list(dict.fromkeys(predictions["station"]))
    cols = 4
    rows = int(np.ceil(len(ids) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 2.8 * rows), squeeze=False)
    run = predictions[predictions["seed"] == seed]
    for ax, sid in zip(axes.ravel(), ids, strict=False):
        s = run[run["station"] == sid].sort_values("k")
        ax.plot(s["k"], s["actual_pct"], "k-", label="measured")
        ax.plot(s["k"], s["model_1step_pct"], "C0.--", label="model, 1 step")
        ax.plot(s["k"], s["model_Nstep_pct"], "C3x:", label=f"model, {horizon} steps")
        ax.plot(s["k"], s["plan_1step_pct"], "C2+", ls="none", label="plan, 1 step")
        ax.set_title(sid, fontsize="small")
    for ax in axes.ravel()[len(ids) :]:
        ax.axis("off")
    axes[0, 0].legend(fontsize="x-small")
    fig.suptitle(f"seed {seed}: the model's predictions along the MPC's own run")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folder", type=Path, help="rampnet compare results folder")
    parser.add_argument("--mpc", required=True, help="label of the MPC controller")
    parser.add_argument("--reference", default="alinea", help="label of the local law")
    parser.add_argument("--out", type=Path, required=True, help="folder for the figures and tables")
    args = parser.parse_args()
    from rampnet.networks import load_scenario

    series = pd.read_parquet(args.folder / "timeseries.parquet")
    runs = json.loads((args.folder / "runs.json").read_text())
    scenario = load_scenario(runs["scenario_file"])
    args.out.mkdir(parents=True, exist_ok=True)
    names = [args.reference, args.mpc]
    missing = [n for n in names if n not in set(series["controller"])]
    if missing:
        parser.error(f"controller(s) {missing} are not in {args.folder}")
    seeds = sorted(
        set(series.loc[series["controller"] == args.mpc, "seed"])
        & set(series.loc[series["controller"] == args.reference, "seed"])
    )
    meter_station = {m.id: m.station for m in scenario.meters}
    storage = {m.id: float(m.queue_limit_veh or np.nan) for m in scenario.meters}
    try:
        diagnosis = diagnose_folder(
            args.folder, controllers=[args.mpc], ts=series[series["seed"].isin(seeds)], runs=runs
        )
    except RampnetError as exc:
        parser.error(str(exc))
    horizon = diagnosis.horizons[args.mpc]
    stem = args.mpc.replace(":", "_").replace("/", "_")
    for seed in seeds:
        _plot_rates(
            series, seed, names, meter_station, storage, args.out / f"rates_{stem}_seed{seed}.png"
        )
        _plot_predictions(diagnosis.predictions, seed, horizon,
                          args.out / f"prediction_{stem}_seed{seed}.png")  # fmt: skip
    errors = diagnosis.errors
    meters = meter_figures(
        series[(series["element"] == "meter") & series["controller"].isin(names)
               & series["seed"].isin(seeds)],
        scenario.control.r_min_veh_h,
    )  # fmt: skip
    errors.to_csv(args.out / "diagnosis_prediction.csv", index=False)
    meters.to_csv(args.out / "diagnosis_meters.csv", index=False)
    text = [
        f"# {args.mpc} against {args.reference}, seeds {seeds}",
        "",
        f"Closed-loop prediction error of the model along the MPC's runs, RMSE (%), N = {horizon}:",
        "",
        errors.to_markdown(index=False, floatfmt=".2f"),
        "",
        *(f"Note: {note}." for note in diagnosis.notes),
        "",
        "Per meter (mean over seeds):",
        "",
        meters.to_markdown(index=False, floatfmt=".2f"),
        "",
    ]
    (args.out / "diagnosis.md").write_text("\n".join(text))
    print("\n".join(text))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
