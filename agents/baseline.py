"""A baseline for residual control: one local law per meter, stepped on plain arrays.

A residual policy (``rampnet.sim.actions.ResidualActions``, ``action = "residual"`` of the
ParallelEnv) adds its action to the rate these laws set. :func:`alinea_baseline` builds ALINEA per
meter exactly as the in-process ``alinea`` controller does
(:meth:`rampnet.agents.law_spec.LawSpec.build_all` with the same per-station targets), so a zero
residual is ALINEA, rate for rate.

Pure Python over NumPy arrays (no ``sim`` import): the caller passes each meter's station
readings and the rates applied last.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rampnet.agents.law_spec import LawSpec
from rampnet.agents.laws import ControlLaw, LocalMeasurement
from rampnet.common.errors import ConfigError, MeasurementError
from rampnet.common.scenario import Scenario

__all__ = ["LocalLawBaseline", "alinea_baseline"]


class LocalLawBaseline:
    """One local law per meter, in scenario order (satisfies ``rampnet.sim.actions.BaselineLaws``).

    Parameters
    ----------
    laws : sequence of ControlLaw
        The laws, one per meter; they are used (and reset) in place.

    Raises
    ------
    ConfigError
        If ``laws`` is empty or holds something that is not a :class:`ControlLaw`.
    """

    def __init__(self, laws: Sequence[ControlLaw]) -> None:
        if not laws or not all(isinstance(law, ControlLaw) for law in laws):
            raise ConfigError(f"a baseline needs one ControlLaw per meter, got {laws!r}")
        self.laws = list(laws)

    def __len__(self) -> int:
        return len(self.laws)

    def reset(self) -> None:
        """Reset every law (start of an episode)."""
        for law in self.laws:
            law.reset()

    def decide(
        self,
        occupancy_pct: np.ndarray,
        flow_veh_h: np.ndarray,
        queue_veh: np.ndarray,
        last_applied_veh_h: np.ndarray,
    ) -> tuple[np.ndarray, tuple[str | None, ...]]:
        """Every law's rate for the next interval and its note.

        Parameters
        ----------
        occupancy_pct, flow_veh_h : ndarray, shape (m,)
            Occupancy (%) and flow (veh/h) of the station each meter reads.
        queue_veh : ndarray, shape (m,)
            Vehicles on each meter's queue edges (veh).
        last_applied_veh_h : ndarray, shape (m,)
            Rates applied in the interval just measured (veh/h).

        Returns
        -------
        rates : ndarray, shape (m,)
            Rates in [r_min, r_max] (veh/h).
        notes : tuple of (str or None), shape (m,)
            Each law's note (a held rate on a bad reading), None on an ordinary step.

        Raises
        ------
        MeasurementError
            If an array does not have one value per law.
        RateOutOfRangeError
            If a last applied rate is not finite or outside the bounds (a caller bug).
        """
        columns = [np.asarray(v, dtype=float) for v in
                   (occupancy_pct, flow_veh_h, queue_veh, last_applied_veh_h)]  # fmt: skip
        m = len(self.laws)
        if any(c.shape != (m,) for c in columns):
            raise MeasurementError(
                f"a baseline of {m} laws needs arrays of shape ({m},), got "
                f"{[c.shape for c in columns]}"
            )
        occ, flow, queue, last = columns
        rates = np.empty(m)
        notes: list[str | None] = []
        for i, law in enumerate(self.laws):
            local = LocalMeasurement(float(occ[i]), float(flow[i]), float(queue[i]))
            decision = law.decide(local, float(last[i]))
            rates[i] = decision.rate_veh_h
            notes.append(decision.note)
        return rates, tuple(notes)


def alinea_baseline(
    scenario: Scenario, station_targets_pct: Sequence[float] | np.ndarray | None = None
) -> LocalLawBaseline:
    """ALINEA at every meter of ``scenario``, as the in-process ``alinea`` controller builds it.

    Parameters
    ----------
    scenario : Scenario
        Rate bounds and ô (``target_occupancy_pct``) from its control settings; K_R = 70
        veh/h/% (:class:`rampnet.agents.laws.AlineaParams`).
    station_targets_pct : array_like of shape (n,), optional
        Per-station targets (%), each law regulating its station to its entry; required under
        ``target = "auto"`` (``rampnet.coordinator.identification.model_io.station_targets``).

    Returns
    -------
    LocalLawBaseline

    Raises
    ------
    ConfigError
        Under ``target = "auto"`` without targets, or targets of the wrong shape.
    """
    n = len(scenario.stations)
    if station_targets_pct is None:
        if scenario.control.target == "auto":
            raise ConfigError(
                f'the ALINEA baseline on scenario {scenario.name!r} (target = "auto") needs the '
                f"per-station targets (station_targets_pct), e.g. from model_io.station_targets"
            )
    elif np.shape(station_targets_pct) != (n,):
        raise ConfigError(
            f"station_targets_pct must have shape ({n},) (stations), got "
            f"{np.shape(station_targets_pct)}"
        )
    return LocalLawBaseline(LawSpec("alinea").build_all(scenario, station_targets_pct))
