"""What the several-hosts harness reports: each case's run read back, the matrix row, the
per-step rows, the markdown table and the figure."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pandas as pd
from fault_cases import Case
from tabulate import tabulate

from rampnet.common.wire.protocol import PLAN_SOURCES
from rampnet.sim.bridge import STEPS_FILE

__all__ = ["CaseRun", "load_case_run", "markdown", "plot", "step_rows", "summary_row"]


@dataclasses.dataclass
class CaseRun:
    """What one case left: its fault report, per-step records and the windowed figures."""

    case: Case
    report: dict[str, Any]
    steps: list[dict[str, Any]]
    events: list[dict[str, Any]]
    wall_s: float
    proxy: dict[str, Any] | None


def load_case_run(case: Case, out: Path) -> CaseRun:
    """A case's run read back from its folder (to tabulate and plot again without running)."""
    report = json.loads((out / "fault_report.json").read_text())
    lines = (out / "bridge" / STEPS_FILE).read_text().splitlines()
    steps = [r for r in (json.loads(line) for line in lines if line.strip())
             if r.get("k") is not None]  # fmt: skip
    proxy = json.loads((out / "proxy.json").read_text()) if (out / "proxy.json").is_file() else None
    wall = json.loads((out / "case.json").read_text())["wall_s"]
    return CaseRun(case, report, steps, report["events"], wall, proxy)


def _rejected(report: dict[str, Any]) -> str:
    total: dict[str, int] = {}
    for counts in report["rejected"].values():
        for reason, n in counts.items():
            total[reason] = total.get(reason, 0) + int(n)
    return ", ".join(f"{k} {v}" for k, v in sorted(total.items())) or "0"


def summary_row(run: CaseRun, meters: tuple[str, ...]) -> dict[str, Any]:
    """The matrix row of one case (the columns of ``examples/fault_matrix.py``, plus the faulted
    host's figures inside and after its fault window and the latencies)."""
    report, case = run.report, run.case
    sources = report["sources_per_meter"]
    latencies = [v for s in run.steps for v in s["latency_s"] if v is not None]
    row: dict[str, Any] = {
        "case": case.name,
        "fault": case.describe(),
        "completed": report["completed"],
        "steps_run": f"{report['steps_run']}/{report['steps_planned']}",
        "plan_steps": sum(sum(s.get(p, 0) for p in PLAN_SOURCES) for s in sources.values()),
        "local_fallback_steps": sum(report["local_fallback_steps"].values()),
        "misses_hold": sum(report["misses"].values()),
        "plans_discarded": report["rejected"]["agents"].get("stale", 0),
        "late_plans": report["late_plans"],
        "rejected": _rejected(report),
        "data_lost": report["data_lost"],
        "tts_veh_h": report["tts_veh_h"],
        "tts_fault_free_veh_h": report["tts_fault_free_veh_h"],
        "tts_change_pct": report.get("tts_change_pct"),
        "latency_p50_s": float(pd.Series(latencies).median()) if latencies else None,
        "latency_max_s": max(latencies) if latencies else None,
        "in_window_local": None,
        "in_window_hold": None,
        "after_window_plan": None,
        "wall_s": round(run.wall_s, 1),
    }
    if case.kind in ("cut", "limit", "router"):
        end = case.end if case.kind != "router" else case.start + 3
        cols = (range(len(meters)) if case.host in ("coord", "router")
                else [int(case.host.removeprefix("agent")) - 1])  # fmt: skip
        # the steps whose measurement went out after the fault began, up to the first after it
        # ended; "after": from 3 steps later (a closed session takes seconds to come back)
        inside = [s["sources"][i] for s in run.steps if case.start < s["k"] <= end for i in cols]
        after = [s["sources"][i] for s in run.steps if s["k"] >= end + 3 for i in cols]
        row["in_window_local"] = inside.count("local")
        row["in_window_hold"] = inside.count("hold")
        row["after_window_plan"] = f"{sum(x in PLAN_SOURCES for x in after)}/{len(after)}"
    return row


def step_rows(run: CaseRun, meters: tuple[str, ...]) -> list[dict[str, Any]]:
    """Per step and meter of one case: source and latency."""
    return [
        {"case": run.case.name, "k": s["k"], "meter": m, "source": s["sources"][i],
         "latency_s": s["latency_s"][i]}
        for s in run.steps for i, m in enumerate(meters)
    ]  # fmt: skip


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return "" if pd.isna(value) else f"{value:.2f}"
    return "" if value is None else str(value)


def markdown(table: pd.DataFrame) -> str:
    """``table`` as a markdown table: floats with 2 decimals, missing values empty."""
    cells = [[_cell(v) for v in row] for row in table.itertuples(index=False)]
    return tabulate(cells, list(table.columns), tablefmt="github", disable_numparse=True) + "\n"


def plot(runs: list[CaseRun], meters: tuple[str, ...], path: Path) -> None:
    """Per case, per step and meter the source (plan, local, hold), the fault window shaded,
    and the largest latency of the step."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    colors = {"plan": "#2b8cbe", "local": "#fdae61", "hold": "#d7191c"}
    fig, axes = plt.subplots(len(runs), 1, figsize=(9, 1.1 + 0.9 * len(runs)), sharex=True,
                             squeeze=False)  # fmt: skip
    cmap = ListedColormap(list(colors.values()))
    for ax, run in zip(axes[:, 0], runs, strict=True):
        ks = [s["k"] for s in run.steps]
        grid = [[0 if s["sources"][i] in PLAN_SOURCES else 1 if s["sources"][i] == "local" else 2
                 for s in run.steps] for i in range(len(meters))]  # fmt: skip
        if ks:
            ax.imshow(grid, aspect="auto", cmap=cmap, vmin=0, vmax=2, interpolation="nearest",
                      extent=(ks[0] - 0.5, ks[-1] + 0.5, len(meters) - 0.5, -0.5))  # fmt: skip
        case = run.case
        if case.kind in ("cut", "limit"):
            ax.axvspan(case.start + 0.5, case.end + 0.5, fill=False, hatch="//", ec="k", lw=0.8)
        elif case.kind == "router":
            ax.axvline(case.start + 0.5, color="k", lw=1.5)
        ax.set_yticks(range(len(meters)), [f"m{i + 1}" for i in range(len(meters))], fontsize=7)
        ax.set_title(case.name, fontsize=8, loc="left")
        lat = ax.twinx()
        worst = [max((v for v in s["latency_s"] if v is not None), default=float("nan"))
                 for s in run.steps]  # fmt: skip
        lat.plot(ks, worst, color="k", lw=0.8, marker=".", ms=3)
        lat.set_ylabel("max lat. (s)", fontsize=6)
        lat.tick_params(labelsize=6)
    axes[-1, 0].set_xlabel("control step k")
    fig.legend(handles=[Patch(color=c, label=n) for n, c in colors.items()]
               + [Patch(fill=False, hatch="//", label="fault window")],
               loc="upper right", ncol=4, fontsize=7)  # fmt: skip
    fig.suptitle("Sources per step on namespace hosts under link faults", fontsize=9, x=0.3)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.savefig(path, dpi=130)
    plt.close(fig)
