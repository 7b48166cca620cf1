"""The executors behind ``rampnet compare``: a local process pool and Ray give the same results
folder, one process per run, and the same failures.

Ray runs here on a local Ray of 2 CPUs started by the test (``--jobs 2``), as in CI; the sweeps
start 2 SUMOs at once (run this file through ``/work/bin/slot -n 2`` on the shared machine).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rampnet.cli.main import main
from rampnet.common.errors import ConfigError
from rampnet.compare.executors import ExecutorSpec, InProcessExecutor, Task, open_executor
from rampnet.compare.run import RunsFailedError, run_comparison
from rampnet.control.specs import ControllerSpec
from rampnet.networks import load_scenario
from tests.scenario_files import broken_demand_scenario

ROOT = Path(__file__).resolve().parents[3]
LABELS = ("none", "alinea")
SEEDS = (1, 2)
SHORT = ("--duration", "600", "--burn-in", "240")


@pytest.fixture(autouse=True)
def _no_cluster(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every Ray here is a local one the test starts, whatever the environment names."""
    monkeypatch.delenv("RAY_ADDRESS", raising=False)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory):
    """An existing Ray cluster: one head node with 2 CPUs (``ray start --head``) on free ports,
    its workers importing this checkout; yields its GCS address ``127.0.0.1:PORT`` (what
    ``RAY_ADDRESS`` holds on a cluster's machines).

    The tests join it as a driver, not through Ray Client (``ray://``, the same
    ``ray.init(address=...)`` in rampnet): Ray Client's per-client server start is flaky on this
    machine (it sometimes exits at once, and the connection is aborted).
    """
    gcs_port = _free_port()
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env.update(PYTHONPATH=os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]),
               RAY_USAGE_STATS_ENABLED="0")  # fmt: skip
    log = tmp_path_factory.mktemp("ray_head") / "head.log"
    ray_cli = Path(sys.executable).with_name("ray")
    with log.open("w") as out:
        head = subprocess.Popen(
            [str(ray_cli), "start", "--head", "--block", "--num-cpus=2",
             "--node-ip-address=127.0.0.1", f"--port={gcs_port}",
             f"--ray-client-server-port={_free_port()}", "--include-dashboard=false",
             "--disable-usage-stats"],
            stdout=out, stderr=subprocess.STDOUT, env=env, start_new_session=True,
        )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while "This command will now block" not in log.read_text():  # the head is up
            assert head.poll() is None, log.read_text()
            assert time.monotonic() < deadline, log.read_text()
            time.sleep(0.5)
        yield f"127.0.0.1:{gcs_port}"
    finally:
        os.killpg(head.pid, signal.SIGTERM)  # the head and every Ray process it started
        try:
            head.wait(timeout=15)
        except subprocess.TimeoutExpired:
            pass
        try:
            os.killpg(head.pid, signal.SIGKILL)  # what SIGTERM left (Ray's own servers)
        except ProcessLookupError:
            pass
        head.wait()


# --- calls the executors run (module level: the workers import them by name) -----------------


def _pid_and_file(n: int, folder: Path) -> tuple[int, int]:
    """Writes a file (and one in a subfolder) into its folder; fails for n == 3."""
    if n == 3:
        raise ConfigError(f"call {n} refuses")
    (folder / "sub").mkdir(parents=True, exist_ok=True)
    (folder / "out.txt").write_text(f"call {n}")
    (folder / "sub" / "more.bin").write_bytes(bytes([n]) * 1000)
    return n * n, os.getpid()


def _exit_hard(folder: Path) -> None:
    os._exit(3)  # the worker process dies mid-call


def _pid_after(delay_s: float, folder: Path) -> int:
    """Its worker's pid after ``delay_s`` (s), and whether SIGINT is ignored there."""
    time.sleep(delay_s)
    return os.getpid() if signal.getsignal(signal.SIGINT) is signal.SIG_IGN else -1


# --- specs -------------------------------------------------------------------------------------


def test_specs_parse_and_bad_ones_are_named() -> None:
    assert ExecutorSpec.parse("local") == ExecutorSpec("local")
    assert ExecutorSpec.parse("ray") == ExecutorSpec("ray")
    spec = ExecutorSpec.parse("ray://head.example:10001")
    assert (spec.kind, spec.address, spec.label) == ("ray", "ray://head.example:10001",
                                                     "ray://head.example:10001")  # fmt: skip
    for bad, message in [
        ("dask", "'dask'"), ("ray://head", "'ray://head'"), ("ray://head:0", "port in 1..65535"),
        ("ray://:80", "'ray://:80'"),
    ]:  # fmt: skip
        with pytest.raises(ConfigError, match=message):
            ExecutorSpec.parse(bad)
    with pytest.raises(ConfigError, match="only a ray executor takes an address"):
        ExecutorSpec("local", "ray://h:1")


def test_bad_jobs_and_executor_on_the_command_line(tmp_path: Path, capsys) -> None:
    out = tmp_path / "cmp"
    assert main(["compare", "--scenario", "single", "--executor", "dask", "--out", str(out)]) == 2
    assert "--executor must be local, ray or ray://HOST:PORT, got 'dask'" in capsys.readouterr().err
    assert main(["compare", "--scenario", "single", "--jobs", "0", "--executor", "ray",
                 "--out", str(out)]) == 2  # fmt: skip
    assert "--jobs must be >= 1, got 0" in capsys.readouterr().err
    assert not out.exists()


def test_ray_missing_names_the_scale_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # as in the default install: import ray fails
    out = tmp_path / "cmp"
    assert main(["compare", "--scenario", "single", "--executor", "ray", "--out", str(out),
                 "--no-progress", *SHORT]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert "--executor ray needs Ray" in err and "rampnet[scale]" in err
    assert not out.exists()  # refused before the folder is made


# --- the executors on plain calls --------------------------------------------------------------


@pytest.mark.parametrize("spec", ["local", "ray", "cluster"])
def test_each_call_in_a_process_of_its_own_with_its_files(
    spec: str, tmp_path: Path, request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch
) -> None:
    label = spec
    if spec == "cluster":  # `--executor ray` with RAY_ADDRESS naming the cluster
        label = request.getfixturevalue("cluster")
        monkeypatch.setenv("RAY_ADDRESS", label)
        spec = "ray"
    tasks = [Task((n,), tmp_path / f"call{n}") for n in range(6)]
    with open_executor(ExecutorSpec.parse(spec), jobs=2) as executor:
        assert executor.parallelism == 2 and executor.label == label
        finished = list(executor.run(_pid_and_file, tasks))
    assert sorted(f.index for f in finished) == list(range(6))
    by_index = {f.index: f for f in finished}
    failed = by_index.pop(3)
    assert type(failed.error) is ConfigError and str(failed.error) == "call 3 refuses"
    assert all(f.error is None and f.value[0] == f.index**2 for f in by_index.values())
    for n in by_index:
        assert (tmp_path / f"call{n}" / "out.txt").read_text() == f"call {n}"
        assert (tmp_path / f"call{n}" / "sub" / "more.bin").read_bytes() == bytes([n]) * 1000
    pids = [f.value[1] for f in by_index.values()]
    assert os.getpid() not in pids
    if spec != "local":  # max_calls=1: a fresh worker process for every call
        assert len(set(pids)) == len(pids)


def test_the_in_process_executor_runs_each_call_here_in_order(tmp_path: Path) -> None:
    """``compare --gui``'s executor: every call in this process, one after the other, a
    failed call one failed result."""
    executor = InProcessExecutor()
    assert executor.label == "in-process" and executor.parallelism == 1
    tasks = [Task((n,), tmp_path / f"call{n}") for n in range(5)]
    finished = list(executor.run(_pid_and_file, tasks))
    assert [f.index for f in finished] == list(range(5))
    assert type(finished[3].error) is ConfigError and str(finished[3].error) == "call 3 refuses"
    assert all(f.value == (f.index**2, os.getpid()) for f in finished if f.index != 3)
    assert (tmp_path / "call4" / "out.txt").read_text() == "call 4"


def test_a_stopped_local_batch_ends_its_workers_at_once(tmp_path: Path) -> None:
    """Ctrl-C in the batch's process (or its caller stopping early) ends the busy workers
    without waiting for their calls; the workers ignore SIGINT themselves."""
    tasks = [Task((delay,), tmp_path / f"call{i}") for i, delay in enumerate([0.0, 60, 60, 60])]
    started = time.monotonic()
    with open_executor(ExecutorSpec("local"), jobs=2) as executor:
        calls = executor.run(_pid_after, tasks)
        first = next(calls)
        calls.close()  # what a KeyboardInterrupt in the consumer does to the generator too
    assert time.monotonic() - started < 30
    assert first.error is None and first.value > 0  # SIGINT was ignored in the worker
    assert _gone(first.value)


def _gone(pid: int) -> bool:
    """Whether process ``pid`` has ended (or is a zombie waiting for its parent)."""
    try:
        return "State:\tZ" in Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return True


def test_a_ray_worker_that_dies_is_one_failed_call(tmp_path: Path) -> None:
    with open_executor(ExecutorSpec("ray"), jobs=2) as executor:
        finished = list(executor.run(_exit_hard, [Task((), tmp_path / "x")]))
        # the executor goes on after it
        after = list(executor.run(_pid_and_file, [Task((1,), tmp_path / "y")]))
    assert len(finished) == 1 and finished[0].error is not None
    assert "Worker" in type(finished[0].error).__name__  # Ray's WorkerCrashedError, not retried
    assert after[0].error is None and after[0].value[0] == 1


def test_a_local_ray_started_for_a_batch_is_stopped_after_it(tmp_path: Path) -> None:
    import ray

    with open_executor(ExecutorSpec("ray"), jobs=2) as executor:
        assert ray.is_initialized() and executor.label == "ray"
        assert ray.cluster_resources()["CPU"] == 2
    assert not ray.is_initialized()


# --- the same sweep on both executors ----------------------------------------------------------


def _sweep(out: Path, *executor: str) -> int:
    return main(["compare", "--scenario", "single", "--controllers", ",".join(LABELS), "--seeds",
                 ",".join(map(str, SEEDS)), *SHORT, "--jobs", "2", *executor, "--out", str(out),
                 "--no-progress"])  # fmt: skip


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory: pytest.TempPathFactory, cluster: str) -> dict[str, Path]:
    """The same sweep on the pool, on a local Ray and on the cluster (named by RAY_ADDRESS)."""
    saved = os.environ.pop("RAY_ADDRESS", None)
    folders = {k: tmp_path_factory.mktemp(k) / "cmp" for k in ("local", "ray", "cluster")}
    try:
        assert _sweep(folders["local"]) == 0
        assert _sweep(folders["ray"], "--executor", "ray") == 0
        os.environ["RAY_ADDRESS"] = cluster
        assert _sweep(folders["cluster"], "--executor", "ray") == 0
    finally:
        os.environ.pop("RAY_ADDRESS", None)
        if saved is not None:
            os.environ["RAY_ADDRESS"] = saved
    return folders


def _files(folder: Path) -> set[Path]:
    return {p.relative_to(folder) for p in folder.rglob("*") if p.is_file()}


@pytest.mark.parametrize("side", ["ray", "cluster"])
def test_the_same_files(sweeps: dict[str, Path], side: str) -> None:
    local, ray = sweeps["local"], sweeps[side]
    files = _files(local)
    assert files == _files(ray)
    stems = {f"{c}_seed{s}" for c in LABELS for s in SEEDS}
    assert {p.stem for p in files if p.parent == Path("runs")} == stems
    assert {p.parent.name for p in files if p.parts[0] == "sumo"} == stems
    assert {p.stem for p in files if p.parent == Path("trajectories")} == stems


@pytest.mark.parametrize("side", ["ray", "cluster"])
def test_the_same_results(sweeps: dict[str, Path], side: str) -> None:
    local, ray = sweeps["local"], sweeps[side]
    for name in ("summary.csv", "stations.csv", "meters.csv"):
        pd.testing.assert_frame_equal(pd.read_csv(local / name), pd.read_csv(ray / name))
    pd.testing.assert_frame_equal(pd.read_parquet(local / "timeseries.parquet"),
                                  pd.read_parquet(ray / "timeseries.parquet"))  # fmt: skip
    assert (local / "tables.md").read_text() == (ray / "tables.md").read_text()
    for path in (local / "runs").iterdir():
        mine, theirs = (
            json.loads(path.read_text()),
            json.loads((ray / "runs" / path.name).read_text()),
        )
        del mine["wall_s"], theirs["wall_s"]
        assert mine == theirs, path.name
    for path in (local / "trajectories").iterdir():
        with np.load(path) as a, np.load(ray / "trajectories" / path.name) as b:
            assert set(a.files) == set(b.files)
            for key in a.files:
                np.testing.assert_array_equal(a[key], b[key], err_msg=f"{path.name}: {key}")
    for path in (local / "sumo").rglob("*.xml"):  # SUMO's own files, past their dated header
        body = path.read_text().split("-->", 1)[1]
        assert body == (ray / path.relative_to(local)).read_text().split("-->", 1)[1], path.name
    runs = [json.loads((f / "runs.json").read_text()) for f in (local, ray)]
    assert (runs[0]["executor"], runs[0]["jobs"]) == ("local", 2)
    assert runs[1]["jobs"] == 2
    assert runs[1]["executor"] == "ray" or side == "cluster"  # the cluster's: the test below
    assert runs[0]["failures"] == runs[1]["failures"] == []


def test_the_cluster_sweep_records_its_address(sweeps: dict[str, Path], cluster: str) -> None:
    assert json.loads((sweeps["cluster"] / "runs.json").read_text())["executor"] == cluster


def test_failed_runs_are_reported_the_same(
    tmp_path: Path, cluster: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    scenario = load_scenario(str(broken_demand_scenario(tmp_path))).with_control(
        duration_s=600.0, burn_in_s=240.0
    )
    controllers = [ControllerSpec.parse(c) for c in LABELS]
    errors = {}
    for side, executor in (("local", "local"), ("ray", "ray"), ("cluster", "ray")):
        out = tmp_path / side
        if side == "cluster":
            monkeypatch.setenv("RAY_ADDRESS", cluster)
        with pytest.raises(RunsFailedError) as caught:
            run_comparison(scenario, controllers, SEEDS, out, jobs=2, executor=executor,
                           progress=False)  # fmt: skip
        errors[side] = caught.value
        assert not out.exists()  # no run finished: the folder it made is gone again
    local, ray = errors["local"], errors["ray"]
    assert list(local.failures) == [(c, s) for c in LABELS for s in SEEDS]
    assert all(e.startswith("SimulationError: ") and "nowhere" in e
               for e in local.failures.values())  # fmt: skip
    assert list(ray.failures) == list(local.failures)
    for key, error in local.failures.items():  # the same error, but for each run's temp folder
        assert ray.failures[key].split("): ", 1)[1] == error.split("): ", 1)[1]
        assert ray.failures[key].split(" (", 1)[0] == error.split(" (", 1)[0]
    assert (
        str(ray).splitlines()[0]
        == str(local).splitlines()[0]
        == ("compare single: 4 of 4 runs failed:")
    )
