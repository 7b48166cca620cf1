"""The district split of bundled scenarios: corridor:N and metro:small (built with netconvert)."""

from __future__ import annotations

import pytest

from rampnet.common.errors import ConfigError
from rampnet.control.districts import freeway_stations, scenario_districts
from rampnet.coordinator.identification.topology import topology_from_scenario
from rampnet.networks import load_scenario
from tests.coordinator.districts.test_split import either_way_hops


def _check(split, scenario) -> None:
    stations = [s for d in split.districts for s in d.station_ids]
    meters = [m for d in split.districts for m in d.meter_ids]
    assert sorted(stations) == sorted(scenario.station_ids)
    assert sorted(meters) == sorted(scenario.meter_ids)
    for d in split.districts:  # every meter with the station it reads
        for m in d.meter_ids:
            assert scenario.meters[scenario.meter_ids.index(m)].station in d.station_ids
        for other in split.districts:
            touches = bool(set(d.boundary_station_ids) & set(other.station_ids))
            assert touches == bool(set(other.boundary_station_ids) & set(d.station_ids))


@pytest.mark.parametrize(("n", "k"), [(6, 2), (8, 3), (6, 6)])
def test_corridor_splits_into_consecutive_stretches(n: int, k: int) -> None:
    scenario = load_scenario(f"corridor:{n}")
    assert freeway_stations(scenario) == (tuple(f"S{i}" for i in range(1, n + 1)),)
    split = scenario_districts(scenario, k)
    _check(split, scenario)
    sizes = [len(d.meter_ids) for d in split.districts]
    assert max(sizes) - min(sizes) <= 1
    assert [s for d in split.districts for s in d.station_ids] == list(scenario.station_ids)
    first, second = split.districts[:2]
    last_own = int(first.station_ids[-1][1:])
    # two hops each way across the cut (the local library's default neighbourhood)
    assert first.boundary_station_ids == tuple(
        f"S{i}" for i in range(last_own + 1, min(last_own + 2, n) + 1)
    )
    assert set(second.boundary_station_ids) >= {first.station_ids[-1]}
    with pytest.raises(ConfigError, match=f"{n + 1} districts but only {n} meters"):
        scenario_districts(scenario, n + 1)


def test_metro_small_splits_by_freeway_and_interchange() -> None:
    scenario = load_scenario("metro:small")
    freeways = freeway_stations(scenario)
    assert len(freeways) == 8 and all(len(f) == 3 for f in freeways)
    for f in freeways:  # one freeway each, in driving order
        names = {s.rsplit("_", 1)[0] for s in f}
        assert len(names) == 1
        assert [int(s.rsplit("_", 1)[1]) for s in f] == [1, 2, 3]
    top = topology_from_scenario(scenario)
    for k in (1, 2, 4, 8, 12, 24):
        split = scenario_districts(scenario, k)
        _check(split, scenario)
        assert split.k == k
        if k >= 8:  # stretches of single freeways
            for d in split.districts:
                assert len({s.rsplit("_", 1)[0] for s in d.station_ids}) == 1
    two = scenario_districts(scenario, 2)
    assert [len(d.meter_ids) for d in two.districts] == [12, 12]
    # the two halves meet at interchanges: each has the other's stations on its boundary
    assert all(d.neighbours for d in two.districts)
    within = either_way_hops(top)  # the boundary's hops: each arc either way
    for d in two.districts:
        for b in d.boundary_station_ids:
            assert min(within[(b, s)] for s in d.station_ids) <= 2


def _random_model(scenario, library: str, path):
    import numpy as np

    from rampnet.coordinator.identification.dataset import Dataset, Trajectory
    from rampnet.coordinator.identification.model_io import save_model
    from rampnet.coordinator.identification.sindyc import SINDYcConfig, SINDYcModel

    rng = np.random.default_rng(0)
    n, m = len(scenario.station_ids), len(scenario.meter_ids)
    runs = []
    for seed in range(4):
        x = np.clip(15 + np.cumsum(rng.normal(0, 1, (30, n)), axis=0), 0, 80)
        runs.append(Trajectory(x=x, u=rng.uniform(300, 1500, (29, m)), flow=np.full((30, n), 4e3),
                               station_ids=scenario.station_ids, meter_ids=scenario.meter_ids,
                               interval_s=120.0, scenario=scenario.name, controller="alinea",
                               seed=seed))  # fmt: skip
    top = topology_from_scenario(scenario) if library == "local" else None
    model = SINDYcModel.fit(Dataset(tuple(runs)), SINDYcConfig(library=library), top)
    return save_model(model, path)


def test_the_district_mpc_spec_builds_its_districts(tmp_path) -> None:
    import numpy as np

    from rampnet.control.specs import ControllerSpec
    from rampnet.control.step_controllers import DistrictMPCController
    from rampnet.coordinator.mpc.planning import RampReadings

    scenario = load_scenario("corridor:6")
    local = _random_model(scenario, "local", tmp_path / "local.json")
    controller = ControllerSpec.parse(f"district-mpc:{local}:3").build(scenario)
    assert isinstance(controller, DistrictMPCController)
    assert [c.district.meter_ids for c in controller.mpc.coordinators] == [
        ("M1", "M2"),
        ("M3", "M4"),
        ("M5", "M6"),
    ]
    # the rampnet preset's per-meter settings (storage, waits) restricted to each district
    first = controller.mpc.coordinators[0].config
    assert first.queue_limits is not None and len(first.queue_limits) == 2  # type: ignore[arg-type]
    u = np.full(6, 900.0)
    step = controller.mpc.plan(np.full(6, 14.0), u, RampReadings(np.full(6, 5.0), u))
    assert step.ok and step.solver["messages"] >= 3
    full = _random_model(scenario, "full", tmp_path / "full.json")
    with pytest.raises(ConfigError, match="local library"):
        ControllerSpec.parse(f"district-mpc:{full}").build(scenario)
