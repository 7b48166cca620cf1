"""Time-of-day demand: a profile of mainline and on-ramp demand per period, applied to a design.

A :class:`DemandProfile` is a run of consecutive periods from 0 s, each with a duration (whole
seconds) and two factors: one on every mainline flow, one on every on-ramp flow. The profile
covers the whole run: :func:`apply_profile` makes the design's run (burn-in plus analysis
window) exactly the profile's length and splits every flow into one flow per period it is
active in, with the period's begin and end and the flow's rate times the factor of its class.

A flow's class comes from its origin edge (see :func:`ramp_origins`): a flow that enters on an
edge of the network's mainline road class (the highest edge priority of the design, the
freeways' ``<fw>_<k>`` / ``main_<k>`` edges) is a mainline flow, whatever its destination (so
the traffic from the mainline entry to an off-ramp or through a freeway-to-freeway connector
takes the mainline factor); a flow entering on any lower-priority edge (the on-ramps'
``ramp..._in`` edges, the arterial approaches ``ramp<i>_art`` of ``bottleneck``) is a ramp
flow. On the bundled networks no flow starts on an off-ramp or a connector.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from rampnet.common.checks import config_integer, config_nonnegative
from rampnet.common.errors import ConfigError

from .model import Control, Design, Flow

__all__ = ["DemandPeriod", "DemandProfile", "apply_profile", "ramp_origins", "split_flows"]


@dataclass(frozen=True)
class DemandPeriod:
    """One period of a demand profile.

    Parameters
    ----------
    duration_s : int
        Length of the period (s), a whole number > 0.
    mainline : float
        Factor (>= 0, finite) on the rate of every mainline flow over the period.
    ramps : float
        Factor (>= 0, finite) on the rate of every on-ramp flow over the period.

    Raises
    ------
    ConfigError
        If a value is out of range (the message names the field and the value).
    """

    duration_s: int
    mainline: float = 1.0
    ramps: float = 1.0

    def __post_init__(self) -> None:
        config_integer("DemandPeriod", "duration_s", self.duration_s, low=1)
        config_nonnegative("DemandPeriod", "mainline", self.mainline)
        config_nonnegative("DemandPeriod", "ramps", self.ramps)


@dataclass(frozen=True)
class DemandProfile:
    """Consecutive demand periods from 0 s to the end of the run.

    Parameters
    ----------
    periods : tuple of DemandPeriod
        At least one period; period ``k`` starts where period ``k - 1`` ends.

    Raises
    ------
    ConfigError
        If ``periods`` is empty, not a tuple, or holds something other than a
        :class:`DemandPeriod`.
    """

    periods: tuple[DemandPeriod, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.periods, tuple) or not self.periods:
            raise ConfigError(
                f"DemandProfile.periods must be a non-empty tuple of DemandPeriod, "
                f"got {self.periods!r}"
            )
        for k, period in enumerate(self.periods):
            if not isinstance(period, DemandPeriod):
                raise ConfigError(
                    f"DemandProfile.periods[{k}] must be a DemandPeriod, got {period!r}"
                )

    @classmethod
    def from_rows(cls, rows: tuple[tuple[int, float, float], ...]) -> DemandProfile:
        """A profile from ``(duration_s, mainline, ramps)`` rows.

        Raises
        ------
        ConfigError
            If a row is malformed or out of range; the message names the row
            (``periods[k]``), the field and the value.
        """
        periods = []
        for k, row in enumerate(rows):
            if not isinstance(row, tuple) or len(row) != 3:
                raise ConfigError(
                    f"DemandProfile.periods[{k}] must be (duration_s, mainline, ramps), got {row!r}"
                )
            try:
                periods.append(DemandPeriod(*row))
            except ConfigError as exc:
                raise ConfigError(f"DemandProfile.periods[{k}]: {exc}") from exc
        return cls(tuple(periods))

    @property
    def total_s(self) -> int:
        """Length of the profile (s): the sum of the periods' durations."""
        return sum(p.duration_s for p in self.periods)

    @property
    def bounds_s(self) -> tuple[tuple[int, int], ...]:
        """Begin and end (s) of each period, in order."""
        out = []
        begin = 0
        for period in self.periods:
            out.append((begin, begin + period.duration_s))
            begin += period.duration_s
        return tuple(out)


def ramp_origins(design: Design) -> frozenset[str]:
    """The edges of ``design`` whose flows take the profile's ``ramps`` factor.

    Every edge below the highest edge priority of the network (the mainline road class): on-ramp
    edges, arterials, connectors and off-ramps.

    Parameters
    ----------
    design : Design
        A network design.

    Returns
    -------
    frozenset of str
        Edge ids.
    """
    edges = design.net.edges
    if not edges:
        return frozenset()
    top = max(e.priority for e in edges)
    return frozenset(e.id for e in edges if e.priority < top)


def split_flows(
    flows: tuple[Flow, ...], profile: DemandProfile, ramps: frozenset[str]
) -> tuple[Flow, ...]:
    """Every flow split into one flow per profile period it is active in.

    Parameters
    ----------
    flows : tuple of Flow
        The constant-rate flows (veh/h), each active over ``[begin_s, end_s)`` (``end_s`` None:
        to the end of the profile).
    profile : DemandProfile
        The factors per period; it covers the whole run.
    ramps : frozenset of str
        Origin edges of the on-ramp flows (see :func:`ramp_origins`); any other origin is
        mainline.

    Returns
    -------
    tuple of Flow
        Flow ``<id>_p<k>`` for period ``k``: begin and end (s) the overlap of the flow's and the
        period's intervals, rate (veh/h) the flow's times the period's factor of its class.
        Periods where the flow is inactive or its factor is 0 give no flow. Order: by period,
        then the input order.

    Raises
    ------
    ConfigError
        If a flow begins before 0 s or ends after the end of the profile (it would not be
        covered), or begins at or after its end.
    """
    total = profile.total_s
    for flow in flows:
        end = total if flow.end_s is None else flow.end_s
        if flow.begin_s < 0 or end > total or end <= flow.begin_s:
            raise ConfigError(
                f"flow {flow.id!r} runs over [{flow.begin_s:g}, {end:g}) s, which the demand "
                f"profile (0 to {total} s) does not cover"
            )
    out = []
    for k, (period, (p_begin, p_end)) in enumerate(
        zip(profile.periods, profile.bounds_s, strict=True)
    ):
        for flow in flows:
            factor = period.ramps if flow.from_edge in ramps else period.mainline
            begin = max(float(p_begin), flow.begin_s)
            end = min(float(p_end), total if flow.end_s is None else flow.end_s)
            if factor == 0 or end <= begin:
                continue
            out.append(
                dataclasses.replace(
                    flow,
                    id=f"{flow.id}_p{k}",
                    veh_per_h=flow.veh_per_h * factor,
                    begin_s=begin,
                    end_s=end,
                )
            )
    return tuple(out)


def apply_profile(
    design: Design,
    profile: DemandProfile,
    *,
    burn_in_s: int | None = None,
    name: str | None = None,
    description: str | None = None,
) -> Design:
    """``design`` with its demand following ``profile`` over a run of the profile's length.

    Parameters
    ----------
    design : Design
        A design with constant-rate flows (veh/h).
    profile : DemandProfile
        Factors per period on mainline and on-ramp flows (classes by :func:`ramp_origins`).
    burn_in_s : int, optional
        Burn-in (s) of the new run; the design's own by default. The analysis window is the
        rest of the profile: ``profile.total_s - burn_in_s``.
    name, description : str, optional
        The new design's scenario name and description; the design's own by default.

    Returns
    -------
    Design
        The design with :func:`split_flows`'s flows and ``control`` burn-in and duration (s)
        adding up to ``profile.total_s``.

    Raises
    ------
    ConfigError
        If ``burn_in_s`` is negative or leaves no analysis window, a flow's origin edge is not in
        the network, or a flow is not covered by the profile.
    """
    burn = design.control.burn_in_s if burn_in_s is None else burn_in_s
    config_integer("apply_profile", "burn_in_s", burn, low=0)
    if burn >= profile.total_s:
        raise ConfigError(
            f"apply_profile: burn_in_s = {burn} s leaves no analysis window in a demand profile "
            f"of {profile.total_s} s"
        )
    edges = {e.id for e in design.net.edges}
    for flow in design.flows:
        if flow.from_edge not in edges:
            raise ConfigError(
                f"flow {flow.id!r}: origin edge {flow.from_edge!r} is not in the network"
            )
    control: Control = dataclasses.replace(
        design.control, burn_in_s=burn, duration_s=profile.total_s - burn
    )
    return dataclasses.replace(
        design,
        name=design.name if name is None else name,
        description=design.description if description is None else description,
        flows=split_flows(design.flows, profile, ramp_origins(design)),
        control=control,
    )
