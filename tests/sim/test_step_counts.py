"""The kept per-step counts against SUMO's own, step by step, with a backlog and teleports.

:mod:`rampnet.sim.step_counts` replaced per-step calls of ``edge.getPendingVehicles`` (each
queue edge's insertion backlog) and ``vehicle.getIDCount`` (vehicles in the network): every step
here asks SUMO those, as the world did before, and compares.
"""

from __future__ import annotations

from pathlib import Path

import libsumo
import numpy as np
import pytest

from rampnet.networks import load_scenario
from rampnet.networks.check import check_network
from rampnet.sim.backend import sumo_binary
from rampnet.sim.runfiles import write_run_files
from rampnet.sim.step_counts import InsertionBacklog, NetworkCount, uses_depart_edge

_SUBSCRIBED = (0x72, 0x74, 0x7A, 0x76, 0x78)  # loaded, departed, arrived, teleport start/end ids


def _run(tmp_path: Path, extra_routes: tuple[Path, ...] = ()) -> dict[str, object]:
    """``single:jam`` with its meter red half of the time (a standing queue and a backlog on the
    ramp) and jams teleported after 10 s; the kept counts and SUMO's every step."""
    scenario = load_scenario("single:jam")
    index = check_network(scenario)
    edges = scenario.meters[0].queue_edges
    links = index.meters[0]
    held = index.tls_held_state[links.tls]
    green = "".join(links.green_state if i in links.ramp_links else c for i, c in enumerate(held))
    red = "".join("r" if i in links.ramp_links else c for i, c in enumerate(held))
    add = write_run_files(scenario, index, tmp_path)
    routes = ",".join(str(p) for p in (*scenario.sumo.routes, *extra_routes))
    libsumo.start([sumo_binary(), "-n", str(scenario.sumo.net), "-r", routes,
                   "-a", ",".join(map(str, add)), "--begin", "0", "--end", "900", "--seed", "2",
                   "--no-step-log", "true", "--no-warnings", "true",
                   "--time-to-teleport", "10"])  # fmt: skip
    backlog, network = InsertionBacklog(edges), NetworkCount()
    mine, sumo, invisible = [], [], 0
    try:
        libsumo.simulation.subscribe(list(_SUBSCRIBED))
        for step in range(900):
            libsumo.trafficlight.setRedYellowGreenState(
                links.tls, red if step % 240 < 120 else green
            )
            libsumo.simulationStep()
            got = libsumo.simulation.getSubscriptionResults()
            stat = libsumo.simulation.getParameter
            pending = backlog.after_step(
                libsumo, got[0x72], got[0x74], int(stat("", "stats.vehicles.loaded")),
                int(stat("", "stats.vehicles.waiting")),
            )  # fmt: skip
            running_total = int(stat("", "stats.vehicles.running"))
            running = network.after_step(libsumo, running_total, got[0x76], got[0x78], got[0x7A])
            invisible += running_total != libsumo.vehicle.getIDCount()  # teleporting
            mine.append([*pending, running])
            sumo.append([*(len(libsumo.edge.getPendingVehicles(e)) for e in edges),
                         libsumo.vehicle.getIDCount()])  # fmt: skip
        teleports = int(libsumo.simulation.getParameter("", "stats.teleports.total"))
    finally:
        libsumo.close()
    return {"mine": np.array(mine), "sumo": np.array(sumo), "teleports": teleports,
            "backlog_asked": backlog.asked_steps, "network_asked": network.asked_steps,
            "invisible_steps": invisible}  # fmt: skip


def test_backlog_and_vehicles_in_network_are_sumos_every_step(tmp_path: Path) -> None:
    run = _run(tmp_path)
    mine, sumo = run["mine"], run["sumo"]
    np.testing.assert_array_equal(mine, sumo)
    assert sumo[:, 0].max() > 10, "the test needs an insertion backlog on the ramp"
    assert run["invisible_steps"] > 0, "the test needs vehicles teleporting over several steps"
    assert run["backlog_asked"] == 0  # kept, not asked
    # asked only while a vehicle teleports
    assert run["invisible_steps"] <= run["network_asked"] < 900 / 2


def test_vehicles_loaded_ahead_of_departure_are_counted_when_due(tmp_path: Path) -> None:
    """A route file's ``<vehicle>``s are built before they depart: those steps ask SUMO."""
    scenario = load_scenario("single")
    ramp = scenario.meters[0].queue_edges[0]
    extra = tmp_path / "extra.rou.xml"
    vehicles = "".join(
        f'<vehicle id="late{i}" depart="{300 + 5 * i}"><route edges="{ramp}"/></vehicle>'
        for i in range(20)
    )
    extra.write_text(f"<routes>{vehicles}</routes>", encoding="utf-8")
    run = _run(tmp_path, (extra,))
    np.testing.assert_array_equal(run["mine"], run["sumo"])
    assert run["backlog_asked"] > 0


@pytest.mark.parametrize(("text", "expected"), [
    ('<routes><vehicle id="a" depart="0" departEdge="1"><route edges="x y"/></vehicle></routes>',
     True),
    ('<routes><flow id="f" from="x" to="y" begin="0" end="9" period="1"/></routes>', False),
])  # fmt: skip
def test_depart_edge_is_found(tmp_path: Path, text: str, expected: bool) -> None:
    path = tmp_path / "r.rou.xml"
    path.write_text(text, encoding="utf-8")
    assert uses_depart_edge([path]) is expected
