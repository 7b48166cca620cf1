"""What the plots need to know of the scenario and the models beside the time series."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from rampnet.common.errors import ConfigError
from rampnet.common.scenario import Scenario

__all__ = ["CriticalOccupancy", "PlotContext", "critical_from_model", "plot_context"]


@dataclass(frozen=True)
class CriticalOccupancy:
    """A station's critical occupancy as a model file estimated it.

    Attributes
    ----------
    critical_pct : float
        Occupancy (%) at the capacity of the fitted fundamental diagram, or the station's target
        when the file has no diagram for it.
    fd : mapping or None
        The triangular diagram (``critical_pct``, ``free_slope`` and ``congested_slope`` in
        veh/h per %, ``capacity_veh_h``), where the file has one.
    """

    critical_pct: float
    fd: Mapping[str, float] | None = None


@dataclass(frozen=True)
class PlotContext:
    """The scenario's side of the plots; every field optional (a plot leaves out what is absent).

    Attributes
    ----------
    r_min_veh_h, r_max_veh_h : float or None
        Rate bounds (veh/h).
    storage_veh : mapping of str to float
        Meter id -> vehicles its queue edges hold at a standstill.
    queue_limit_veh : mapping of str to float
        Meter id -> the scenario's ``queue_limit_veh`` (the ``+q`` override's and HERO's limit).
    freeways : tuple of tuple of str
        Station ids per freeway, in driving order.
    station_km : mapping of str to float
        Station id -> its distance along its freeway from the freeway's first station (km), for
        the space-time views' axis; empty when the network gives no positions.
    critical : mapping of str to mapping of str to CriticalOccupancy
        Controller label -> station id -> what its model file estimated.
    loop_storage_veh : mapping of str to float
        Meter id -> vehicles the stretch between its queue and passage loops holds at a
        standstill (meters with queue loops only; the scenario's ``jam_spacing_m``).
    """

    r_min_veh_h: float | None = None
    r_max_veh_h: float | None = None
    storage_veh: Mapping[str, float] = field(default_factory=dict)
    queue_limit_veh: Mapping[str, float] = field(default_factory=dict)
    freeways: tuple[tuple[str, ...], ...] = ()
    station_km: Mapping[str, float] = field(default_factory=dict)
    critical: Mapping[str, Mapping[str, CriticalOccupancy]] = field(default_factory=dict)
    loop_storage_veh: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if (self.r_min_veh_h is None) != (self.r_max_veh_h is None):
            raise ConfigError("plot context: give both rate bounds or neither")
        low, high = self.r_min_veh_h, self.r_max_veh_h
        if low is not None and high is not None and not low <= high:
            raise ConfigError(
                f"plot context: r_min_veh_h {self.r_min_veh_h} exceeds r_max_veh_h "
                f"{self.r_max_veh_h}"
            )


def critical_from_model(doc: Mapping[str, Any]) -> dict[str, CriticalOccupancy]:
    """Station id -> critical occupancy from a model file's saved ``targets`` ({} without).

    Parameters
    ----------
    doc : mapping
        A model file as parsed JSON (:mod:`rampnet.coordinator.identification.model_io`'s layout).
    """
    out: dict[str, CriticalOccupancy] = {}
    for target in doc.get("targets") or []:
        if not isinstance(target, Mapping) or not isinstance(target.get("station_id"), str):
            continue
        fd = target.get("fd") if isinstance(target.get("fd"), Mapping) else None
        value = fd.get("critical_pct") if fd else target.get("target_pct")
        if isinstance(value, int | float):
            out[target["station_id"]] = CriticalOccupancy(float(value), fd)
    return out


def plot_context(
    scenario: Scenario,
    critical: Mapping[str, Mapping[str, CriticalOccupancy]] | None = None,
) -> PlotContext:
    """The plot context of ``scenario``, its network measured by :mod:`rampnet.networks.geometry`.

    Parameters
    ----------
    scenario : Scenario
    critical : mapping, optional
        Controller label -> station id -> critical occupancy (see :func:`critical_from_model`).

    Raises
    ------
    ScenarioError, ConfigError
        The scenario's network cannot be read or does not hold its loops or queue edges.
    """
    from rampnet.networks.check import check_network
    from rampnet.networks.geometry import scenario_geometry
    from rampnet.plots.freeways import freeway_layout

    geometry = scenario_geometry(scenario)
    spacing = scenario.queue_estimate.jam_spacing_m
    loops = check_network(scenario).queue_loops if scenario.has_queue_loops else ()
    freeways, station_km = freeway_layout(scenario)
    ids = scenario.meter_ids
    return PlotContext(
        r_min_veh_h=float(scenario.control.r_min_veh_h),
        r_max_veh_h=float(scenario.control.r_max_veh_h),
        storage_veh=dict(zip(ids, map(float, geometry.storage_veh), strict=True)),
        queue_limit_veh={
            m.id: float(m.queue_limit_veh) for m in scenario.meters if m.queue_limit_veh is not None
        },  # fmt: skip
        freeways=freeways,
        station_km=station_km,
        critical=dict(critical or {}),
        loop_storage_veh={
            m.id: q.length_m / spacing
            for m, q in zip(scenario.meters, loops, strict=True)
            if q is not None
        }
        if loops
        else {},  # no queue loops declared: the queues are exact counts
    )
