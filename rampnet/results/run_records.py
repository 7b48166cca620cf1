"""One file per finished run: everything its tables are made from, so a batch can resume.

``rampnet compare`` writes ``OUT/runs/<short label>_seed<k>.json`` as soon as a run ends (the
label as written where it is a plain name, ``alinea``, ``hero``, ``sindyc-mpc@study+q``; with a
path in it, the law, the file's stem and a digest of the whole spec, see :func:`short_label`; the
full spec is the record's ``controller``): the run's
settings (scenario, control settings, dither), every interval measurement it kept, the laws'
notes, each step's rate sources and solver records, its wall time, and the number of warnings
SUMO wrote to the run's ``sumo/<run>/sumo.log`` (``sumo_warnings``, null without a log). Every
result table can be rebuilt from these files (:func:`read_run`) without simulating again, and
``--resume`` skips the runs whose file is there. A file is written to a temporary name first and
then renamed, so a run file that exists is complete.
"""

from __future__ import annotations

import dataclasses
import filecmp
import hashlib
import json
import os
import re
import tempfile
from pathlib import Path, PureWindowsPath
from typing import Any

import numpy as np

from rampnet.common.errors import ConfigError
from rampnet.common.scenario import Scenario
from rampnet.control.episode import EpisodeResult
from rampnet.sim.measurement import IntervalMeasurement

__all__ = [
    "RUN_FORMAT",
    "read_run",
    "recorded_sumo_warnings",
    "run_path",
    "run_stem",
    "short_label",
    "sumo_dir",
    "write_run",
]

#: Version of the run file layout.
RUN_FORMAT = 1


#: A label that is already a portable file name (no ``:``, ``/`` or spaces).
_PLAIN_LABEL = re.compile(r"[\w.+@-]+")
#: ``law:ARG[@preset][+q][+learn[:SETTINGS]]``, the order :meth:`ControllerSpec.parse` reads.
_SPEC = re.compile(
    r"(?P<law>[^:]+):(?P<arg>.*?)(?P<preset>@[\w-]+)?(?P<q>\+q)?(?P<learn>\+learn(?::.+)?)?"
)


def _stem(path: str) -> str:
    # PureWindowsPath splits at "/" and at "\\": a spec written on Windows names the same stem
    return re.sub(r"[^\w.-]", "_", PureWindowsPath(path).stem) or "_"


def short_label(label: str) -> str:
    """The name a controller's run files go by: portable (no ``:`` or ``/``) and short.

    A plain label stays as it is (``alinea``, ``sindyc-mpc@study+q``). One with an argument keeps
    what a reader tells runs apart by: ``fixed:600`` → ``fixed-600``; a path argument becomes its
    file's stem plus the first 6 hex digits of the SHA-1 of the whole label, so two model files
    of the same name in different folders get different names
    (``sindyc-mpc:results/learn/model.json@study+learn`` → ``sindyc-mpc-model@study+learn-1f3a9c``).
    """
    if _PLAIN_LABEL.fullmatch(label):
        return label
    spec = _SPEC.fullmatch(label)
    if spec is None:  # no argument, but characters a file name should not carry
        return re.sub(r"[^\w.+@-]", "_", label) + "-" + _digest(label)
    arg, learn = spec["arg"], spec["learn"] or ""
    has_path = bool(re.search(r"[/\\]|\.\w+$", arg)) or ":" in learn
    learn = "+learn-" + _stem(learn.partition(":")[2]) if ":" in learn else learn
    name = spec["law"] + "-" + (_stem(arg) if has_path else re.sub(r"[^\w.-]", "_", arg))
    name += f"{spec['preset'] or ''}{spec['q'] or ''}{learn}"
    return f"{name}-{_digest(label)}" if has_path else name


def _digest(label: str) -> str:
    return hashlib.sha1(label.encode("utf-8")).hexdigest()[:6]


def run_stem(label: str, seed: int) -> str:
    """The file name stem of a (controller, seed) run: ``<short label>_seed<k>``."""
    return f"{short_label(label)}_seed{seed}"


def _legacy_stem(label: str, seed: int) -> str:
    """The stem run files had before :func:`short_label` (``:`` kept, a path's ``/`` as ``_``):
    read, never written, so folders of earlier batches still resume and report."""
    flat = re.sub(r"[^\w.+:-]", "_", label)
    return f"{flat}_seed{seed}"


def sumo_dir(out: Path, label: str, seed: int) -> Path:
    """The folder for SUMO's outputs of (controller ``label``, ``seed``) under results folder
    ``out``: ``sumo/<run stem>/``."""
    return out / "sumo" / run_stem(label, seed)


def run_path(out: Path, label: str, seed: int) -> Path:
    """Where the run file of (controller ``label``, ``seed``) is under results folder ``out``:
    ``runs/<run stem>.json``, or the name an earlier rampnet gave it if only that exists."""
    path = out / "runs" / f"{run_stem(label, seed)}.json"
    if not path.is_file():
        legacy = out / "runs" / f"{_legacy_stem(label, seed)}.json"
        if legacy.is_file():
            return legacy
    return path


def _settings(scenario: Scenario, dither_veh_h: float) -> dict[str, Any]:
    return {
        "scenario": scenario.name,
        "scenario_file": str(scenario.path),
        "control": dataclasses.asdict(scenario.control),
        "dither_veh_h": float(dither_veh_h),
    }


def _same_files(recorded: str, scenario: Scenario) -> bool:
    """Whether the scenario file a run recorded, and every SUMO file it names, are byte for byte
    those of ``scenario``, at the same places relative to the scenario file.

    A bundled network's cache folder is keyed by the builders' source, so it moves when the source
    does even where every file it builds is the same.
    """
    if scenario.path is None:
        return False
    old, new = Path(recorded), Path(scenario.path)
    sumo = scenario.sumo
    named = [sumo.net, *sumo.routes, *sumo.additional, *([sumo.config] if sumo.config else [])]
    pairs = [(old, new)]
    for path in named:
        try:
            relative = Path(path).resolve().relative_to(new.parent.resolve())
        except ValueError:  # outside the scenario's folder: the same file for both
            continue
        pairs.append((old.parent / relative, new.parent / relative))
    return all(a.is_file() and filecmp.cmp(a, b, shallow=False) for a, b in pairs)


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serializable")


def write_run(
    result: EpisodeResult, out: Path, dither_veh_h: float, sumo_warnings: int | None = None
) -> Path:
    """Write ``result``'s run file under results folder ``out`` (atomically) and return its path.

    Parameters
    ----------
    result : EpisodeResult
    out : Path
        The results folder.
    dither_veh_h : float
        The run's dither (veh/h).
    sumo_warnings : int, optional
        Warnings in the run's SUMO log (:func:`rampnet.sim.sumo_log.count_warnings`); None
        (recorded as null) when it has none.
    """
    path = out / "runs" / f"{run_stem(result.controller, result.seed)}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    record = {
        "format": RUN_FORMAT,
        "controller": result.controller,
        "seed": result.seed,
        **_settings(result.scenario, dither_veh_h),
        "wall_s": result.wall_s,
        "measurements": [m.to_record() for m in result.measurements],
        "notes": [list(n) for n in result.notes],
        "sources": [list(s) for s in result.sources],
        "solver": result.solver,
        "sumo_warnings": sumo_warnings,
    }
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(record, fh, default=_plain)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def recorded_sumo_warnings(out: Path, label: str, seed: int) -> int | None:
    """The SUMO warnings the run file of (``label``, ``seed``) under ``out`` records; None when
    there is no run file, or it records none (written before rampnet counted them, or without
    a SUMO log)."""
    try:
        value = json.loads(run_path(out, label, seed).read_text(encoding="utf-8")).get(
            "sumo_warnings"
        )
    except (OSError, ValueError, AttributeError):
        return None
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def read_run(
    out: Path, scenario: Scenario, label: str, seed: int, dither_veh_h: float
) -> EpisodeResult | None:
    """The finished run (``label``, ``seed``) of results folder ``out``, or None if it has none.

    Raises
    ------
    ConfigError
        If the file is unreadable or was written for other settings (scenario, control
        settings or dither): resuming would mix two experiments.
    """
    path = run_path(out, label, seed)
    if not path.is_file():
        return None
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
        measurements = [IntervalMeasurement.from_record(m) for m in record["measurements"]]
        result = EpisodeResult(
            controller=record["controller"],
            seed=int(record["seed"]),
            scenario=scenario,
            measurements=measurements,
            notes=[(int(k), str(m), str(n)) for k, m, n in record["notes"]],
            sources=[tuple(s) for s in record["sources"]],
            solver=list(record["solver"]),
            wall_s=float(record["wall_s"]),
        )
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"run file {str(path)!r} is unreadable ({exc}); delete it") from exc
    if record.get("format") != RUN_FORMAT:
        raise ConfigError(f"run file {str(path)!r} has format {record.get('format')!r}, "
                          f"not {RUN_FORMAT}; delete it")  # fmt: skip
    expected = {"controller": label, "seed": seed, **_settings(scenario, dither_veh_h)}
    changed = sorted(k for k, v in expected.items() if record.get(k) != v)
    if changed == ["scenario_file"] and _same_files(record["scenario_file"], scenario):
        changed = []  # a bundled network rebuilt into another cache folder, file for file the same
    if changed:
        raise ConfigError(
            f"run file {str(path)!r} was written with other settings ({', '.join(changed)}); "
            f"resume it with the same scenario and options, or use another results folder"
        )
    return result
