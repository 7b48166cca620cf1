"""When route files depart their vehicles, trips and flows, against a scenario's window."""

from __future__ import annotations

from pathlib import Path

import pytest

from rampnet.common.errors import ScenarioError
from rampnet.networks.demand_window import FLOW_DEFAULT_END_S, demand_span, window_warnings

ROUTES = """<routes>
    <vType id="car"/>
    <route id="r" edges="a b"/>
    <vehicle id="v" depart="120.5" route="r"><param key="k" value="1"/></vehicle>
    <trip id="t" depart="0:10:00" from="a" to="b"/>
    <trip id="waits" depart="triggered" from="a" to="b"/>
    <flow id="f" begin="300" end="2160" period="2" from="a" to="b"/>
    <flow id="n" begin="1000" number="11" period="10" from="a" to="b"/>
</routes>
"""


def test_vehicles_trips_and_flows_give_the_span(tmp_path: Path) -> None:
    path = tmp_path / "r.rou.xml"
    path.write_text(ROUTES)
    span = demand_span([path])
    assert (span.first_s, span.last_s, span.entries) == (120.5, 2160.0, 5)
    path.write_text(ROUTES.replace('end="2160" ', ""))  # SUMO's default end: 24 hours later
    assert demand_span([path]).last_s == 300 + FLOW_DEFAULT_END_S
    path.write_text(ROUTES.replace('end="2160"', 'end="900"'))  # then n: 11 at 10 s from 1000 s
    assert demand_span([path]).last_s == 1100.0


def test_a_window_outlasting_the_demand_is_named_with_its_numbers(tmp_path: Path) -> None:
    path = tmp_path / "r.rou.xml"
    path.write_text(ROUTES)
    span = demand_span([path])
    assert window_warnings(span, 360, 1800) == []
    (late,) = window_warnings(span, 1800, 3600)
    assert "last departure of the route files is at 2160 s" in late
    assert "from 1800 s (end of the burn-in) to 5400 s" in late
    (early,) = window_warnings(span, 60, 1800)
    assert "first departure of the route files is at 120.5 s, the burn-in ends at 60 s" in early
    path.write_text("<routes/>")
    (empty,) = window_warnings(demand_span([path]), 60, 1800)
    assert "no vehicles, trips or flows" in empty


def test_a_broken_route_file_is_named(tmp_path: Path) -> None:
    path = tmp_path / "r.rou.xml"
    path.write_text("<routes><flow")
    with pytest.raises(ScenarioError, match="r.rou.xml' is not valid XML"):
        demand_span([path])
