"""Sample a running distributed deployment: memory per process, the bridge's progress, file sizes.

Used by ``benchmarks/soak.py``. Processes are found as the descendants of the launcher's PID
with psutil; each is named by its role from its command line
(``python -m rampnet.cli <role> --config <folder>/config/<role>[-<id>].json``): ``launcher``,
``bridge``, ``coordinator``, ``agent:<meter id>``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import psutil

__all__ = ["BridgeProgress", "ProcessMemory", "folder_bytes", "process_tree_memory"]


@dataclass(frozen=True)
class ProcessMemory:
    """One process's memory at one instant.

    Attributes
    ----------
    pid : int
    role : str
        ``launcher``, ``bridge``, ``coordinator`` or ``agent:<meter id>``.
    rss_mib : float
        Resident set size now (psutil's ``rss``, the kernel's ``VmRSS``; MiB).
    hwm_mib : float
        Peak resident set size so far (``VmHWM``, MiB; ``rss_mib`` where there is none).
    """

    pid: int
    role: str
    rss_mib: float
    hwm_mib: float


def _role(proc: psutil.Process, root: int, cache: dict[int, str]) -> str | None:
    if proc.pid in cache:
        return cache[proc.pid]
    if proc.pid == root:
        cache[proc.pid] = "launcher"
        return "launcher"
    try:
        argv = proc.cmdline()
    except psutil.Error:
        return None
    role: str | None = None
    if "rampnet.cli" in argv:
        i = argv.index("rampnet.cli")
        name = argv[i + 1] if i + 1 < len(argv) else "?"
        role = name
        if name == "agent" and "--config" in argv:
            config = Path(argv[argv.index("--config") + 1])
            try:
                role = f"agent:{json.loads(config.read_text())['agent']['meter_id']}"
            except (OSError, KeyError, ValueError):
                role = f"agent:{config.stem}"
    if role is not None:
        cache[proc.pid] = role
    return role


def _hwm_mib(pid: int) -> float | None:
    """Peak resident set size so far (``VmHWM``, MiB), read from ``/proc/<pid>/status``.

    Kept by hand: psutil reports the resident set size now but not its peak on Linux.
    """
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    for line in text.splitlines():
        key, _, rest = line.partition(":")
        if key == "VmHWM":
            return float(rest.split()[0]) / 1024.0  # kB -> MiB
    return None


def _memory_mib(proc: psutil.Process) -> tuple[float, float] | None:
    """Resident set size now and its peak (MiB); None for a process gone or a zombie."""
    try:
        with proc.oneshot():
            if proc.status() == psutil.STATUS_ZOMBIE:
                return None
            rss = proc.memory_info().rss / 2**20  # bytes -> MiB
    except psutil.Error:
        return None
    hwm = _hwm_mib(proc.pid)
    return rss, rss if hwm is None else hwm


def process_tree_memory(root: int, cache: dict[int, str] | None = None) -> list[ProcessMemory]:
    """Memory of ``root`` and of its descendants that are rampnet processes.

    Parameters
    ----------
    root : int
        The launcher's PID.
    cache : dict, optional
        PID -> role, kept between calls (a role is read once per process).

    Returns
    -------
    list of ProcessMemory
        One per live process (the launcher first); helpers that are not rampnet roles (e.g. a
        shell) are walked through but not listed.
    """
    cache = {} if cache is None else cache
    try:
        top = psutil.Process(root)
        tree = [top, *top.children(recursive=True)]
    except psutil.Error:
        return []
    out: list[ProcessMemory] = []
    for proc in tree:
        role = _role(proc, root, cache)
        mem = _memory_mib(proc) if role is not None else None
        if role is not None and mem is not None:
            out.append(ProcessMemory(proc.pid, role, *mem))
    return out


def folder_bytes(folder: Path, pattern: str = "**/*") -> int:
    """Total size of the files under ``folder`` matching ``pattern`` (bytes; 0 if none)."""
    total = 0
    for path in folder.glob(pattern):
        try:
            if path.is_file():
                total += path.stat().st_size
        except OSError:
            continue  # removed while we looked (a rotated file)
    return total


@dataclass
class BridgeProgress:
    """Follows the bridge's ``steps.jsonl`` as it grows, reading only the new complete lines.

    Attributes
    ----------
    path : Path
        The bridge's ``steps.jsonl``.
    records : int
        Complete lines read so far (the first, the initial measurement, included).
    last : dict or None
        The last record's measurement (simulated time ``t_end_s`` (s), ``running_veh``,
        ``waiting_veh`` …).
    """

    path: Path
    records: int = 0
    last: dict[str, Any] | None = None
    _offset: int = field(default=0, repr=False)
    _partial: bytes = field(default=b"", repr=False)

    def poll(self) -> None:
        """Read what was appended since the last call."""
        try:
            with self.path.open("rb") as fh:
                fh.seek(self._offset)
                data = fh.read()
        except OSError:
            return
        self._offset += len(data)
        lines = (self._partial + data).split(b"\n")
        self._partial = lines.pop()
        for line in lines:
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except ValueError:
                continue  # counted as lost by the analysis, not here
            self.records += 1
            self.last = record.get("measurement")
