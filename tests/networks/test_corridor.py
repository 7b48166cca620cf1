"""corridor:N for small and large N."""

from __future__ import annotations

import time

import pytest

from rampnet import networks

from .conftest import load


@pytest.mark.parametrize("n", [1, 3, 100])
def test_corridor_counts(n, cache):
    start = time.perf_counter()
    b = load(networks.resolve(f"corridor:{n}"))
    elapsed = time.perf_counter() - start
    assert elapsed < 60.0
    toml = b.toml
    assert toml["name"] == f"corridor:{n}"
    assert [s["id"] for s in toml["stations"]] == [f"S{i}" for i in range(1, n + 1)]
    assert [m["id"] for m in toml["meters"]] == [f"M{i}" for i in range(1, n + 1)]
    assert [m["tls"] for m in toml["meters"]] == [f"M{i}" for i in range(1, n + 1)]
    assert [m["station"] for m in toml["meters"]] == [f"S{i}" for i in range(1, n + 1)]
    assert all(len(s["loops"]) == 3 for s in toml["stations"])
    assert len(b.loops) == 3 * n
    assert len(b.net.getTrafficLights()) == n
    offs = [e for e in b.net.getEdges() if e.getID().startswith("off")]
    assert len(offs) == n
    assert toml["control"]["burn_in_s"] == 600 and toml["control"]["duration_s"] == 3600
    for m in toml["meters"]:
        conns = b.net.getTLS(m["tls"]).getConnections()
        assert {c[0].getID() for c in conns} == set(m["lanes"])


def test_corridor_demand_reaches_every_off_ramp(cache):
    import xml.etree.ElementTree as ET

    path = networks.resolve("corridor:3")
    routes = ET.parse(path.parent / "corridor.rou.xml").getroot()
    flows = list(routes.iter("flow"))
    targets = {f.get("to") for f in flows}
    assert {"off1", "off2", "off3"} <= targets
    for f in flows:
        assert f.get("period").startswith("exp(")
        assert f.get("begin") == "0" and f.get("end") == "4200"
        assert f.get("departLane") == "best"
