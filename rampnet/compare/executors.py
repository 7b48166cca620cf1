"""Where a batch's runs execute: a local process pool or Ray, behind one small interface.

A batch is a list of :class:`Task` (the arguments of one call and the folder its files belong
in). :meth:`Executor.run` calls a function on every task, each call in a process of its own that
runs nothing else at the same time (libsumo holds one simulation per process), and yields each
:class:`Finished` call as it ends, in the order they end. The function is called as
``fn(*task.args, folder)`` and may write files into ``folder``; they end up in ``task.folder``.

* :class:`LocalExecutor` (``--executor local``): a ``spawn`` process pool of ``jobs`` workers;
  ``folder`` is ``task.folder`` itself. The workers ignore SIGINT: Ctrl-C reaches the batch's
  process alone, which then stops the workers at once (their runs unfinished, no traceback
  from them) and raises ``KeyboardInterrupt``.
* :class:`InProcessExecutor` (``rampnet compare --gui``): every call in this process, one
  after the other; ``folder`` is ``task.folder`` itself. For runs that must not leave the
  process (a GUI run on TraCI); a world on libsumo there holds the process's one simulation.
* :class:`RayExecutor` (``--executor ray`` or ``ray://HOST:PORT``): every call is a Ray task
  with ``num_cpus=1`` and ``max_calls=1``, so each runs in a fresh worker process that exits
  after it. The task writes into a temporary folder on its node and returns the files with its
  value; they are written into ``task.folder`` on the driver, so a cluster needs no shared
  file system for them. Ray comes with the ``scale`` extra (``pip install 'rampnet[scale]'``).

:func:`open_executor` starts what an :class:`ExecutorSpec` names and stops it again: a local
Ray it started (``num_cpus`` = ``jobs``, else the machine's CPUs) is shut down on exit; a cluster
it connected to (an address, or ``RAY_ADDRESS`` for plain ``ray``) is only disconnected from.
"""

from __future__ import annotations

import multiprocessing
import os
import re
import signal
import tempfile
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from rampnet.common.errors import ConfigError

__all__ = [
    "Executor",
    "ExecutorSpec",
    "Finished",
    "InProcessExecutor",
    "LocalExecutor",
    "RayExecutor",
    "Task",
    "open_executor",
]

#: What ``--executor`` accepts besides ``local`` and ``ray``.
_RAY_ADDRESS = re.compile(r"ray://(?P<host>[^:/\s]+):(?P<port>\d+)")
#: The hint every "Ray is missing" error gives.
SCALE_HINT = "pip install 'rampnet[scale]' (from a checkout: pip install -e '.[scale]')"


@dataclass(frozen=True)
class ExecutorSpec:
    """Which executor runs a batch.

    Attributes
    ----------
    kind : {"local", "ray"}
    address : str, optional
        Ray only: the cluster to connect to (``ray://HOST:PORT``, Ray Client). None: the
        ``RAY_ADDRESS`` environment variable if set, else a local Ray started for the batch.
    """

    kind: str = "local"
    address: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in ("local", "ray"):
            raise ConfigError(f"executor kind must be 'local' or 'ray', got {self.kind!r}")
        if self.address is not None:
            if self.kind != "ray":
                raise ConfigError(f"only a ray executor takes an address, got {self.address!r}")
            match = _RAY_ADDRESS.fullmatch(self.address)
            if match is None or not 0 < int(match["port"]) < 65536:
                raise ConfigError(
                    f"a Ray address must be ray://HOST:PORT with a port in 1..65535, got "
                    f"{self.address!r}"
                )

    @classmethod
    def parse(cls, text: str) -> ExecutorSpec:
        """``local``, ``ray`` or ``ray://HOST:PORT``.

        Raises
        ------
        ConfigError
            For anything else, naming the text.
        """
        if text in ("local", "ray"):
            return cls(text)
        if text.startswith("ray://"):
            return cls("ray", text)
        raise ConfigError(f"--executor must be local, ray or ray://HOST:PORT, got {text!r}")

    @property
    def label(self) -> str:
        """The spec as ``--executor`` takes it."""
        return self.address or self.kind


@dataclass(frozen=True)
class Task:
    """One call of a batch: its arguments and the folder the files it writes belong in."""

    args: tuple[Any, ...]
    folder: Path


@dataclass(frozen=True)
class Finished:
    """A call that ended: the task's index in the batch and its value, or the error it raised.

    ``error`` is the exception the call raised (for Ray the original one, not Ray's wrapper), or
    the executor's own when the worker died (``BrokenProcessPool``, Ray's ``WorkerCrashedError``).
    """

    index: int
    value: Any = None
    error: BaseException | None = None


class Executor(Protocol):
    """Runs a batch's calls, one per process at a time; see the module docstring."""

    @property
    def label(self) -> str:
        """The executor as ``--executor`` names it."""
        ...

    @property
    def parallelism(self) -> int:
        """How many calls run at once (at most)."""
        ...

    def run(self, fn: Callable[..., Any], tasks: Sequence[Task]) -> Iterator[Finished]:
        """Call ``fn(*task.args, folder)`` for every task; yield each call as it ends."""
        ...


class LocalExecutor:
    """A ``spawn`` process pool of ``jobs`` workers per batch (``--executor local``).

    Parameters
    ----------
    jobs : int
        Worker processes (>= 1).
    """

    label = "local"

    def __init__(self, jobs: int = 1) -> None:
        if jobs < 1:
            raise ConfigError(f"jobs must be >= 1, got {jobs}")
        self.jobs = jobs

    @property
    def parallelism(self) -> int:
        return self.jobs

    def run(self, fn: Callable[..., Any], tasks: Sequence[Task]) -> Iterator[Finished]:
        if not tasks:
            return
        context = multiprocessing.get_context("spawn")
        pool = ProcessPoolExecutor(max_workers=self.jobs, mp_context=context,
                                   initializer=_ignore_interrupts)  # fmt: skip
        try:
            futures = {pool.submit(fn, *t.args, t.folder): i for i, t in enumerate(tasks)}
            for future in as_completed(futures):
                index = futures[future]
                try:
                    value = future.result()
                except Exception as exc:  # noqa: BLE001 - one failed call must not lose the others
                    yield Finished(index, error=exc)
                else:
                    yield Finished(index, value=value)
        except BaseException:  # Ctrl-C, or the caller stopped iterating: stop the runs now
            _stop_workers(pool)
            raise
        pool.shutdown(wait=True)


class InProcessExecutor:
    """Every call in this process, one after the other (``rampnet compare --gui``).

    A call that raises an ``Exception`` is a failed call (:attr:`Finished.error`); Ctrl-C
    (``KeyboardInterrupt``) stops the batch at once.
    """

    label = "in-process"
    parallelism = 1

    def run(self, fn: Callable[..., Any], tasks: Sequence[Task]) -> Iterator[Finished]:
        for index, task in enumerate(tasks):
            try:
                value = fn(*task.args, task.folder)
            except Exception as exc:  # noqa: BLE001 - one failed call must not lose the others
                yield Finished(index, error=exc)
            else:
                yield Finished(index, value=value)


def _ignore_interrupts() -> None:
    """A pool worker's initializer: SIGINT (Ctrl-C in a terminal reaches the whole process
    group) is for the batch's process, which stops the workers itself."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Cancel the pool's waiting calls and end its workers, without waiting for their runs."""
    # ProcessPoolExecutor has no public way to end busy workers before Python 3.14's
    # terminate_workers; its process table is the one way to reach them.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(timeout=10)


def _call_in_temp_folder(
    fn: Callable[..., Any], args: tuple[Any, ...]
) -> tuple[Any, dict[str, bytes]]:
    """A Ray task's body: ``fn(*args, folder)`` in a temporary folder, returned with its files
    (relative path -> bytes)."""
    with tempfile.TemporaryDirectory(prefix="rampnet-task-") as tmp:
        folder = Path(tmp)
        value = fn(*args, folder)
        files = {
            str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()
        }
    return value, files


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        message = f"--executor ray needs Ray, which is not installed: {SCALE_HINT}"
        raise ConfigError(message) from exc
    return ray


class RayExecutor:
    """Each call a Ray task (``num_cpus=1``, ``max_calls=1``: a fresh worker process per call).

    Use it through :func:`open_executor`, which connects to or starts Ray and stops it again.

    Parameters
    ----------
    label : str
        ``ray`` (a local Ray) or the address of the cluster it is connected to.
    in_flight : int, optional
        At most this many tasks submitted at once; None submits the whole batch and lets Ray's
        scheduler run as many as the cluster has CPUs for.
    """

    def __init__(self, label: str, in_flight: int | None = None) -> None:
        if in_flight is not None and in_flight < 1:
            raise ConfigError(f"jobs must be >= 1, got {in_flight}")
        self._ray = _import_ray()
        if not self._ray.is_initialized():
            raise ConfigError("RayExecutor needs Ray initialised (use open_executor)")
        self.label = label
        self.in_flight = in_flight
        # No retries: a run whose worker died is a failed run, as with the process pool.
        self._remote = self._ray.remote(num_cpus=1, max_calls=1, max_retries=0)(
            _call_in_temp_folder
        )

    @property
    def cluster_cpus(self) -> int:
        """CPUs of the cluster Ray is connected to."""
        return int(self._ray.cluster_resources().get("CPU", 0))

    @property
    def parallelism(self) -> int:
        cpus = max(1, self.cluster_cpus)
        return cpus if self.in_flight is None else min(cpus, self.in_flight)

    def run(self, fn: Callable[..., Any], tasks: Sequence[Task]) -> Iterator[Finished]:
        ray = self._ray
        waiting = list(enumerate(tasks))
        waiting.reverse()
        pending: dict[Any, int] = {}
        limit = len(tasks) if self.in_flight is None else self.in_flight
        try:
            while waiting or pending:
                while waiting and len(pending) < limit:
                    index, task = waiting.pop()
                    pending[self._remote.remote(fn, task.args)] = index
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    index = pending.pop(ref)
                    try:
                        value, files = ray.get(ref)
                    except ray.exceptions.RayTaskError as exc:
                        cause = exc.cause if isinstance(exc.cause, BaseException) else exc
                        yield Finished(index, error=cause)
                        continue
                    except ray.exceptions.RayError as exc:  # worker died, task cancelled, ...
                        yield Finished(index, error=exc)
                        continue
                    _write_files(tasks[index].folder, files)
                    yield Finished(index, value=value)
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)


def _write_files(folder: Path, files: dict[str, bytes]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for relative, data in files.items():
        path = folder / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)


@contextmanager
def open_executor(spec: ExecutorSpec, jobs: int | None = None) -> Iterator[Executor]:
    """The executor ``spec`` names, ready for batches, and stopped again on exit.

    Parameters
    ----------
    spec : ExecutorSpec
    jobs : int, optional
        Local: worker processes (default 1). Ray: the CPUs of a local Ray started here (default
        the machine's), or on a cluster at most this many tasks at once (default: as many as
        its CPUs allow).

    Raises
    ------
    ConfigError
        If ``jobs`` < 1, Ray is asked for and not installed (naming the ``scale`` extra), or it
        cannot be started or connected to (naming the address).
    """
    if jobs is not None and jobs < 1:
        raise ConfigError(f"--jobs must be >= 1, got {jobs}")
    if spec.kind == "local":
        yield LocalExecutor(jobs or 1)
        return
    ray = _import_ray()
    address = spec.address or os.environ.get("RAY_ADDRESS") or None
    started = local = False
    if not ray.is_initialized():
        local = address is None
        try:
            if local:
                # A private local Ray for this batch ("local": even where `ray start` runs one):
                # no dashboard, no usage report, a small object store (results are a few MB).
                os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
                ray.init(address="local", num_cpus=jobs or os.cpu_count() or 1,
                         include_dashboard=False, object_store_memory=256 * 2**20,
                         logging_level="WARNING", log_to_driver=True)  # fmt: skip
            else:
                ray.init(address=address, logging_level="WARNING")
        except Exception as exc:  # noqa: BLE001 - Ray raises ConnectionError, ValueError, ...
            where = "start a local Ray" if local else f"connect to the Ray cluster at {address!r}"
            source = "" if local or spec.address else " (from RAY_ADDRESS)"
            raise ConfigError(f"could not {where}{source}: {type(exc).__name__}: {exc}") from exc
        started = True
    try:
        yield RayExecutor(address or spec.label, in_flight=None if local else jobs)
    finally:
        if started:
            ray.shutdown()  # stops a local Ray started here; only disconnects from a cluster
