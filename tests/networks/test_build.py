"""Every bundled network builds, and its scenario file names only things its SUMO files have."""

from __future__ import annotations

import re

import pytest

from .conftest import SPECS, Built

CONTROL_KEYS = {
    "interval_s",
    "burn_in_s",
    "burn_in",
    "duration_s",
    "r_min_veh_h",
    "r_max_veh_h",
    "green_s",
    "target_occupancy_pct",
}


@pytest.mark.parametrize("spec", SPECS)
def test_scenario_schema(built, spec):
    b: Built = built[spec]
    toml = b.toml
    assert toml["name"] == spec
    assert isinstance(toml["description"], str) and toml["description"]
    sumo = toml["sumo"]
    assert set(sumo) == {"net", "routes", "additional", "step_length_s", "extra_args"}
    for name in [sumo["net"], *sumo["routes"], *sumo["additional"]]:
        assert (b.path.parent / name).is_file(), name
    assert sumo["step_length_s"] == 1.0
    assert isinstance(sumo["extra_args"], list)
    assert set(toml["control"]) == CONTROL_KEYS
    assert toml["control"]["interval_s"] == 120
    assert toml["control"]["burn_in"] == ("alinea" if spec == "glendale" else "dark")
    for station in toml["stations"]:
        assert set(station) == {"id", "loops"}
    keys = {"id", "tls", "lanes", "queue_edges", "station", "queue_limit_veh"}
    loops = {"queue_detector", "passage_detector"} if spec in QUEUE_LOOP_SPECS else set()
    for meter in toml["meters"]:
        assert set(meter) == keys | loops


#: The bundled scenarios whose meters declare queue loops.
QUEUE_LOOP_SPECS = ("single", "single:merge", "bottleneck")


@pytest.mark.parametrize("spec", SPECS)
def test_station_loops_exist_one_per_mainline_lane(built, spec):
    b: Built = built[spec]
    for station in b.toml["stations"]:
        lanes = []
        for loop in station["loops"]:
            assert loop in b.loops, loop
            lane_id, pos = b.loops[loop]
            lane = b.net.getLane(lane_id)
            assert 0.0 < pos < lane.getLength()
            lanes.append(lane)
        edges = {lane.getEdge() for lane in lanes}
        assert len(edges) == 1, station["id"]
        (edge,) = edges
        assert sorted(lane.getIndex() for lane in lanes) == list(range(edge.getLaneNumber()))
    listed = {loop for s in b.toml["stations"] for loop in s["loops"]}
    ramp_loops = {m[k] for m in b.toml["meters"] for k in ("queue_detector", "passage_detector")
                  if k in m}  # fmt: skip
    assert listed | ramp_loops == set(b.loops)
    assert not listed & ramp_loops


@pytest.mark.parametrize("spec", QUEUE_LOOP_SPECS)
def test_queue_loops_at_each_ramps_entrance_and_stop_line(built, spec):
    b: Built = built[spec]
    for meter in b.toml["meters"]:
        q_lane, q_pos = b.loops[meter["queue_detector"]]
        p_lane, p_pos = b.loops[meter["passage_detector"]]
        queue_edge = b.net.getLane(q_lane).getEdge().getID()
        # at the entrance of the ramp proper: its storage edge, just past its start
        assert queue_edge == meter["queue_edges"][-2] and 0.0 < q_pos < 10.0
        # on the stop-line lane, 1 m before the stop line
        assert p_lane in meter["lanes"]
        assert p_pos == pytest.approx(b.net.getLane(p_lane).getLength() - 1.0, abs=0.01)


@pytest.mark.parametrize("spec", SPECS)
def test_meters_name_existing_tls_lanes_edges_and_stations(built, spec):
    b: Built = built[spec]
    station_ids = [s["id"] for s in b.toml["stations"]]
    tls_ids = {tls.getID() for tls in b.net.getTrafficLights()}
    for meter in b.toml["meters"]:
        assert meter["tls"] in tls_ids
        assert meter["station"] in station_ids
        for lane in meter["lanes"]:
            assert b.net.getLane(lane).getEdge().getLaneNumber() == 1  # single-lane ramp
        storage = 0.0
        for edge_id in meter["queue_edges"]:
            assert b.net.hasEdge(edge_id), edge_id
            storage += b.net.getEdge(edge_id).getLength()
        # from bottleneck's nearest ramp (100 m shared arterial + 150 m + 50 m approach) to its
        # first (100 + 700 + 50 m)
        assert 200.0 <= storage <= 900.0
        assert 0 < meter["queue_limit_veh"] < storage / 7.5
        # The stop-line lane is the last queue edge's.
        assert meter["lanes"][0].rsplit("_", 1)[0] == meter["queue_edges"][-1]


@pytest.mark.parametrize("spec", SPECS)
def test_meter_tls_controls_the_ramp_links(built, spec):
    b: Built = built[spec]
    for meter in b.toml["meters"]:
        conns = b.net.getTLS(meter["tls"]).getConnections()
        incoming = {in_lane.getID() for in_lane, _out, _idx in conns}
        assert set(meter["lanes"]) <= incoming
        if spec == "single:merge":
            assert incoming - set(meter["lanes"]), "the merge signal also controls the mainline"
        else:
            assert incoming == set(meter["lanes"]), "a ramp signal controls only the ramp"


def test_single_ids(built):
    for spec in ("single", "single:merge"):
        toml = built[spec].toml
        assert [s["id"] for s in toml["stations"]] == ["S1"]
        assert toml["stations"][0]["loops"] == ["S1_0", "S1_1", "S1_2"]
        (meter,) = toml["meters"]
        assert meter["id"] == "M1" and meter["tls"] == "M1" and meter["station"] == "S1"
        assert meter["lanes"] == ["ramp_meter_0"]
        assert meter["queue_edges"] == ["ramp_in", "ramp_meter"]
        assert toml["control"]["burn_in_s"] == 360 and toml["control"]["duration_s"] == 1800


@pytest.mark.parametrize("spec", ["single", "single:merge", "corridor:3", "glendale", "bottleneck"])
def test_stations_sit_on_29_1_m_s_mainline(built, spec):
    b: Built = built[spec]
    for station in b.toml["stations"]:
        lane_id, _pos = b.loops[station["loops"][0]]
        edge = b.net.getLane(lane_id).getEdge()
        assert {round(lane.getSpeed(), 2) for lane in edge.getLanes()} == {29.1}


def test_glendale_ids_and_order(built):
    toml = built["glendale"].toml
    assert [s["id"] for s in toml["stations"]] == [
        "CA-134E #1",
        "CA-134E #2",
        "CA-134E #3",
        "I-5N #1",
        "I-5N #2",
        "CA-2S #1",
        "CA-2S #2",
        "CA-2S #3",
    ]
    assert [m["id"] for m in toml["meters"]] == [
        "CA-134E OR #1",
        "CA-134E OR #2",
        "CA-134E OR #3",
        "I-5N OR #2",
        "CA-2S OR #1",
        "CA-2S OR #2",
    ]
    assert [m["station"] for m in toml["meters"]] == [
        "CA-134E #1",
        "CA-134E #2",
        "CA-134E #3",
        "I-5N #2",
        "CA-2S #1",
        "CA-2S #2",
    ]
    for s in toml["stations"]:
        assert all(" " not in loop and "#" not in loop for loop in s["loops"])
        assert 4 <= len(s["loops"]) <= 7
    assert toml["control"]["burn_in_s"] == 1800 and toml["control"]["duration_s"] == 3600


def _mainline_positions(net, prefix: str) -> tuple[float, dict[str, float]]:
    """Length of freeway ``prefix`` and the distance of each of its nodes from its entry."""
    edges = [
        e
        for e in net.getEdges()
        if e.getID().startswith(f"{prefix}_") and e.getID()[len(prefix) + 1 :].isdigit()
    ]
    edges.sort(key=lambda e: int(e.getID()[len(prefix) + 1 :]))
    pos, at = 0.0, {}
    for edge in edges:
        at[edge.getFromNode().getID()] = pos
        pos += edge.getLength()
        at[edge.getToNode().getID()] = pos
    return pos, at


@pytest.mark.parametrize(
    ("key", "length", "ramps", "leave", "join"),
    [
        (
            "134E",
            8200.0,
            {1: 2600.0, 2: 4400.0, 3: 5600.0},
            ("134E_to_2S", 6300.0),
            ("5N_to_134E", 1700.0),
        ),
        (
            "2S",
            8400.0,
            {1: 2500.0, 2: 4500.0, 3: 6200.0},
            ("2S_to_5N", 6700.0),
            ("134E_to_2S", 2000.0),
        ),
        ("5N", 9500.0, {1: 5100.0, 2: 7000.0}, ("5N_to_134E", 7700.0), ("2S_to_5N", 2200.0)),
    ],
)
def test_glendale_geometry_matches_the_table(built, key, length, ramps, leave, join):
    net = built["glendale"].net
    total, at = _mainline_positions(net, key)
    assert total == pytest.approx(length, abs=1.0)
    for number, pos in ramps.items():
        merge = net.getEdge(f"ramp_{key}_{number}_merge").getToNode().getID()
        assert at[merge] == pytest.approx(pos, abs=1.0)
    assert at[net.getEdge(leave[0]).getFromNode().getID()] == pytest.approx(leave[1], abs=1.0)
    assert at[net.getEdge(join[0]).getToNode().getID()] == pytest.approx(join[1], abs=1.0)
    lanes = {net.getEdge(f"{key}_{k}").getLaneNumber() for k in range(3)}
    assert min(lanes) >= 4 and max(lanes) <= 7


def test_glendale_meters_and_unmetered_ramps(built):
    net = built["glendale"].net
    tls = {t.getID() for t in net.getTrafficLights()}
    assert tls == {
        "meter_134E_1",
        "meter_134E_2",
        "meter_134E_3",
        "meter_5N_2",
        "meter_2S_1",
        "meter_2S_2",
    }
    for ramp in ("ramp_2S_3", "ramp_5N_1"):
        assert net.hasEdge(f"{ramp}_in") and net.hasEdge(f"{ramp}_merge")
        assert net.getEdge(f"{ramp}_meter").getToNode().getType() != "traffic_light"
    off = [e.getID() for e in net.getEdges() if e.getID().startswith("off_")]
    assert sum(o.startswith("off_134E_") for o in off) == 3
    assert sum(o.startswith("off_2S_") for o in off) == 4
    assert sum(o.startswith("off_5N_") for o in off) == 4


def test_no_turning_speed_limits_inside_junctions(built):
    """Ramps, off-ramps and connectors join without a sharp kink that netconvert slows down."""
    import sumolib

    for spec in ("single", "glendale", "bottleneck"):
        b = built[spec]
        net = sumolib.net.readNet(str(b.path.parent / b.toml["sumo"]["net"]), withInternal=True)
        internal = [
            lane
            for e in net.getEdges(withInternal=True)
            if e.getFunction() == "internal"
            for lane in e.getLanes()
        ]
        # bottleneck's arterials (50 km/h) meet their ramps at ramp<i>_n0: the movement onto
        # the ramp goes straight on at the arterial's own limit (nothing throttles the ramp's
        # inflow); the arterial's through traffic turns right there, at netconvert's turning
        # speed (about 8 m/s: still thousands of veh/h for the arterial's 400)
        arterial = [lane for lane in internal if re.match(r":ramp\d_n0_", lane.getID())]
        assert (spec == "bottleneck") == bool(arterial)
        checked = 0
        for edge in net.getEdges():
            if not re.fullmatch(r"ramp\d_art", edge.getID()):
                continue
            for target, connections in edge.getOutgoing().items():
                for con in connections:
                    via = net.getLane(con.getViaLaneID())
                    if target.getID().endswith("_in"):
                        assert con.getDirection() == "s" and via.getSpeed() >= 13.8, via.getID()
                    else:
                        assert con.getDirection() == "r" and via.getSpeed() >= 7.0, via.getID()
                    checked += 1
        assert checked == (8 if spec == "bottleneck" else 0)  # 4 arterials, 2 movements each
        slow = [x.getID() for x in internal if x not in arterial and x.getSpeed() < 19.9]
        assert not slow, slow
