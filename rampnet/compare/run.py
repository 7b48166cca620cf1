"""``rampnet compare``: every controller on every seed, written into a results folder."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from rampnet.common.errors import ConfigError, ModelError, SimulationError
from rampnet.common.scenario import Scenario
from rampnet.compare.executors import (
    Executor,
    ExecutorSpec,
    InProcessExecutor,
    Task,
    open_executor,
)
from rampnet.compare.model_lines import validation_line
from rampnet.control.episode import EpisodeResult, run_episode
from rampnet.control.preflight import ModelVerdict, preflight, seed_overlap
from rampnet.control.specs import DISTRICT_MPC, MPC_KINDS, ControllerSpec
from rampnet.coordinator.identification.dataset import INPUT_KINDS
from rampnet.results.folder import clear_batch, earlier_batch, save_run_trajectory, write_results
from rampnet.results.run_records import (
    read_run,
    recorded_sumo_warnings,
    run_path,
    sumo_dir,
    write_run,
)
from rampnet.results.versions import software_versions
from rampnet.sim.gui import GuiSettings, require_display
from rampnet.sim.sumo_log import SUMO_LOG, count_warnings

__all__ = [
    "CompareOutput",
    "RunsFailedError",
    "check_gui_batch",
    "failure_lines",
    "interrupted_line",
    "run_comparison",
]


def failure_lines(failures: Mapping[tuple[str, int], str]) -> list[str]:
    """One line per failed run: ``<controller> seed <k>: <error>`` (the error on one line)."""
    return [f"{c} seed {s}: {' '.join(e.split())}" for (c, s), e in failures.items()]


def interrupted_line(
    out: Path,
    controllers: Sequence[ControllerSpec],
    seeds: Sequence[int],
    train_seeds: Sequence[int] = (),
) -> str:
    """One line on a comparison stopped half-way (Ctrl-C): the runs whose files ``out`` holds,
    of how many, and that ``--resume`` continues.

    Parameters
    ----------
    out : Path
        The comparison's results folder.
    controllers : sequence of ControllerSpec
    seeds : sequence of int
        The evaluation seeds.
    train_seeds : sequence of int
        The training seeds, counted when an MPC controller has no model file yet.
    """
    done = sum(run_path(out, c.label, s).is_file() for c in controllers for s in seeds)
    parts = [f"{done} of {len(controllers) * len(seeds)} runs finished"]
    if any(c.is_mpc and c.model_path is None for c in controllers) and train_seeds:
        trained = sum(run_path(out / "training", "alinea", s).is_file() for s in train_seeds)
        parts.insert(0, f"{trained} of {len(train_seeds)} training runs and")
    return (f"interrupted: {' '.join(parts)}, their files kept in {out}; run the same command "
            f"with --resume to continue")  # fmt: skip


class RunsFailedError(SimulationError):
    """Runs of a batch failed so that it cannot go on; :attr:`failures` maps (controller, seed)
    to the error, and the message has one line per failed run."""

    def __init__(self, what: str, failures: Mapping[tuple[str, int], str], total: int) -> None:
        self.failures = dict(failures)
        lines = "".join(f"\n  {line}" for line in failure_lines(self.failures))
        super().__init__(f"{what}: {len(self.failures)} of {total} runs failed:{lines}")


@dataclass(frozen=True)
class CompareOutput:
    """A finished comparison: its folder, summary, runs, the runs that failed, and per SUMO log
    of its runs (training runs included; path relative to ``out``) the warnings in it (None:
    no log)."""

    out: Path
    summary: pd.DataFrame
    results: list[EpisodeResult]
    failures: dict[tuple[str, int], str]
    wall_s: float
    sumo_warnings: dict[str, int | None] = dataclasses.field(default_factory=dict)


def _run_one(
    scenario: Scenario,
    controller: ControllerSpec,
    seed: int,
    dither_veh_h: float,
    gui: GuiSettings | None,
    sumo_out: Path,
) -> EpisodeResult:
    return run_episode(
        scenario, controller, seed, dither_veh_h=dither_veh_h, output_dir=sumo_out, gui=gui
    )


def check_gui_batch(
    controllers: Sequence[ControllerSpec],
    seeds: Sequence[int],
    train_seeds: Sequence[int],
    executor: ExecutorSpec,
) -> None:
    """Refuse a batch that ``--gui`` cannot show: it shows exactly one run, in this process.

    Parameters
    ----------
    controllers : sequence of ControllerSpec
    seeds : sequence of int
        The evaluation seeds.
    train_seeds : sequence of int
        The seeds of the training runs an MPC without a model file would need.
    executor : ExecutorSpec
        Must be ``local`` (the run stays in this process, not on a pool or Ray).

    Raises
    ------
    ConfigError
        Naming the counts of controllers, seeds and training runs, or the executor.
    """
    untrained = [c.label for c in controllers if c.is_mpc and c.model_path is None]
    training = len(train_seeds) if untrained else 0
    if len(controllers) != 1 or len(seeds) != 1 or training:
        runs = len(controllers) * len(seeds)
        train = (f", and {training} training runs (alinea, for the model of "
                 f"{', '.join(untrained)}: give it a model file, {untrained[0]}:MODEL.json)"
                 if training else "")  # fmt: skip
        raise ConfigError(
            f"--gui shows exactly one run (one controller, one seed, no training runs); got "
            f"{len(controllers)} controller(s) ({', '.join(c.label for c in controllers)}) x "
            f"{len(seeds)} seed(s) ({', '.join(map(str, seeds))}) = {runs} run(s){train}"
        )
    if executor.kind != "local":
        raise ConfigError(
            f"--gui runs its one run in this process; it takes no --executor {executor.label}"
        )


def _run_batch(
    scenario: Scenario,
    tasks: Sequence[tuple[ControllerSpec, int]],
    out: Path,
    *,
    executor: Executor,
    dither_veh_h: float,
    progress: bool,
    desc: str,
    resume: bool = False,
    trajectory_input: str = "rate",
    gui: GuiSettings | None = None,
) -> tuple[list[EpisodeResult], dict[tuple[str, int], str]]:
    """Run (controller, seed) tasks on ``executor`` (one run per worker process at a time); save
    each run as it ends.

    Each run's SUMO outputs go to ``out/sumo/<label>_seed<k>/`` (:func:`sumo_dir`); its run file
    (:mod:`rampnet.results.run_records`, with the warnings of the run's ``sumo.log``) and
    trajectory (its u the ``trajectory_input``: ``"rate"`` or ``"served"``) are written as soon as
    it ends. With ``resume``, tasks whose run file exists
    are read from it instead of run, and their trajectory is written again from it (so every
    trajectory in ``out`` has the same input kind).
    """
    from tqdm import tqdm

    results: dict[tuple[str, int], EpisodeResult] = {}
    failures: dict[tuple[str, int], str] = {}
    if resume:
        for c, s in tasks:
            done = read_run(out, scenario, c.label, s, dither_veh_h)
            if done is not None:
                results[(c.label, s)] = done
                save_run_trajectory(done, out, dither_veh_h, input_kind=trajectory_input)
    todo = [(c, s) for c, s in tasks if (c.label, s) not in results]
    calls = [Task((scenario, c, s, dither_veh_h, gui), sumo_dir(out, c.label, s)) for c, s in todo]
    bar = tqdm(total=len(tasks), initial=len(tasks) - len(todo), desc=desc, unit="run",
               disable=not progress)  # fmt: skip
    try:
        for finished in executor.run(_run_one, calls):
            key = (todo[finished.index][0].label, todo[finished.index][1])
            try:
                if finished.error is not None:
                    raise finished.error
                results[key] = finished.value
                warnings = count_warnings(sumo_dir(out, *key) / SUMO_LOG)
                write_run(results[key], out, dither_veh_h, sumo_warnings=warnings)
                save_run_trajectory(results[key], out, dither_veh_h, input_kind=trajectory_input)
            except Exception as exc:  # noqa: BLE001 - one failed run must not lose the others
                failures[key] = f"{type(exc).__name__}: {exc}"
            bar.set_postfix_str(f"{key[0]} seed {key[1]}")
            bar.update()
    finally:
        bar.close()
    keys = [(c.label, s) for c, s in tasks]
    finished_runs = [results[k] for k in keys if k in results]
    return finished_runs, {k: failures[k] for k in keys if k in failures}


def _identify_missing_models(
    scenario: Scenario,
    controllers: Sequence[ControllerSpec],
    seeds: Sequence[int],
    out: Path,
    *,
    train_seeds: Sequence[int],
    train_dither_veh_h: float,
    train_input: str,
    executor: Executor,
    progress: bool,
    resume: bool,
    allow_rejected: bool,
    notify: Callable[[str], None] | None = None,
) -> tuple[list[ControllerSpec], dict[str, object], dict[str, ModelVerdict]]:
    """Give every MPC controller without a model file one identified from ALINEA runs.

    The training runs use ``train_seeds`` (disjoint from the evaluation seeds) with dither; their
    trajectories (u the ``train_input``: commanded rates or served flows) go to
    ``out/training`` and the models to ``out/models/<kind>.json`` (a model its validation
    rejected to ``out/models/<kind>.rejected.json``; a district MPC's is the local library's,
    ``sindyc-local.json``). Each fitted model's verdict goes to
    ``notify`` as one line (:func:`rampnet.compare.model_lines.validation_line`), a rejected one
    before the ModelError.

    Raises
    ------
    ModelError
        If validation rejected an identified model and ``allow_rejected`` is False.
    """
    missing = {_model_key(c) for c in controllers if c.is_mpc and c.model_path is None}
    if not missing:
        return list(controllers), {}, {}
    overlap = sorted(set(train_seeds) & set(seeds))
    if overlap:
        raise ConfigError(f"training seeds {overlap} are also evaluation seeds")
    from rampnet.coordinator.identification.identify import identify

    training = out / "training"
    alinea = ControllerSpec.parse("alinea")
    _, failures = _run_batch(
        scenario, [(alinea, s) for s in train_seeds], training,
        executor=executor, dither_veh_h=train_dither_veh_h, progress=progress,
        desc="training runs (alinea)", resume=resume, trajectory_input=train_input,
    )  # fmt: skip
    if failures:
        raise RunsFailedError("training runs (alinea)", failures, len(train_seeds))
    verdicts: dict[str, ModelVerdict] = {}
    info: dict[str, object] = {"train_seeds": list(train_seeds),
                               "train_dither_veh_h": train_dither_veh_h,
                               "train_input": train_input}  # fmt: skip
    for kind in sorted(missing):
        library = "local" if kind.endswith(_LOCAL) else "full"
        result = identify([training / "trajectories"], out / "models" / f"{kind}.json",
                          kind=kind.removesuffix(_LOCAL), scenario=scenario,
                          library=library)  # fmt: skip
        info[kind] = {"model": str(result.model_path), "accepted": result.validation.accepted,
                      "validation": result.validation.summary(),
                      "validation_file": str(result.report_path)}  # fmt: skip
        if notify is not None:
            notify(validation_line(result.report_path))
        reasons = tuple(result.validation.reasons)
        if not result.accepted and not allow_rejected:
            raise ModelError(
                f"the {kind} model identified from the training runs was rejected by its "
                f"validation ({'; '.join(reasons)}); it is in {str(result.model_path)!r}; pass "
                f"--allow-rejected to run it anyway"
            )
        verdicts[kind] = ModelVerdict(str(result.model_path), result.accepted, reasons,
                                      not result.accepted)  # fmt: skip
    specs = [
        dataclasses.replace(c, model_path=Path(verdicts[_model_key(c)].model))
        if c.is_mpc and c.model_path is None
        else c
        for c in controllers
    ]
    by_label = {c.label: verdicts[_model_key(c)] for c in controllers
                if c.is_mpc and c.model_path is None}  # fmt: skip
    return specs, info, by_label


#: The suffix of the model a district MPC without a model file gets: SINDYc of the local library.
_LOCAL = "-local"


def _model_key(controller: ControllerSpec) -> str:
    """Which identified model an MPC without a model file runs on: its kind's, or for the district
    MPC (whose districts read only their neighbourhoods) the local library's (``sindyc-local``)."""
    kind = MPC_KINDS[controller.law]
    return kind + _LOCAL if controller.law == DISTRICT_MPC else kind


def _sumo_warnings(out: Path, runs: Sequence[tuple[str, int]]) -> dict[str, int | None]:
    """Per run of results folder ``out``: its SUMO log (relative to ``out``) and the warnings
    its run file records."""
    return {
        (sumo_dir(out, label, seed) / SUMO_LOG).relative_to(out).as_posix():
            recorded_sumo_warnings(out, label, seed)
        for label, seed in runs
    }  # fmt: skip


def _remove_if_no_run(out: Path) -> None:
    """Remove the results folder ``out`` unless some run (training included) finished in it."""
    if not any(out.glob("runs/*.json")) and not any(out.glob("training/runs/*.json")):
        shutil.rmtree(out, ignore_errors=True)


def _handle_earlier_batch(out: Path, earlier: str, resume: bool) -> None:
    """Keep, refuse or clear an earlier batch in ``out`` (see :func:`run_comparison`)."""
    if earlier not in ("keep", "refuse", "clear"):
        raise ConfigError(f"earlier must be 'keep', 'refuse' or 'clear', got {earlier!r}")
    if resume or earlier == "keep":
        return
    found = earlier_batch(out)
    if found is None:
        return
    if earlier == "refuse":
        raise ConfigError(
            f"results folder {str(out)!r} holds an earlier batch ({found}); pass --resume to "
            f"continue it (same scenario and options), --force to clear its runs/, sumo/, "
            f"trajectories/ and training/ first, or choose another --out"
        )
    clear_batch(out)


def run_comparison(
    scenario: Scenario,
    controllers: Sequence[ControllerSpec],
    seeds: Sequence[int],
    out: Path,
    *,
    jobs: int | None = None,
    executor: ExecutorSpec | str = "local",
    dither_veh_h: float = 0.0,
    train_seeds: Sequence[int] = (101, 102, 103, 104, 105),
    train_dither_veh_h: float = 100.0,
    train_input: str = "rate",
    progress: bool = True,
    resume: bool = False,
    allow_rejected: bool = False,
    allow_seed_overlap: bool = False,
    earlier: str = "keep",
    notify: Callable[[str], None] | None = None,
    gui: GuiSettings | None = None,
) -> CompareOutput:
    """Run each controller on each seed and write the result files into ``out``.

    Runs go to worker processes (libsumo holds one simulation per process) of ``executor``: a local
    process pool of ``jobs`` workers, or Ray tasks (:mod:`rampnet.compare.executors`). Files
    written: ``summary.csv``, ``stations.csv``, ``meters.csv``, ``timeseries.parquet``,
    ``tables.md``, ``runs.json``, PNG plots; and as soon as each run ends, its run file
    ``runs/<controller>_seed<seed>.json`` (:mod:`rampnet.results.run_records`) and its (x, u)
    trajectory ``trajectories/<controller>_seed<seed>.npz`` (characters of the label other than
    letters, digits and ``. + : -`` become ``_``). Each run's SUMO outputs (the stations' E1 file,
    the scenario's detector files and output options) go to ``sumo/<controller>_seed<seed>/`` (``:``
    in the label written as ``_`` there), with SUMO's messages in its ``sumo.log``; the warnings
    in it are counted into the run file (``sumo_warnings``) and
    :attr:`CompareOutput.sumo_warnings`. MPC controllers without a model file get one identified
    first (``models/``) from ALINEA runs on ``train_seeds`` (under ``training/``).

    Parameters
    ----------
    scenario : Scenario
    controllers : sequence of ControllerSpec
    seeds : sequence of int
        SUMO seeds; every controller sees the same seeds.
    out : Path
        Results folder (created).
    jobs : int, optional
        Runs at once (>= 1). Local: worker processes (default 1). Ray: the CPUs of the local Ray
        started for the comparison (default: the machine's), or on a cluster at most this many
        tasks at once (default: as many as its CPUs allow).
    executor : ExecutorSpec or str
        ``local`` (a process pool), ``ray`` (Ray tasks on the cluster ``RAY_ADDRESS`` names,
        else on a local Ray started for the comparison and stopped after it) or
        ``ray://HOST:PORT`` (a Ray cluster through Ray Client). Ray needs the ``scale`` extra.
    dither_veh_h : float
        Excitation added to every law's rate (veh/h; :func:`~rampnet.control.episode.run_episode`).
    train_seeds : sequence of int
        Seeds of the ALINEA training runs for models to identify (disjoint from ``seeds``).
    train_dither_veh_h : float
        Dither of the training runs (veh/h).
    train_input : {"rate", "served"}
        What the models are identified on: the training runs' commanded rates (default) or
        the flows their meters served (veh/h, ``discharged_veh * 3600 / T``). The ``rampnet``
        preset feeds its model served flows (rates capped by the ramp queue), so ``"served"``
        matches it; the ``study`` preset feeds the rates themselves. Recorded in ``runs.json``
        (``identification.train_input``), the training trajectories and the model's
        ``fit_info["input_kind"]``.
    progress : bool
        Show a progress bar over the runs.
    resume : bool
        Read the runs whose run file is in ``out`` already instead of running them again (the
        file must come from the same scenario, control settings and dither).
    allow_rejected : bool
        Run an MPC on a model its validation rejected (recorded in ``runs.json`` under
        ``allow_rejected`` and, per controller, ``model_validation``).
    allow_seed_overlap : bool
        Run an MPC whose model file was fitted or validated on one of ``seeds`` (its provenance's
        fit, held-out or lineage seeds; :func:`rampnet.control.preflight.seed_overlap`), recorded
        in ``runs.json`` under ``allow_seed_overlap`` and, per controller, ``seed_overlap``
        (model file and the shared seeds).
    earlier : {"keep", "refuse", "clear"}
        What to do, without ``resume``, with an earlier batch in ``out`` (its ``runs.json``,
        ``runs/``, ``sumo/``, ``trajectories/`` or ``training/``;
        :func:`rampnet.results.folder.earlier_batch`): keep it (default; its files of other
        runs stay beside the new ones), refuse it (ConfigError saying what it holds, before any
        run) or clear it first (:func:`rampnet.results.folder.clear_batch`).
    notify : callable, optional
        Called with one line per model the comparison fitted itself: accepted or rejected (and
        why) by its validation, its held-out 1-step and N-step RMSE against persistence (%)
        (:func:`rampnet.compare.model_lines.validation_line`). The command line prints them.
    gui : GuiSettings, optional
        Show the run in ``sumo-gui`` (``--gui``): the batch must be exactly one run
        (:func:`check_gui_batch`), which then runs in this process on TraCI instead of on
        ``executor`` (``jobs`` unused), its GUI settings file in its ``sumo/`` folder
        (:mod:`rampnet.sim.gui`). The files written are those of a run without GUI;
        ``runs.json`` records the settings (``gui``) and the executor ``in-process``.

    Raises
    ------
    ConfigError
        If the scenario does not fit its network or a controller does not fit the scenario
        (:func:`rampnet.control.preflight.preflight`, before ``out`` is created), ``train_input`` is
        not ``"rate"`` or ``"served"`` (before ``out`` is created), the executor is
        unknown or Ray is asked for and not installed (before ``out`` is created), a model file
        was fitted or validated on an evaluation seed without ``allow_seed_overlap`` (before
        ``out`` is created), ``gui`` with more than one run, with training runs, with Ray or
        without a display (before ``out`` is created), ``out`` holds an earlier batch and
        ``earlier`` is ``"refuse"`` (before any run), or a model was rejected by its
        validation without ``allow_rejected`` (ModelError).
    RunsFailedError
        If every run failed, or a training run did (one line per failed run); a folder this
        call created is removed again unless a run finished in it.
    """
    if train_input not in INPUT_KINDS:
        raise ConfigError(
            f"train_input must be one of {', '.join(map(repr, INPUT_KINDS))}, got {train_input!r}"
        )
    spec = executor if isinstance(executor, ExecutorSpec) else ExecutorSpec.parse(executor)
    if gui is not None:
        check_gui_batch(controllers, seeds, train_seeds, spec)
        require_display()
    verdicts = preflight(scenario, controllers, allow_rejected=allow_rejected)
    overlaps = seed_overlap(controllers, seeds, allow_seed_overlap=allow_seed_overlap)
    _handle_earlier_batch(out, earlier, resume)
    started = time.perf_counter()
    executors: contextlib.AbstractContextManager[Executor] = (
        open_executor(spec, jobs) if gui is None else contextlib.nullcontext(InProcessExecutor())
    )
    with executors as pool:
        created = not out.exists()
        out.mkdir(parents=True, exist_ok=True)
        try:
            controllers, identification, identified = _identify_missing_models(
                scenario, controllers, seeds, out, train_seeds=train_seeds,
                train_dither_veh_h=train_dither_veh_h, train_input=train_input,
                executor=pool, progress=progress,
                resume=resume, allow_rejected=allow_rejected, notify=notify,
            )  # fmt: skip
            tasks = [(c, s) for c in controllers for s in seeds]
            ordered, failures = _run_batch(
                scenario, tasks, out, executor=pool, dither_veh_h=dither_veh_h,
                progress=progress, desc=f"compare {scenario.name}", resume=resume, gui=gui,
            )  # fmt: skip
            if not ordered:
                raise RunsFailedError(f"compare {scenario.name}", failures, len(tasks))
        except RunsFailedError:
            if created:
                _remove_if_no_run(out)
            raise
        parallelism, executor_label = pool.parallelism, pool.label
    verdicts.update(identified)
    summary = write_results(out, scenario, [c.label for c in controllers], ordered)
    wall_s = time.perf_counter() - started
    runs = {
        "scenario": scenario.name,
        "scenario_file": str(scenario.path),
        "control": dataclasses.asdict(scenario.control),
        "controllers": [c.label for c in controllers],
        "models": {c.label: str(c.model_path) for c in controllers if c.is_mpc},
        "allow_rejected": allow_rejected,
        "model_validation": {label: v.to_dict() for label, v in verdicts.items()},
        "allow_seed_overlap": allow_seed_overlap,
        "seed_overlap": {label: o.to_dict() for label, o in overlaps.items()},
        "identification": identification,
        "seeds": list(seeds),
        "executor": executor_label,
        "jobs": parallelism,
        "dither_veh_h": dither_veh_h,
        "gui": None if gui is None else dataclasses.asdict(gui),
        "wall_s": wall_s,
        "versions": software_versions(),
        "failures": [{"controller": c, "seed": s, "error": e} for (c, s), e in failures.items()],
        "runs": [
            {
                "controller": r.controller,
                "seed": r.seed,
                "wall_s": r.wall_s,
                "teleports": int(sum(m.teleports for m in r.measurements)),
                "law_notes": [list(n) for n in r.notes],
                "sumo_warnings": recorded_sumo_warnings(out, r.controller, r.seed),
            }
            for r in ordered
        ],
    }
    (out / "runs.json").write_text(json.dumps(runs, indent=2, default=str))
    trained = [("alinea", s) for s in train_seeds] if identification else []
    warnings = {
        **{f"training/{k}": v for k, v in _sumo_warnings(out / "training", trained).items()},
        **_sumo_warnings(out, [(r.controller, r.seed) for r in ordered]),
    }
    return CompareOutput(out, summary, ordered, failures, wall_s, warnings)
