"""What the MPC benchmarks (``mpc_speed.py``, ``mpc_vs_ipopt.py``) record beside their figures.

Imported by those scripts as a sibling module (``python benchmarks/<script>.py`` puts this
folder on ``sys.path``).
"""

from __future__ import annotations

import csv
import os
import platform
from pathlib import Path

import numpy as np

__all__ = ["machine_info", "write_results"]


def machine_info() -> dict[str, str]:
    """The machine and solver versions: platform, CPU model and count, Python, numpy, OSQP,
    CasADi, and the 1-minute load average at the start (a shared machine's noise)."""
    import casadi
    import osqp

    cpu = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            models = (ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name"))
            cpu = next(models, cpu)
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return {
        "platform": platform.platform(),
        "cpu": cpu,
        "cpus": str(os.cpu_count()),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "osqp": osqp.__version__,
        "casadi": casadi.__version__,
        "load_1min_at_start": f"{load:.2f}",
    }


def write_results(out: Path, tables: dict[str, list[dict]], machine: dict[str, str]) -> None:
    """Write each table as ``out/<name>`` (CSV, columns from its first row) and ``machine.txt``."""
    out.mkdir(parents=True, exist_ok=True)
    for name, rows in tables.items():
        with open(out / name, "w", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    with open(out / "machine.txt", "w", encoding="utf-8") as fh:
        fh.writelines(f"{k}: {v}\n" for k, v in machine.items())
