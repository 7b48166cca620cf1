"""metro:GxK: the metropolitan grid's generator, its sizes and ids, and SUMO running it."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from rampnet import networks
from rampnet.common.errors import ConfigError
from rampnet.networks import metro
from rampnet.networks.check import check_network
from rampnet.networks.freeway import STATION_OFFSET_M

from .conftest import load

METRO_PROBE = Path(__file__).with_name("metro_probe.py")
_ID = re.compile(r"(EB|WB|NB|SB)([1-9][0-9]*)_([1-9][0-9]*)")


def metro_probe(scenario: Path, end_s: int, timeout: float = 900.0) -> dict:
    """Run tests/networks/metro_probe.py on ``scenario`` for ``end_s`` simulated seconds."""
    proc = subprocess.run(
        [sys.executable, str(METRO_PROBE), str(scenario), "--end", str(end_s)],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.mark.parametrize(
    ("size", "freeways", "interchanges", "meters", "length_m"),
    [
        (metro.NAMED_SIZES["small"], 8, 4, 24, 7600.0),
        (metro.NAMED_SIZES["large"], 16, 16, 960, 79200.0),
        (metro.MetroSize(3, 2), 12, 9, 12 * 4 * 2, 2 * 3600.0 + 2 * 4000.0),
    ],
)
def test_size_arithmetic(size, freeways, interchanges, meters, length_m):
    assert size.freeways == freeways == len(metro.freeway_names(size))
    assert size.interchanges == interchanges == len(metro.interchanges(size))
    assert size.connectors == 4 * interchanges
    assert size.meters == meters
    assert size.freeway_length_m == pytest.approx(length_m)


def test_the_large_size_has_about_a_thousand_meters():
    assert metro.parse_size("") == metro.NAMED_SIZES["large"] == metro.parse_size("4x12")
    assert 900 <= metro.NAMED_SIZES["large"].meters <= 1100


@pytest.mark.parametrize("size", [metro.MetroSize(2, 1), metro.MetroSize(3, 2)])
def test_design_ids_are_unique_and_say_where_they_are(size):
    d = metro.design(size)
    assert d.name == size.spec
    names = metro.freeway_names(size)
    per_freeway = Counter()
    for meter, station in zip(d.meters, d.stations, strict=True):
        m = _ID.fullmatch(meter.id.removeprefix("M_"))
        assert meter.id.startswith("M_") and m is not None, meter.id
        fw, i = f"{m.group(1)}{m.group(2)}", int(m.group(3))
        assert fw in names and 1 <= i <= size.ramps_per_freeway
        per_freeway[fw] += 1
        assert meter.tls == meter.id
        assert meter.station == station.id == f"S_{fw}_{i}"
        assert station.loops == tuple(f"S_{fw}_{i}_{lane}" for lane in range(3))
        assert meter.lanes == (f"R_{fw}_{i}_meter_0",)
        assert meter.queue_edges == (f"R_{fw}_{i}_in", f"R_{fw}_{i}_meter")
    assert per_freeway == {fw: size.ramps_per_freeway for fw in names}
    for ids in (
        [m.id for m in d.meters],
        [s.id for s in d.stations],
        [lp.id for lp in d.loops],
        [e.id for e in d.net.edges],
        [n.id for n in d.net.nodes],
        [f.id for f in d.flows],
    ):
        assert len(ids) == len(set(ids))
    connectors = sorted(e.id for e in d.net.edges if e.id.startswith("C_"))
    expected = sorted(c for ic in metro.interchanges(size) for c, _, _ in ic.connectors)
    assert connectors == expected and len(connectors) == size.connectors
    offs = [e.id for e in d.net.edges if e.id.startswith("O_")]
    assert len(offs) == size.meters


def test_demand_stays_in_the_meters_range_and_crosses_every_interchange():
    size = metro.NAMED_SIZES["large"]
    d = metro.design(size)
    ramp_total = Counter()
    for flow in d.flows:
        origin = flow.id.partition("__")[0]
        if origin.startswith("R_"):
            ramp_total[origin] += flow.veh_per_h
    assert len(ramp_total) == size.meters
    r_min, r_max = d.control.r_min_veh_h, d.control.r_max_veh_h
    assert all(r_min <= v < r_max for v in ramp_total.values())
    low, high = metro.RAMP_MIN_VEH_H, metro.RAMP_MAX_VEH_H
    levels = [round(low + step * (high - low) / 3) for step in range(4)]
    assert sorted({round(v) for v in ramp_total.values()}) == levels
    assert Counter(round(v) for v in ramp_total.values())[levels[-1]] >= size.meters // 4
    # Every connector is on the fastest path of some flows, and a busy one: with K >= DEST_SPAN
    # each carries TURN_SHARE of the load crossing (about 1000 veh/h).
    edges = {e.id: e for e in d.net.edges}
    via: Counter[str] = Counter()
    for flow in d.flows:
        src, dst = flow.from_edge, flow.to_edge
        a = src.removeprefix("R_").rsplit("_", 2)[0] if src.startswith("R_") else src.split("_")[0]
        b = dst.split("_")[1] if dst.startswith("O_") else dst.split("_")[0]
        if a != b:
            via[f"C_{a}_{b}"] += flow.veh_per_h
    assert set(via) == {e for e in edges if e.startswith("C_")}
    through = (low + high) / 2 * (metro.DEST_SPAN - 1) / 2
    assert all(
        0.8 * metro.TURN_SHARE * through <= v <= 1.2 * metro.TURN_SHARE * through
        for v in via.values()
    ), via
    entries = Counter()
    for flow in d.flows:
        if not flow.from_edge.startswith("R_"):
            entries[flow.from_edge] += flow.veh_per_h
    assert len(entries) == size.freeways
    assert all(v == pytest.approx(metro.ENTRY_VEH_H) for v in entries.values())


def _downstream_distance(net, merge_edge: str, loop_lane: str, loop_pos: float) -> float:
    """Metres from the end of ``merge_edge`` along the mainline to a loop (follows the edge
    with the most lanes at every node), or infinity if the loop is not reached in 3 edges."""
    edge = net.getEdge(merge_edge)
    target = net.getLane(loop_lane).getEdge()
    out = [e for e in edge.getToNode().getOutgoing()]
    edge = max(out, key=lambda e: e.getLaneNumber())
    dist = 0.0
    for _ in range(3):
        if edge == target:
            return dist + loop_pos
        dist += edge.getLength()
        edge = max(edge.getToNode().getOutgoing(), key=lambda e: e.getLaneNumber())
    return float("inf")


def _check_built(path: Path, size: metro.MetroSize) -> None:
    b = load(path)
    toml = b.toml
    assert toml["name"] == size.spec
    assert len(toml["meters"]) == len(toml["stations"]) == size.meters
    assert len(b.loops) == 3 * size.meters
    assert len(b.net.getTrafficLights()) == size.meters
    stations = {s["id"]: s for s in toml["stations"]}
    for m in toml["meters"]:
        fw, i = m["id"].removeprefix("M_").rsplit("_", 1)
        conns = b.net.getTLS(m["tls"]).getConnections()
        assert {c[0].getID() for c in conns} == set(m["lanes"])  # the light is the ramp's only
        station = stations[m["station"]]
        for lid in station["loops"]:
            lane, pos = b.loops[lid]
            assert lane.startswith(f"{fw}_")  # a mainline lane of the meter's freeway
            merge = f"R_{fw}_{i}_merge"
            assert b.net.getEdge(merge).getToNode().getID().startswith(f"{fw}_n")
            assert _downstream_distance(b.net, merge, lane, pos) == pytest.approx(
                STATION_OFFSET_M, abs=0.5
            )
    for ic in metro.interchanges(size):
        for conn, a, bb in ic.connectors:
            edge = b.net.getEdge(conn)
            assert {e.getID().split("_")[0] for e in edge.getFromNode().getIncoming()} == {a}
            assert {e.getID().split("_")[0] for e in edge.getToNode().getOutgoing()} == {bb}
            assert 400.0 < edge.getLength() < 800.0
    scenario = networks.load_scenario(path)
    index = check_network(scenario)
    assert len(index.meters) == size.meters
    assert all(links.ramp_links for links in index.meters)


def test_small_builds_and_passes_check_network(cache):
    path = networks.resolve("metro:small")
    assert path.parent.name.startswith("metro_2x1-")
    _check_built(path, metro.NAMED_SIZES["small"])
    assert networks.resolve("metro:2x1") == path  # the alias is the same network


def test_small_runs_in_sumo_with_traffic_through_every_interchange(cache):
    size = metro.NAMED_SIZES["small"]
    out = metro_probe(networks.resolve("metro:small"), 600)
    per_connector = out["connector_vehicles"]
    assert len(per_connector) == size.connectors
    # Each freeway's first crossing takes a fifth of its through load (about 1000 veh/h); the
    # second the turns of one block's traffic only (K = 1: about 150-300 veh/h).
    assert all(n >= 5 for n in per_connector.values()), per_connector
    assert sum(n >= 80 for n in per_connector.values()) >= size.connectors // 2
    assert out["arrived"] > 5000
    assert out["arrived_across"] > 500  # trips that left one freeway for another
    assert out["vehicles"] > 1000 and out["pending"] < 500
    occ = out["occupancy"]
    assert len(occ) == size.meters and all(0.0 < v < 60.0 for v in occ.values())


@pytest.mark.parametrize(
    "spec",
    [
        "metro:0x1",
        "metro:6x1",
        "metro:2x0",
        "metro:2x16",
        "metro:2x",
        "metro:x3",
        "metro:4X12",
        "metro:big",
        "metro:",
        "metro:-1x2",
        "metro:4x12x1",
    ],
)
def test_bad_metro_specs_name_the_spec_and_the_range(spec, cache):
    with pytest.raises(ConfigError) as info:
        networks.resolve(spec)
    text = str(info.value)
    assert repr(spec) in text
    assert f"1 <= G <= {metro.MAX_CORRIDORS}" in text
    assert f"1 <= K <= {metro.MAX_RAMPS_PER_BLOCK}" in text
    assert not (cache / "networks").exists() or not any((cache / "networks").iterdir())


def test_size_rejects_bad_values():
    with pytest.raises(ConfigError, match="1 <= G <= 5"):
        metro.MetroSize(0, 3)
    with pytest.raises(ConfigError, match="integers"):
        metro.MetroSize(2.0, 3)  # type: ignore[arg-type]


@pytest.mark.slow
def test_large_builds_loads_and_runs_in_sumo(cache):
    size = metro.NAMED_SIZES["large"]
    path = networks.resolve("metro")
    assert networks.resolve("metro:large") == path == networks.resolve("metro:4x12")
    _check_built(path, size)
    out = metro_probe(path, 300, timeout=1800.0)
    assert len(out["connector_vehicles"]) == size.connectors
    assert out["vehicles"] > 20000
    assert out["arrived_across"] > 0
    assert sum(out["connector_vehicles"].values()) > 0
