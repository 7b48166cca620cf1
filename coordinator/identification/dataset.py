"""Identification data: trajectories of station occupancy and meter inputs (rates or served flows).

Pairing convention (one control step k = one control interval t_c):

* ``x[k]`` (%) is each station's occupancy averaged over control interval k;
* ``u[k]`` (veh/h) is the rate each meter applied during the *next* interval, k+1, i.e. the rate
  the controller chose after seeing ``x[k]``. So ``x[k+1]`` is the response to ``(x[k], u[k])``:
  a trajectory of T states carries T-1 rates, and the model is x(k+1) = F(x(k), u(k)).

In a run recorded by :func:`rampnet.control.episode.run_episode`, measurement k carries the rate
applied
*during* interval k, so ``u[k] = measurements[k + 1].rate_veh_h``;
:func:`trajectory_from_measurements` does that shift.

What ``u`` is (:attr:`Trajectory.input_kind`, one of :data:`INPUT_KINDS`):

* ``"rate"`` (the default): the metering rate the controller *commanded*;
* ``"served"``: the flow each meter actually *served*, ``discharged_veh * 3600 / T`` (veh/h),
  with the same k+1 shift. Where the queue cannot supply the commanded rate (ramp demand below
  the rate, or a dither above what the queue holds) the two differ, and a model fitted on rates
  learns the effect of a rate the ramp never delivered. The ``rampnet`` MPC preset feeds its
  model the served flow (:class:`rampnet.coordinator.mpc.augment.RampQueueModel`: the rate capped by
  what the queue holds), so a model fitted on served flows is the consistent one there. The
  ``study`` preset feeds the model the commanded rate itself; a served-flow model then reads
  every rate as if the ramp delivered it in full, i.e. it over-predicts the ramp's inflow
  wherever the queue runs dry (nothing in that preset checks the model's input kind).

A served flow may be 0 (no vehicle reached the stop line in an interval); a rate must be > 0.
Trajectories of one :class:`Dataset` must share their input kind, and the kind is written into
the trajectory file (files without it are rates, as every file before the option was) and into
a fitted model's ``fit_info["input_kind"]``.

Several episodes or seeds are separate :class:`Trajectory` objects in a :class:`Dataset`, never
concatenated (no difference or snapshot pair ever straddles two runs). On disk, one ``.npz`` per
trajectory (:func:`save_trajectory` / :func:`load_trajectory`): arrays ``x``, ``u``, ``flow`` and a
JSON string ``meta``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rampnet.common.checks import config_integer, config_positive
from rampnet.common.errors import DatasetError

__all__ = [
    "INPUT_KINDS",
    "TRAJECTORY_SCHEMA",
    "Dataset",
    "Trajectory",
    "check_input_kind",
    "check_sample_weight",
    "load_dataset",
    "load_trajectory",
    "save_trajectory",
    "trajectory_from_measurements",
]

#: Schema tag and version written into every trajectory file's metadata.
TRAJECTORY_SCHEMA = "rampnet.trajectory"
TRAJECTORY_SCHEMA_VERSION = 1

#: Accepted values of :attr:`Trajectory.input_kind`: what the trajectory's ``u`` is.
INPUT_KINDS = ("rate", "served")


def check_input_kind(where: str, value: Any) -> str:
    """``value`` if it is one of :data:`INPUT_KINDS`, else DatasetError naming it.

    Parameters
    ----------
    where : str
        What the value belongs to, for the message (e.g. ``"trajectory_from_measurements"``).
    value : object
        The input kind to check.

    Returns
    -------
    str
        ``value``.

    Raises
    ------
    DatasetError
        If ``value`` is not ``"rate"`` or ``"served"`` (the message names it).
    """
    if not isinstance(value, str) or value not in INPUT_KINDS:
        raise DatasetError(
            f"{where}: input_kind must be one of {', '.join(map(repr, INPUT_KINDS))}, got {value!r}"
        )
    return value


def check_sample_weight(where: str, value: Any, n_samples: int) -> np.ndarray:
    """Per-sample regression weights, checked: one finite weight >= 0 per sample, not all zero.

    Parameters
    ----------
    where : str
        What the weights belong to, for the message (e.g. ``"DMDcModel.fit"``).
    value : array_like, shape (n_samples,)
        The weights (dimensionless), one per (x(k), u(k)) -> x(k+1) transition in the order the
        fit stacks them: trajectory by trajectory, k increasing (:meth:`Dataset.sample_weights`).
    n_samples : int
        Transitions of the fit (:attr:`Dataset.n_pairs`).

    Returns
    -------
    ndarray of float, shape (n_samples,)
        A read-only copy.

    Raises
    ------
    DatasetError
        If the shape differs, a weight is negative or not finite, or every weight is zero (the
        message names the first bad entry).
    """
    try:
        weights = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DatasetError(f"{where}: sample_weight is not a numeric array: {exc}") from None
    if weights.shape != (n_samples,):
        raise DatasetError(
            f"{where}: sample_weight has shape {weights.shape}, expected ({n_samples},) (one "
            f"weight per transition)"
        )
    bad = np.flatnonzero(~np.isfinite(weights) | (weights < 0))
    if bad.size:
        i = int(bad[0])
        raise DatasetError(f"{where}: sample_weight[{i}] = {weights[i]} must be finite and >= 0")
    if not np.any(weights > 0):
        raise DatasetError(f"{where}: every sample_weight is zero: nothing to fit on")
    weights.setflags(write=False)
    return weights


def _ids(where: str, name: str, value: Any) -> tuple[str, ...]:
    if isinstance(value, str) or not isinstance(value, Iterable):
        raise DatasetError(f"{where}: {name} must be a sequence of ids, got {value!r}")
    ids = tuple(value)
    if not ids:
        raise DatasetError(f"{where}: {name} is empty")
    for item in ids:
        if not isinstance(item, str) or not item:
            raise DatasetError(f"{where}: {name} has an invalid id {item!r}")
    if len(set(ids)) != len(ids):
        raise DatasetError(f"{where}: {name} lists an id twice: {list(ids)!r}")
    return ids


def _array(where: str, name: str, value: Any, shape: tuple[int, int]) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)  # a copy: the trajectory owns its data
    except (TypeError, ValueError) as exc:
        raise DatasetError(f"{where}: {name} is not a numeric array: {exc}") from None
    if arr.shape != shape:
        raise DatasetError(f"{where}: {name} has shape {arr.shape}, expected {shape}")
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        i, j = bad[0]
        raise DatasetError(f"{where}: {name}[{i}, {j}] = {arr[i, j]} is not finite")
    arr.setflags(write=False)
    return arr


def _check_range(
    where: str,
    name: str,
    arr: np.ndarray,
    low: float,
    high: float,
    unit: str,
    *,
    strict_low: bool = False,
) -> None:
    below = arr <= low if strict_low else arr < low
    bad = np.argwhere(below | (arr > high))
    if bad.size:
        i, j = bad[0]
        bound = f"> {low:g}" if strict_low else f">= {low:g}"
        upper = "" if math.isinf(high) else f" and <= {high:g}"
        raise DatasetError(
            f"{where}: {name}[{i}, {j}] = {arr[i, j]:g} {unit} is out of range (must be "
            f"{bound}{upper})"
        )


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One run: T control steps of n station occupancies and T-1 steps of m meter inputs.

    Attributes
    ----------
    x : ndarray, shape (T, n)
        Station occupancy (%), mean over control interval k, in [0, 100]; T >= 2.
    u : ndarray, shape (T-1, m)
        Meter input (veh/h) during the interval between ``x[k]`` and ``x[k+1]``: the applied
        metering rate (> 0) or the served flow (>= 0), as ``input_kind`` says.
    flow : ndarray, shape (T, n)
        Station flow over interval k (veh/h, sum over lanes); >= 0.
    station_ids : tuple of str, shape (n,)
    meter_ids : tuple of str, shape (m,)
    interval_s : float
        Control interval t_c (s).
    scenario : str
        Scenario name (e.g. ``"glendale"``).
    controller : str
        Label of the controller that produced the rates (e.g. ``"alinea"``).
    seed : int
        SUMO seed of the run; held-out validation data is chosen by seed.
    source : str or None
        File the trajectory was loaded from (set by :func:`load_trajectory`).
    extra : mapping
        Free-form JSON-serialisable metadata (e.g. dither amplitude).
    input_kind : {"rate", "served"}
        What ``u`` is: the commanded metering rate or the served flow (see the module
        docstring).

    Raises
    ------
    DatasetError
        On a wrong shape, a non-finite value, an occupancy outside [0, 100] %, a non-positive
        rate, a negative served flow or station flow (the message names the field, the index and
        the value), or an unknown ``input_kind``.
    """

    x: np.ndarray
    u: np.ndarray
    flow: np.ndarray
    station_ids: tuple[str, ...]
    meter_ids: tuple[str, ...]
    interval_s: float
    scenario: str
    controller: str
    seed: int
    source: str | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)
    input_kind: str = "rate"

    def __post_init__(self) -> None:
        where = self._where()
        served = check_input_kind(where, self.input_kind) == "served"
        stations = _ids(where, "station_ids", self.station_ids)
        meters = _ids(where, "meter_ids", self.meter_ids)
        object.__setattr__(self, "station_ids", stations)
        object.__setattr__(self, "meter_ids", meters)
        object.__setattr__(
            self, "seed", config_integer(where, "seed", self.seed, error=DatasetError)
        )
        for name in ("scenario", "controller"):
            if not isinstance(getattr(self, name), str):
                raise DatasetError(f"{where}: {name} must be a string, got {getattr(self, name)!r}")
        object.__setattr__(
            self,
            "interval_s",
            config_positive(where, "interval_s", self.interval_s, error=DatasetError),
        )
        x_shape = np.shape(self.x)
        if len(x_shape) != 2 or x_shape[0] < 2:
            raise DatasetError(
                f"{where}: x must have shape (T, n) with T >= 2 control steps, got {x_shape}"
            )
        t, n, m = x_shape[0], len(stations), len(meters)
        x = _array(where, "x", self.x, (t, n))
        u = _array(where, "u", self.u, (t - 1, m))
        flow = _array(where, "flow", self.flow, (t, n))
        _check_range(where, "x", x, 0.0, 100.0, "%")
        _check_range(where, "u", u, 0.0, math.inf, "veh/h", strict_low=not served)
        _check_range(where, "flow", flow, 0.0, math.inf, "veh/h")
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "flow", flow)
        try:
            extra = json.loads(json.dumps(dict(self.extra)))
        except (TypeError, ValueError) as exc:
            raise DatasetError(f"{where}: extra must be JSON-serialisable: {exc}") from None
        object.__setattr__(self, "extra", extra)

    def _where(self) -> str:
        source = f" from {self.source}" if self.source else ""
        return (
            f"trajectory (scenario {self.scenario!r}, controller {self.controller!r}, "
            f"seed {self.seed!r}){source}"
        )

    @property
    def n_steps(self) -> int:
        """Number of states T."""
        return self.x.shape[0]

    @property
    def n_pairs(self) -> int:
        """Number of (x(k), u(k)) -> x(k+1) transitions, T-1."""
        return self.x.shape[0] - 1

    def label(self) -> str:
        """Short human-readable name: ``scenario/controller/seed``."""
        return f"{self.scenario}/{self.controller}/seed{self.seed}"


@dataclass(frozen=True, eq=False)
class Dataset:
    """Trajectories over the same stations and meters, kept separate.

    Parameters
    ----------
    trajectories : sequence of Trajectory
        At least one; all with the same ``station_ids``, ``meter_ids``, ``interval_s`` and
        ``input_kind``.

    Raises
    ------
    DatasetError
        If empty or the trajectories disagree on stations, meters, control interval or input
        kind (rates and served flows cannot be fitted as one input).
    """

    trajectories: tuple[Trajectory, ...]

    def __post_init__(self) -> None:
        trajs = tuple(self.trajectories)
        if not trajs:
            raise DatasetError("dataset has no trajectories")
        for traj in trajs:
            if not isinstance(traj, Trajectory):
                raise DatasetError(f"dataset entries must be Trajectory objects, got {traj!r}")
        first = trajs[0]
        for traj in trajs[1:]:
            for name in ("station_ids", "meter_ids"):
                if getattr(traj, name) != getattr(first, name):
                    raise DatasetError(
                        f"{traj._where()} has {name} {list(getattr(traj, name))}, but "
                        f"{first._where()} has {list(getattr(first, name))}; a dataset's "
                        f"trajectories must share stations and meters in the same order"
                    )
            if traj.interval_s != first.interval_s:
                raise DatasetError(
                    f"{traj._where()} has interval_s = {traj.interval_s} s, but "
                    f"{first._where()} has {first.interval_s} s"
                )
            if traj.input_kind != first.input_kind:
                raise DatasetError(
                    f"{traj._where()} has input_kind {traj.input_kind!r}, but "
                    f"{first._where()} has {first.input_kind!r}; a dataset's trajectories "
                    f"must all carry rates or all served flows"
                )
        object.__setattr__(self, "trajectories", trajs)

    def __len__(self) -> int:
        return len(self.trajectories)

    def __iter__(self) -> Iterator[Trajectory]:
        return iter(self.trajectories)

    def __getitem__(self, index: int) -> Trajectory:
        return self.trajectories[index]

    @property
    def station_ids(self) -> tuple[str, ...]:
        return self.trajectories[0].station_ids

    @property
    def meter_ids(self) -> tuple[str, ...]:
        return self.trajectories[0].meter_ids

    @property
    def interval_s(self) -> float:
        """Control interval (s)."""
        return self.trajectories[0].interval_s

    @property
    def input_kind(self) -> str:
        """What every trajectory's ``u`` is: ``"rate"`` or ``"served"``."""
        return self.trajectories[0].input_kind

    @property
    def seeds(self) -> tuple[int, ...]:
        """Distinct seeds, sorted."""
        return tuple(sorted({t.seed for t in self.trajectories}))

    @property
    def scenarios(self) -> tuple[str, ...]:
        """Distinct scenario names, in order of first appearance."""
        return tuple(dict.fromkeys(t.scenario for t in self.trajectories))

    @property
    def n_pairs(self) -> int:
        """Total number of transitions over all trajectories."""
        return sum(t.n_pairs for t in self.trajectories)

    def sample_weights(self, weights: Sequence[float]) -> np.ndarray:
        """Per-trajectory weights spread over the trajectories' transitions.

        Parameters
        ----------
        weights : sequence of float, shape (len(self),)
            One weight per trajectory (dimensionless, finite, >= 0), in the dataset's order.

        Returns
        -------
        ndarray of float, shape (n_pairs,)
            Trajectory i's weight repeated over its ``n_pairs`` transitions, in the order the
            fits stack them (:func:`check_sample_weight`).

        Raises
        ------
        DatasetError
            If there is not one weight per trajectory, or the weights are not usable.
        """
        values = list(weights)
        if len(values) != len(self.trajectories):
            raise DatasetError(
                f"{len(values)} trajectory weights for {len(self.trajectories)} trajectories"
            )
        try:
            per_trajectory = np.array(values, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise DatasetError(f"trajectory weights are not numbers: {exc}") from None
        spread = np.repeat(per_trajectory, [t.n_pairs for t in self.trajectories])
        return check_sample_weight("Dataset.sample_weights", spread, self.n_pairs)

    def with_seeds(self, seeds: Iterable[int]) -> Dataset:
        """The trajectories whose seed is in ``seeds`` (DatasetError if none)."""
        wanted = set(seeds)
        chosen = tuple(t for t in self.trajectories if t.seed in wanted)
        if not chosen:
            raise DatasetError(
                f"no trajectory has a seed in {sorted(wanted)}; seeds are {list(self.seeds)}"
            )
        return Dataset(chosen)

    def split_by_seed(self, holdout: Iterable[int]) -> tuple[Dataset, Dataset]:
        """Split into (fit, held-out) by seed; every trajectory of a held-out seed is held out.

        Raises
        ------
        DatasetError
            If a held-out seed is not in the data, or either side would be empty.
        """
        held = set(holdout)
        missing = held - set(self.seeds)
        if missing:
            raise DatasetError(
                f"held-out seed(s) {sorted(missing)} not in the data (seeds: {list(self.seeds)})"
            )
        fit = [t for t in self.trajectories if t.seed not in held]
        test = [t for t in self.trajectories if t.seed in held]
        if not fit:
            raise DatasetError(f"holding out seeds {sorted(held)} leaves nothing to fit on")
        if not test:
            raise DatasetError("no seed held out for validation")
        return Dataset(tuple(fit)), Dataset(tuple(test))

    def provenance(self) -> dict[str, Any]:
        """JSON-ready summary: files, seeds, controllers, scenarios, steps."""
        return {
            "n_trajectories": len(self.trajectories),
            "n_pairs": self.n_pairs,
            "seeds": list(self.seeds),
            "controllers": sorted({t.controller for t in self.trajectories}),
            "scenarios": list(self.scenarios),
            "interval_s": self.interval_s,
            "input_kind": self.input_kind,
            "trajectories": [
                {
                    "source": t.source,
                    "scenario": t.scenario,
                    "controller": t.controller,
                    "seed": t.seed,
                    "n_steps": t.n_steps,
                    "extra": dict(t.extra),
                }
                for t in self.trajectories
            ],
        }


def trajectory_from_measurements(
    measurements: Sequence[Any],
    *,
    station_ids: Sequence[str],
    meter_ids: Sequence[str],
    scenario: str,
    controller: str,
    seed: int,
    source: str | None = None,
    extra: Mapping[str, Any] | None = None,
    input_kind: str = "rate",
) -> Trajectory:
    """Build a trajectory from consecutive interval measurements of one run.

    Parameters
    ----------
    measurements : sequence of rampnet.sim.measurement.IntervalMeasurement
        Consecutive intervals (k increasing by 1), e.g. the last burn-in interval then the
        analysis window, as :func:`rampnet.control.episode.run_episode` returns them. Each one's
        ``rate_veh_h`` is the rate applied *during* it and ``discharged_veh`` the vehicles each
        meter served during it.
    station_ids, meter_ids : sequence of str
        The order of the measurement arrays (the scenario's).
    scenario, controller, seed, source, extra
        Metadata, see :class:`Trajectory`.
    input_kind : {"rate", "served"}
        ``u`` from the commanded rates (default) or from the served flows.

    Returns
    -------
    Trajectory
        ``x[k] = measurements[k].occupancy_pct``, ``flow[k] = measurements[k].flow_veh_h`` and
        ``u[k]`` from interval k+1 (the one after ``x[k]`` was seen): with ``"rate"``
        ``measurements[k + 1].rate_veh_h``, with ``"served"``
        ``measurements[k + 1].discharged_veh * 3600 / T`` (veh/h, T the interval in s).

    Raises
    ------
    DatasetError
        On fewer than 2 measurements, a gap in k, intervals of different lengths, an unknown
        ``input_kind`` (named in the message), or invalid values (see :class:`Trajectory`).
    """
    check_input_kind("trajectory_from_measurements", input_kind)
    ms = list(measurements)
    if len(ms) < 2:
        raise DatasetError(f"need at least 2 consecutive measurements, got {len(ms)}")
    ks = [int(m.k) for m in ms]
    for a, b in zip(ks, ks[1:], strict=False):
        if b != a + 1:
            raise DatasetError(f"measurements are not consecutive: step {b} follows {a}")
    intervals = {round(float(m.interval_s), 9) for m in ms}
    if len(intervals) != 1:
        raise DatasetError(f"measurements have different interval lengths {sorted(intervals)} s")
    interval_s = intervals.pop()
    if input_kind == "served":
        per_hour = 3600.0 / interval_s
        u = np.array([np.asarray(m.discharged_veh, dtype=float) * per_hour for m in ms[1:]])
    else:
        u = np.array([m.rate_veh_h for m in ms[1:]], dtype=float)
    return Trajectory(
        x=np.array([m.occupancy_pct for m in ms], dtype=float),
        u=u,
        flow=np.array([m.flow_veh_h for m in ms], dtype=float),
        station_ids=tuple(station_ids),
        meter_ids=tuple(meter_ids),
        interval_s=interval_s,
        scenario=scenario,
        controller=controller,
        seed=seed,
        source=source,
        extra=dict(extra or {}),
        input_kind=input_kind,
    )


def save_trajectory(traj: Trajectory, path: str | Path) -> Path:
    """Write one trajectory to ``path`` (an ``.npz`` file, written exactly there).

    Parameters
    ----------
    traj : Trajectory
    path : str or Path
        Destination; parent directories are created.

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "schema": TRAJECTORY_SCHEMA,
        "schema_version": TRAJECTORY_SCHEMA_VERSION,
        "station_ids": list(traj.station_ids),
        "meter_ids": list(traj.meter_ids),
        "interval_s": traj.interval_s,
        "scenario": traj.scenario,
        "controller": traj.controller,
        "seed": traj.seed,
        "input_kind": traj.input_kind,
        "extra": dict(traj.extra),
    }
    with path.open("wb") as fh:
        np.savez(fh, x=traj.x, u=traj.u, flow=traj.flow, meta=np.array(json.dumps(meta)))
    return path


_META_KEYS = ("station_ids", "meter_ids", "interval_s", "scenario", "controller", "seed")


def load_trajectory(path: str | Path) -> Trajectory:
    """Read a trajectory written by :func:`save_trajectory`.

    Raises
    ------
    DatasetError
        If the file is missing or unreadable, lacks an array or metadata field (named in the
        message), has another schema, or holds invalid data (an unknown ``input_kind``
        included). A file without ``input_kind`` holds rates.
    """
    path = Path(path)
    where = f"trajectory file {str(path)!r}"
    if not path.is_file():
        raise DatasetError(f"{where} does not exist")
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except Exception as exc:  # zipfile / numpy raise a variety of errors on corrupt files
        raise DatasetError(f"{where} is not a readable .npz file: {exc}") from None
    for key in ("x", "u", "flow", "meta"):
        if key not in arrays:
            raise DatasetError(f"{where}: missing array {key!r} (has {sorted(arrays)})")
    try:
        meta = json.loads(str(arrays["meta"]))
    except ValueError as exc:
        raise DatasetError(f"{where}: 'meta' is not valid JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise DatasetError(f"{where}: 'meta' must be a JSON object")
    if meta.get("schema") != TRAJECTORY_SCHEMA:
        raise DatasetError(
            f"{where}: meta.schema is {meta.get('schema')!r}, expected {TRAJECTORY_SCHEMA!r}"
        )
    version = meta.get("schema_version")
    if version != TRAJECTORY_SCHEMA_VERSION:
        raise DatasetError(
            f"{where}: meta.schema_version is {version!r}, this version reads "
            f"{TRAJECTORY_SCHEMA_VERSION}"
        )
    for key in _META_KEYS:
        if key not in meta:
            raise DatasetError(f"{where}: meta is missing {key!r}")
    try:
        return Trajectory(
            x=arrays["x"],
            u=arrays["u"],
            flow=arrays["flow"],
            station_ids=tuple(meta["station_ids"]),
            meter_ids=tuple(meta["meter_ids"]),
            interval_s=meta["interval_s"],
            scenario=meta["scenario"],
            controller=meta["controller"],
            seed=meta["seed"],
            source=str(path),
            extra=meta.get("extra") or {},
            input_kind=meta.get("input_kind", "rate"),
        )
    except TypeError as exc:
        raise DatasetError(f"{where}: bad metadata: {exc}") from None


def _expand(paths: Iterable[str | Path]) -> list[Path]:
    files: list[Path] = []
    for raw in paths:
        path = Path(raw)
        if path.is_dir():
            found = sorted(path.rglob("*.npz"))
            if not found:
                raise DatasetError(f"directory {str(path)!r} contains no .npz trajectory files")
            files.extend(found)
        elif path.is_file():
            files.append(path)
        else:
            raise DatasetError(f"data path {str(path)!r} does not exist")
    unique = list(dict.fromkeys(p.resolve() for p in files))
    if not unique:
        raise DatasetError("no data paths given")
    return unique


def load_dataset(paths: str | Path | Iterable[str | Path]) -> Dataset:
    """Load trajectories from ``.npz`` files and directories into one dataset.

    Parameters
    ----------
    paths : path or iterable of paths
        Trajectory files, or directories searched recursively for ``*.npz`` (a
        ``rampnet compare`` results folder keeps them in ``trajectories/``). A file reached
        twice is read once.

    Returns
    -------
    Dataset
        One trajectory per file, in sorted path order.

    Raises
    ------
    DatasetError
        On a missing path, an empty directory, an unreadable file, or trajectories over
        different stations or meters.
    """
    if isinstance(paths, (str, Path)):
        paths = [paths]
    return Dataset(tuple(load_trajectory(p) for p in _expand(paths)))
