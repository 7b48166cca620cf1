"""The district split of bundled scenarios: corridor:N and metro:small (built with netconvert)."""

from __future__ import annotations

import pytest

from rampnet.common.errors import ConfigError
from rampnet.control.districts import freeway_stations, scenario_districts
from rampnet.coordinator.identification.topology import topology_from_scenario
from rampnet.networks import load_scenario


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
    hops = top.hops()
    index = {s: i for i, s in enumerate(top.station_ids)}
    for d in two.districts:
        for b in d.boundary_station_ids:
            assert min(min(hops[index[b], index[s]], hops[index[s], index[b]])
                       for s in d.station_ids) <= 2  # fmt: skip
