"""The district split (rampnet.coordinator.districts.split) on synthetic networks."""

from __future__ import annotations

import itertools

import pytest

from rampnet.common.errors import ConfigError
from rampnet.coordinator.districts.split import District, DistrictSplit, split_districts
from rampnet.coordinator.identification.topology import Topology


def corridor(n: int) -> tuple[list[list[str]], dict[str, str], Topology]:
    top = Topology.chain([f"S{i}" for i in range(1, n + 1)])
    return [list(top.station_ids)], {f"M{i}": f"S{i}" for i in range(1, n + 1)}, top


def grid() -> tuple[list[list[str]], dict[str, str], Topology]:
    """Four freeways of three metered stations; A feeds B and C through connectors, C feeds D,
    and a fifth freeway E of two unmetered stations joins D."""
    chains = {f: [f"{f}{i}" for i in range(1, 4)] for f in "ABCD"}
    chains["E"] = ["E1", "E2"]
    down = {s: (c[i + 1],) for c in chains.values() for i, s in enumerate(c[:-1])}
    down["A1"] = ("A2", "B2")
    down["A2"] = ("A3", "C2")
    down["C3"] = ("D1",)
    down["E2"] = ("D3",)
    stations = [s for c in chains.values() for s in c]
    meters = {f"M{s}": s for f in "ABCD" for s in chains[f]}
    top = Topology.from_adjacency(stations, list(meters), down, meters)
    return list(chains.values()), meters, top


def either_way_hops(top: Topology) -> dict[tuple[str, str], float]:
    """Fewest arcs between two stations, each arc taken in either direction (breadth first)."""
    links: dict[str, set[str]] = {s: set() for s in top.station_ids}
    for a in top.station_ids:
        for b in top.downstream.get(a, ()):
            links[a].add(b)
            links[b].add(a)
    out: dict[tuple[str, str], float] = {}
    for a in top.station_ids:
        dist, frontier, hops = {a: 0}, [a], 0
        while frontier:
            hops += 1
            frontier = sorted({b for x in frontier for b in links[x] if b not in dist})
            dist.update({b: hops for b in frontier})
        out.update({(a, b): float(dist.get(b, float("inf"))) for b in top.station_ids})
    return out


def check(split: DistrictSplit, top: Topology) -> None:
    """Every station and meter once; boundaries within the hops and symmetric."""
    stations = [s for d in split.districts for s in d.station_ids]
    meters = [m for d in split.districts for m in d.meter_ids]
    assert sorted(stations) == sorted(top.station_ids)
    assert sorted(meters) == sorted(top.meter_ids)
    within = either_way_hops(top)

    def near(a: str, b: str) -> bool:
        return within[(a, b)] <= split.distance

    for d in split.districts:
        others = [s for s in top.station_ids if s not in d.station_ids]
        want = [s for s in others if any(near(s, own) for own in d.station_ids)]
        assert list(d.boundary_station_ids) == want
        for other in split.districts:
            touches = set(d.boundary_station_ids) & set(other.station_ids)
            back = set(other.boundary_station_ids) & set(d.station_ids)
            assert bool(touches) == bool(back)
            assert (other.id in d.neighbours) == (d.id in other.neighbours)


@pytest.mark.parametrize(("n", "k"), [(1, 1), (6, 1), (6, 2), (8, 3), (7, 7), (12, 5)])
def test_a_corridor_splits_into_contiguous_runs_of_equal_size(n: int, k: int) -> None:
    chains, meters, top = corridor(n)
    split = split_districts(chains, meters, top, k)
    check(split, top)
    assert split.k == k
    sizes = [len(d.meter_ids) for d in split.districts]
    assert max(sizes) - min(sizes) <= 1 and sum(sizes) == n
    order = [s for d in split.districts for s in d.station_ids]
    assert order == list(top.station_ids)  # districts are consecutive runs, upstream first
    for d in split.districts:
        assert [f"M{s[1:]}" for s in d.station_ids] == list(d.meter_ids)


def test_corridor_8_in_two_districts_has_two_stations_of_boundary_each_way() -> None:
    chains, meters, top = corridor(8)
    d1, d2 = split_districts(chains, meters, top, 2).districts
    assert d1.station_ids == ("S1", "S2", "S3", "S4") and d2.meter_ids == ("M5", "M6", "M7", "M8")
    assert d1.boundary_station_ids == ("S5", "S6") and d1.boundary_meter_ids == ("M5", "M6")
    assert d2.boundary_station_ids == ("S3", "S4") and d2.boundary_meter_ids == ("M3", "M4")
    assert d1.neighbours == ("D2",) and d2.neighbours == ("D1",)
    wide = split_districts(chains, meters, top, 2, distance=4).districts[0]
    assert wide.boundary_station_ids == ("S5", "S6", "S7", "S8")
    none = split_districts(chains, meters, top, 2, distance=0).districts[0]
    assert none.boundary_station_ids == () and none.neighbours == ()


def test_the_middle_district_of_three_has_both_neighbours() -> None:
    chains, meters, top = corridor(9)
    split = split_districts(chains, meters, top, 3, distance=1)
    assert [d.neighbours for d in split.districts] == [("D2",), ("D1", "D3"), ("D2",)]
    assert split.districts[1].boundary_station_ids == ("S3", "S7")
    assert split.exported("D2") == (("S4", "S6"), ("M4", "M6"))


@pytest.mark.parametrize("k", [1, 2, 3, 4, 5, 7, 12])
def test_a_grid_of_freeways_splits_by_freeway_and_along_them(k: int) -> None:
    chains, meters, top = grid()
    split = split_districts(chains, meters, top, k)
    check(split, top)
    assert split.k == k
    for d in split.districts:  # an unmetered freeway goes with the district of D3 it joins
        if "E1" in d.station_ids:
            assert {"E1", "E2", "D3"} <= set(d.station_ids)
    if k >= 4:  # every district one stretch of one freeway
        for d in split.districts:
            metered = {s[0] for s in d.station_ids if s[0] != "E"}
            assert len(metered) == 1
    else:  # whole freeways, and a district of two freeways holds two joined ones
        for d in split.districts:
            freeways = {s[0] for s in d.station_ids} - {"E"}
            if len(freeways) == 2:
                assert freeways in ({"A", "B"}, {"A", "C"}, {"C", "D"})


def test_a_boundary_follows_a_path_that_turns_at_a_diverge() -> None:
    # A1 feeds A2 and B2: B2 and A2 are two hops apart through A1 and on no directed path. A
    # cooperative district of freeway B on a one-hop library needs A2: A1's equation reads B2
    # (so B's plan acts on A1) and A2 (so A1's prediction needs A2's trajectory).
    chains, meters, top = grid()
    split = split_districts(chains, meters, top, 4, distance=2)
    (b,) = [d for d in split.districts if "B2" in d.station_ids]
    assert "A2" in b.boundary_station_ids and "MA2" in b.boundary_meter_ids
    assert (
        "A2"
        not in split_districts(chains, meters, top, 4, distance=1)
        .districts[[d.id for d in split.districts].index(b.id)]
        .boundary_station_ids
    )


def test_two_districts_of_the_grid_take_joined_freeways() -> None:
    chains, meters, top = grid()
    d1, d2 = split_districts(chains, meters, top, 2).districts
    assert {s[0] for s in d1.station_ids} == {"A", "B"}
    assert {s[0] for s in d2.station_ids} == {"C", "D", "E"}
    assert d1.neighbours == ("D2",)  # A2 feeds C2: a boundary across the interchange
    assert "C2" in d1.boundary_station_ids and "A2" in d2.boundary_station_ids


def test_bad_settings_are_refused_with_clear_errors() -> None:
    chains, meters, top = corridor(3)
    with pytest.raises(ConfigError, match="k \\(districts\\) must be an integer >= 1"):
        split_districts(chains, meters, top, 0)
    with pytest.raises(ConfigError, match="4 districts but only 3 meters"):
        split_districts(chains, meters, top, 4)
    with pytest.raises(ConfigError, match="distance"):
        split_districts(chains, meters, top, 2, distance=-1)
    with pytest.raises(ConfigError, match="on no chain"):
        split_districts([["S1", "S2"]], meters, top, 1)
    with pytest.raises(ConfigError, match="on chains 0 and 1"):
        split_districts([["S1", "S2", "S3"], ["S3"]], meters, top, 1)
    with pytest.raises(ConfigError, match="reads unknown station"):
        split_districts(chains, {**meters, "M3": "S9"}, top, 1)


def test_a_split_checks_itself() -> None:
    a = District("D1", ("S1",), ("M1",), ("S2",), (), ("D2",))
    b = District("D2", ("S2",), ("M2",), ("S1",), (), ("D1",))
    DistrictSplit(("S1", "S2"), ("M1", "M2"), (a, b), 1)
    with pytest.raises(ConfigError, match="in no district"):
        DistrictSplit(("S1", "S2", "S3"), ("M1", "M2"), (a, b), 1)
    with pytest.raises(ConfigError, match="in districts 'D1' and 'D2'"):
        DistrictSplit(("S1", "S2"), ("M1", "M2"), (a, District("D2", ("S2", "S1"), ("M2",))), 1)
    with pytest.raises(ConfigError, match="owned by"):
        DistrictSplit(("S1", "S2"), ("M1", "M2"), (District("D1", ("S1",), ("M1",), ("S2",)), b))
    with pytest.raises(ConfigError, match="but not"):
        lonely = District("D1", ("S1",), ("M1",), (), (), ("D2",))
        DistrictSplit(("S1", "S2"), ("M1", "M2"), (lonely, District("D2", ("S2",), ("M2",))))
    with pytest.raises(ConfigError, match="has no meter"):
        District("D1", ("S1",), ())
    with pytest.raises(ConfigError, match="both its own and on its boundary"):
        District("D1", ("S1",), ("M1",), ("S1",))


def test_every_k_of_a_longer_corridor() -> None:
    chains, meters, top = corridor(12)
    for k, distance in itertools.product(range(1, 13), (1, 2, 4)):
        check(split_districts(chains, meters, top, k, distance=distance), top)
