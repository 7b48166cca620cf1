"""Neighbourhoods along the network: from adjacency lists and from a SUMO network."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rampnet.common.errors import ConfigError
from rampnet.coordinator.identification.topology import Topology, topology_from_scenario


def test_chain_neighbourhoods() -> None:
    topo = Topology.chain(["S1", "S2", "S3", "S4", "S5"])
    assert topo.meter_ids == ("M1", "M2", "M3", "M4", "M5")
    hops = topo.hops()
    assert hops[0, 4] == 4 and np.isinf(hops[4, 0])
    hood = topo.neighbourhood(1)
    assert hood.stations[2].tolist() == [False, True, True, True, False]
    assert hood.meters[2].tolist() == [False, True, True, True, False]
    assert hood.variables(0).tolist() == [0, 1, 5, 6]
    zero = topo.neighbourhood(0)
    assert np.array_equal(zero.stations, np.eye(5, dtype=bool))
    assert np.array_equal(zero.meters, np.eye(5, dtype=bool))
    assert topo.neighbourhood(10).stations.all()


def test_reordered_subset_and_errors() -> None:
    topo = Topology.chain(["S1", "S2", "S3"], ["M1", "M3"])
    assert topo.meter_stations == {"M1": ("S1",), "M3": ("S2",)}
    hood = topo.neighbourhood(1, ["S3", "S1", "S2"], ["M3", "M1"])
    assert hood.stations[0].tolist() == [True, False, True]  # S3: itself and S2
    assert hood.meters[0].tolist() == [True, False]  # M3 feeds S2 (1 hop), M1 feeds S1 (2)
    with pytest.raises(ConfigError, match=r"no station\(s\) \['S9'\]"):
        topo.neighbourhood(1, ["S9"])
    with pytest.raises(ConfigError, match="integer >= 0"):
        topo.neighbourhood(-1)
    with pytest.raises(ConfigError, match="unknown downstream station"):
        Topology.from_adjacency(["S1"], ["M1"], {"S1": ["S2"]}, {"M1": "S1"})
    with pytest.raises(ConfigError, match="attached to no station"):
        Topology.from_adjacency(["S1"], ["M1"], {}, {})


def test_diverge_and_merge_from_adjacency() -> None:
    # S1 -> S2 -> {S3, S4}; S3 and S4 both -> S5 (a merge)
    topo = Topology.from_adjacency(
        ["S1", "S2", "S3", "S4", "S5"],
        ["M1", "M5"],
        {"S1": ["S2"], "S2": ["S3", "S4"], "S3": ["S5"], "S4": ["S5"]},
        {"M1": "S1", "M5": ["S5"]},
    )
    hood = topo.neighbourhood(1)
    assert hood.stations[1].tolist() == [True, True, True, True, False]
    assert hood.stations[2].tolist() == [False, True, True, False, True]  # S3 and S4 not close
    assert topo.hops()[0, 4] == 3


_NODES = """<nodes>
  <node id="n0" x="0" y="0"/><node id="n1" x="500" y="0"/><node id="n2" x="1000" y="0"/>
  <node id="n3" x="1500" y="0"/><node id="n4" x="2000" y="0"/><node id="o" x="1700" y="300"/>
  <node id="r1" x="300" y="-200"/><node id="r2" x="800" y="-200"/>
</nodes>
"""
_EDGES = """<edges>
  <edge id="m0" from="n0" to="n1" numLanes="2" speed="30"/>
  <edge id="m1" from="n1" to="n2" numLanes="2" speed="30"/>
  <edge id="m2" from="n2" to="n3" numLanes="2" speed="30"/>
  <edge id="m3" from="n3" to="n4" numLanes="2" speed="30"/>
  <edge id="off" from="n3" to="o" numLanes="1" speed="20"/>
  <edge id="ramp1" from="r1" to="n1" numLanes="1" speed="20"/>
  <edge id="ramp2" from="r2" to="n2" numLanes="1" speed="20"/>
</edges>
"""
_LOOPS = [
    ("S0_0", "m0_0"),
    ("S1_0", "m1_0"),
    ("S1_1", "m1_1"),
    ("S2_0", "m2_0"),
    ("S3_0", "m3_0"),
    ("S4_0", "off_0"),
]
_SCENARIO = """name = "tiny"
[sumo]
net = "tiny.net.xml"
routes = ["tiny.rou.xml"]
additional = ["tiny.det.add.xml"]
[[stations]]
id = "S0"
loops = ["S0_0"]
[[stations]]
id = "S1"
loops = ["S1_0", "S1_1"]
[[stations]]
id = "S2"
loops = ["S2_0"]
[[stations]]
id = "S3"
loops = ["S3_0"]
[[stations]]
id = "S4"
loops = ["S4_0"]
[[meters]]
id = "M1"
tls = "n1"
lanes = ["ramp1_0"]
queue_edges = ["ramp1"]
station = "S1"
[[meters]]
id = "M2"
tls = "n2"
lanes = ["ramp2_0"]
queue_edges = ["ramp2"]
station = "S2"
"""


@pytest.fixture(scope="module")
def tiny_scenario(tmp_path_factory: pytest.TempPathFactory):
    from rampnet.networks import load_scenario
    from rampnet.networks.build import run_netconvert

    d = tmp_path_factory.mktemp("tiny")
    (d / "tiny.nod.xml").write_text(_NODES)
    (d / "tiny.edg.xml").write_text(_EDGES)
    run_netconvert(
        [
            "-n",
            "tiny.nod.xml",
            "-e",
            "tiny.edg.xml",
            "-o",
            "tiny.net.xml",
            "--no-turnarounds",
            "true",
        ],
        d,
    )
    loops = "\n".join(
        f'  <inductionLoop id="{lid}" lane="{lane}" pos="100" period="60" file="NUL"/>'
        for lid, lane in _LOOPS
    )
    (d / "tiny.det.add.xml").write_text(f"<additional>\n{loops}\n</additional>\n")
    (d / "tiny.rou.xml").write_text("<routes/>\n")
    (d / "scenario.toml").write_text(_SCENARIO)
    return load_scenario(d / "scenario.toml")


def test_topology_from_sumo_network(tiny_scenario) -> None:
    topo = topology_from_scenario(tiny_scenario)
    assert topo.station_ids == ("S0", "S1", "S2", "S3", "S4")
    assert topo.downstream == {"S0": ("S1",), "S1": ("S2",), "S2": ("S3", "S4"), "S3": (), "S4": ()}
    assert topo.meter_stations == {"M1": ("S1",), "M2": ("S2",)}
    hood = topo.neighbourhood(1)
    assert hood.stations[0].tolist() == [True, True, False, False, False]
    assert hood.meters[0].tolist() == [True, False]
    assert hood.meters[3].tolist() == [False, True]


def test_topology_of_a_bundled_corridor() -> None:
    from rampnet.networks import load_scenario

    topo = topology_from_scenario(load_scenario("corridor:3"))
    assert topo.downstream == {"S1": ("S2",), "S2": ("S3",), "S3": ()}
    assert topo.meter_stations == {"M1": ("S1",), "M2": ("S2",), "M3": ("S3",)}


def test_unreadable_network(tiny_scenario, tmp_path: Path) -> None:
    import dataclasses

    bad = tmp_path / "bad.net.xml"
    bad.write_text("<net")
    sumo = dataclasses.replace(tiny_scenario.sumo, net=bad)
    with pytest.raises(ConfigError, match="cannot be read"):
        topology_from_scenario(dataclasses.replace(tiny_scenario, sumo=sumo))
