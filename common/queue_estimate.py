"""Settings of the detector queue estimator, the ``[queue_estimate]`` table of a scenario file.

The estimator itself (:mod:`rampnet.sim.queue_estimate`) runs in the world for every meter that
declares a ``queue_detector`` and a ``passage_detector``; these are its noise settings and the
numbers it turns an occupancy into vehicles with. Every entry is optional::

    [queue_estimate]
    count_error_share = 0.02     # sd of a loop's count error, share of the vehicles counted
    count_error_floor_veh = 0.5  # sd of the count balance's error per interval (veh)
    occupancy_sd_veh = 1.0       # sd of the occupancy measurement of the ramp's vehicles (veh),
    occupancy_sd_share = 0.1     # plus this share of the vehicles it measures
    vehicle_length_m = 5.0       # effective vehicle length: vehicle + loop (m)
    jam_spacing_m = 8.0          # space a standing vehicle takes in a ramp's queue (m)
    queue_occupancy_pct = 50.0   # entrance occupancy from which the queue covers the loop (%)
    unused_greens = 2            # greens a meter offered and no vehicle took, at least this
    unused_green_share = 0.25    # and this share of its greens: its queue ran out
    free_passage_speed_m_s = 8.0 # a dark meter's passing speed above which nothing queues (m/s)
"""

from __future__ import annotations

from dataclasses import dataclass

from rampnet.common.checks import config_integer, config_nonnegative, config_positive
from rampnet.common.errors import ScenarioError

__all__ = ["QueueEstimateSettings"]

_WHERE = "[queue_estimate]"


@dataclass(frozen=True)
class QueueEstimateSettings:
    """How the world estimates a ramp's queue from its two loops.

    Attributes
    ----------
    count_error_share : float
        Standard deviation of a loop's miscount as a share of the vehicles it counted over an
        interval (the process noise grows with the traffic counted), >= 0.
    count_error_floor_veh : float
        Standard deviation (veh) added to the count balance every interval whatever the counts
        (vehicles between a loop and the edge's end, timing at the interval's bounds), > 0.
    occupancy_sd_veh, occupancy_sd_share : float
        Standard deviation of the vehicles y the entrance loop's occupancy implies:
        ``occupancy_sd_veh + occupancy_sd_share * y`` (veh; > 0 and >= 0).
    vehicle_length_m : float
        Effective vehicle length (m), the vehicle's plus the loop's (SUMO's E1 loop is a point;
        its default car is 5 m): a loop at occupancy o (%) in traffic of uniform density sees
        ``L o / (100 vehicle_length_m)`` vehicles on L metres of lane, > 0.
    jam_spacing_m : float
        Space one standing vehicle takes in a ramp's queue (m): SUMO's default car is 5 m
        with a 2.5 m gap to its leader, and its queues behind a meter stand a little looser
        (a full ``bottleneck`` ramp 4, 191 m between its loops, holds 23-24 vehicles: 8 m
        each). The storage between the loops is their distance over it. Not below
        ``vehicle_length_m``.
    queue_occupancy_pct : float
        Entrance-loop occupancy (%) from which the queue is taken to cover the loop for most
        of the interval, so that the occupancy measures the ramp's vehicles in both
        directions; in (0, 100). Below it a queue that reached the loop only for part of the
        interval reads low.
    unused_greens : int
        Greens a meter offered in an interval beyond the vehicles that passed it, from which
        its queue is taken to have run out (the occupancy then measures the ramp's vehicles in
        both directions too), >= 1.
    unused_green_share : float
        ... and at least this share of the greens offered, in [0, 1): at short cycles a
        queued vehicle misses a green now and then (SUMO's bottleneck cars, 1.5 m/s², miss
        2 in 37 greens at 1100 veh/h behind a queue of 14).
    free_passage_speed_m_s : float
        For a dark meter (no greens counted): mean speed (m/s) of the vehicles passing its loop
        above which nothing is taken to queue on the ramp, > 0.

    Raises
    ------
    ScenarioError
        A value out of range (the message names it and its value).
    """

    count_error_share: float = 0.02
    count_error_floor_veh: float = 0.5
    occupancy_sd_veh: float = 1.0
    occupancy_sd_share: float = 0.1
    vehicle_length_m: float = 5.0
    jam_spacing_m: float = 8.0
    queue_occupancy_pct: float = 50.0
    unused_greens: int = 2
    unused_green_share: float = 0.25
    free_passage_speed_m_s: float = 8.0

    def __post_init__(self) -> None:
        for name in ("count_error_share", "occupancy_sd_share", "unused_green_share"):
            config_nonnegative(_WHERE, name, getattr(self, name), error=ScenarioError)
        for name in ("count_error_floor_veh", "occupancy_sd_veh", "vehicle_length_m",
                     "jam_spacing_m", "queue_occupancy_pct", "free_passage_speed_m_s"):  # fmt: skip
            config_positive(_WHERE, name, getattr(self, name), error=ScenarioError)
        config_integer(_WHERE, "unused_greens", self.unused_greens, low=1, error=ScenarioError)
        if self.queue_occupancy_pct >= 100.0:
            raise ScenarioError(
                f"{_WHERE}.queue_occupancy_pct must be below 100 %, got "
                f"{self.queue_occupancy_pct!r}"
            )
        if self.unused_green_share >= 1.0:
            raise ScenarioError(
                f"{_WHERE}.unused_green_share must be below 1, got {self.unused_green_share!r}"
            )
        if self.jam_spacing_m < self.vehicle_length_m:
            raise ScenarioError(
                f"{_WHERE}.jam_spacing_m = {self.jam_spacing_m!r} m is shorter than "
                f"vehicle_length_m = {self.vehicle_length_m!r} m"
            )
