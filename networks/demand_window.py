"""When a scenario's demand departs, against its burn-in and analysis window.

A scenario whose route files stop sending vehicles before its analysis window ends measures an
emptying network, and one whose demand starts after the burn-in measures one that has not filled
yet; neither is an error SUMO would report. :func:`demand_span` reads the route files' vehicles,
trips and flows with the standard library's XML parser (flows depart from ``begin`` to ``end``,
vehicles and trips at ``depart``), and :func:`window_warnings` says where the window outlasts
the demand, with the numbers.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from rampnet.common.errors import ScenarioError

__all__ = ["DemandSpan", "demand_span", "window_warnings"]

#: SUMO's end of a flow that gives no ``end`` and no ``number`` (s): 24 hours.
FLOW_DEFAULT_END_S = 86400.0
_VEHICLES = ("vehicle", "trip")
_FLOWS = ("flow",)


@dataclass(frozen=True)
class DemandSpan:
    """When the vehicles, trips and flows of a scenario's route files depart.

    Attributes
    ----------
    first_s, last_s : float or None
        Earliest and latest departure time (s): a vehicle's or trip's ``depart``, a flow's
        ``begin`` and ``end``; None without any departure at a given time (``triggered``).
    entries : int
        Vehicles, trips and flows read.
    routes : tuple of Path
        The route files read.
    """

    first_s: float | None
    last_s: float | None
    entries: int
    routes: tuple[Path, ...]


def _time(value: str | None) -> float | None:
    """A SUMO time (s or [days:]hours:minutes:seconds); None for a word (``triggered``,
    ``now`` …) or nothing."""
    if value is None:
        return None
    from sumolib.miscutils import parseTime

    try:
        seconds = parseTime(value.strip())
    except ValueError:
        return None
    return None if seconds is None else float(seconds)


def _flow_end(el: ET.Element, begin: float) -> float | None:
    """A flow's last departure time (s): its ``end``, else what ``number`` vehicles at its
    ``period`` or ``vehsPerHour`` take, else SUMO's 24 hours."""
    if "end" in el.attrib:
        return _time(el.get("end"))
    number = el.get("number")
    period = _time(el.get("period"))
    per_hour = el.get("vehsPerHour")
    try:
        if number is not None and period is not None:
            return begin + (int(number) - 1) * period
        if number is not None and per_hour is not None and float(per_hour) > 0:
            return begin + (int(number) - 1) * 3600.0 / float(per_hour)
    except ValueError:
        return None
    return begin + FLOW_DEFAULT_END_S if number is None else None


def demand_span(routes: Sequence[Path]) -> DemandSpan:
    """The departure times of the vehicles, trips and flows of ``routes``.

    Parameters
    ----------
    routes : sequence of Path
        Route files.

    Returns
    -------
    DemandSpan

    Raises
    ------
    ScenarioError
        If a route file is not valid XML (naming it).
    """
    times: list[float] = []
    entries = 0
    for path in routes:
        try:
            for _, el in ET.iterparse(path, events=("end",)):
                if el.tag in _VEHICLES:
                    entries += 1
                    depart = _time(el.get("depart"))
                    times += [] if depart is None else [depart]
                elif el.tag in _FLOWS:
                    entries += 1
                    begin = _time(el.get("begin", "0"))
                    end = None if begin is None else _flow_end(el, begin)
                    times += [t for t in (begin, end) if t is not None]
                if el.tag in _VEHICLES + _FLOWS:
                    el.clear()
        except ET.ParseError as exc:
            raise ScenarioError(f"route file {str(path)!r} is not valid XML: {exc}") from exc
    return DemandSpan(min(times, default=None), max(times, default=None), entries,
                      tuple(routes))  # fmt: skip


def window_warnings(span: DemandSpan, burn_in_s: float, duration_s: float) -> list[str]:
    """What is wrong with the window ``[burn_in_s, burn_in_s + duration_s]`` for ``span``.

    Parameters
    ----------
    span : DemandSpan
    burn_in_s, duration_s : float
        The scenario's burn-in and analysis window (s).

    Returns
    -------
    list of str
        One line per finding: the demand ends before the window does, or starts after the
        burn-in, or the route files have no vehicles, trips or flows; empty when it fits.
    """
    end_s = burn_in_s + duration_s
    if not span.routes:
        return []
    if span.entries == 0:
        return [f"the route files declare no vehicles, trips or flows, so the window "
                f"{burn_in_s:g}-{end_s:g} s has no demand from them"]  # fmt: skip
    found = []
    if span.last_s is not None and span.last_s < end_s:
        found.append(
            f"the demand ends before the analysis window does: the last departure of the route "
            f"files is at {span.last_s:g} s, the window runs from {burn_in_s:g} s (end of the "
            f"burn-in) to {end_s:g} s; shorten it (--duration, --burn-in or [control]) or "
            f"extend the demand"
        )
    if span.first_s is not None and span.first_s > burn_in_s:
        found.append(
            f"the demand starts after the burn-in: the first departure of the route files is at "
            f"{span.first_s:g} s, the burn-in ends at {burn_in_s:g} s (the window runs to "
            f"{end_s:g} s)"
        )
    return found
