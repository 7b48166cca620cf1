"""Tests of HERO (rampnet.agents.hero), with every rate computed by hand.

The chain is M1 -> M2 -> M3 (M1 upstream), storage 40 veh each, T = 120 s (so 1 veh per
interval is 30 veh/h), ô = 15 %, K_R = 70 veh/h/%, and the default thresholds: a master from 30 %
of storage (12 veh) with occupancy >= 0.9 x 15 = 13.5 %, released below 15 % (6 veh).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rampnet.agents.hero import (
    ROLES,
    Hero,
    HeroConfig,
    HeroMemory,
    HeroParams,
    RampReading,
    hero_readings,
    hero_step,
)
from rampnet.common.errors import ConfigError, MeasurementError, RateOutOfRangeError
from rampnet.common.rates import RateBounds

IDS = ("M1", "M2", "M3")


def config(chains=((0, 1, 2),), **params: object) -> HeroConfig:
    return HeroConfig(IDS, (15.0,) * 3, (40.0,) * 3, chains, 120.0, params=HeroParams(**params))


def r(occ: float, queue: float, served: float) -> RampReading:
    return RampReading(occupancy_pct=occ, queue_veh=queue, served_veh_h=served)


class TestThreeRampChain:
    """Activation, recruitment, extension, slave rates and release over three steps."""

    def test_steps(self) -> None:
        hero = Hero(config())
        # Step 1 (no queue history: demand = served flow).
        # M3: ALINEA 700 + 70 (15 - 18) = 490; queue control (20 - 40) 30 + 600 = 0 -> 490.
        #     queue 20/40 = 0.5 >= 0.3 and 18 % >= 13.5 %: master.
        # M2: 13 % < 13.5 %, so not a master itself; recruited, and 13/40 = 0.325 >= 0.3, so the
        #     cluster extends past it. ALINEA 900 + 70 x 2 = 1040, w_min = 0.5 x 40 = 20,
        #     minimum-queue rate (13 - 20) 30 + 900 = 690, queue control (13 - 40) 30 + 900 = 90
        #     -> max(90, min(1040, 690)) = 690.
        # M1: recruited (chain start next). ALINEA 1200 + 70 x 5 = 1550, minimum-queue rate
        #     (2 - 20) 30 + 1000 = 460, queue control (2 - 40) 30 + 1000 = -140 -> 460.
        d = hero.decide([r(10, 2, 1000), r(13, 13, 900), r(18, 20, 600)], [1200, 900, 700])
        assert d.rates_veh_h == (460.0, 690.0, 490.0)
        assert d.roles == ("slave", "slave", "master")
        assert d.clusters == ((2, (1, 0)),)
        assert d.notes[2] is not None and "became master" in d.notes[2]
        assert d.notes[1] is not None and "recruited as slave of 'M3'" in d.notes[1]
        assert "minimum queue 20.0 veh" in d.notes[1]
        assert d.memory == HeroMemory((2.0, 13.0, 20.0), frozenset({2}), frozenset({0, 1}))

        # Step 2. M3: demand 700 + (16 - 20) 30 = 580, ALINEA 490 - 70 = 420, queue control
        #     (16 - 40) 30 + 580 = -140 -> 420; 16/40 = 0.4 >= 0.15: still master.
        # M2: demand 690 + (19 - 13) 30 = 870, ALINEA 690, w_min = 0.4 x 40 = 16,
        #     minimum-queue rate (19 - 16) 30 + 870 = 960 -> min(690, 960) = 690; 19/40 >= 0.3.
        # M1: demand 460 + (10 - 2) 30 = 700, ALINEA 460 + 280 = 740, minimum-queue rate
        #     (10 - 16) 30 + 700 = 520 -> 520.
        d = hero.decide([r(11, 10, 460), r(15, 19, 690), r(16, 16, 700)], [460, 690, 490])
        assert d.rates_veh_h == (520.0, 690.0, 420.0)
        assert d.roles == ("slave", "slave", "master")
        assert d.notes == (None, None, None)  # nothing new: no activation, recruitment, release

        # Step 3. M3: 5/40 = 0.125 < 0.15: released; demand 600 + (5 - 16) 30 = 270,
        #     ALINEA 420 + 70 = 490.
        # M2: 22/40 = 0.55 and 16 % >= 13.5 %, but it was a slave: no master this step.
        #     ALINEA 690 - 70 = 620 (queue control (22 - 40) 30 + 790 = 250).
        # M1: ALINEA 520 + 70 x 3 = 730.
        d = hero.decide([r(12, 12, 520), r(16, 22, 700), r(14, 5, 600)], [520, 690, 420])
        assert d.rates_veh_h == (730.0, 620.0, 490.0)
        assert d.roles == ("alinea", "alinea", "alinea")
        assert d.clusters == ()
        assert d.notes[2] is not None and "released as master" in d.notes[2]

        # Step 4. M2 is free now: 24/40 = 0.6, 16 % -> master; M1 its slave with
        #     w_min = 0.6 x 40 = 24: demand 730 + (12 - 12) 30 = 730, minimum-queue rate
        #     (12 - 24) 30 + 730 = 370, ALINEA 730 + 70 x 2 = 870 -> 370 (M1's 13 % keeps it
        #     from being a master itself).
        # M2: demand 620 + (24 - 22) 30 = 680, ALINEA 620 - 70 = 550.
        # M3: ALINEA 490 + 70 x 2 = 630.
        d = hero.decide([r(13, 12, 730), r(16, 24, 620), r(13, 4, 490)], [730, 620, 490])
        assert d.rates_veh_h == (370.0, 550.0, 630.0)
        assert d.roles == ("slave", "master", "alinea")
        assert d.clusters == ((1, (0,)),)

    def test_extension_stops_at_a_slave_with_room(self) -> None:
        # M2's queue 8/40 = 0.2 < 0.3: it is recruited but the cluster does not reach M1.
        # M2: minimum-queue rate (8 - 20) 30 + 900 = 540 < ALINEA 900 -> 540.
        d = hero_step(
            config(),
            HeroMemory.initial(3),
            [r(10, 0, 800), r(15, 8, 900), r(18, 20, 600)],
            [800, 900, 700],
        )
        assert d.clusters == ((2, (1,)),)
        assert d.roles == ("alinea", "slave", "master")
        assert d.rates_veh_h == (1150.0, 540.0, 490.0)  # M1: 800 + 70 x 5

    def test_max_slaves(self) -> None:
        d = hero_step(
            config(max_slaves=1),
            HeroMemory.initial(3),
            [r(10, 2, 1000), r(13, 13, 900), r(18, 20, 600)],
            [1200, 900, 700],
        )
        assert d.clusters == ((2, (1,)),)
        assert d.rates_veh_h == (1550.0, 690.0, 490.0)  # M1 on plain ALINEA


class TestActivation:
    def test_needs_both_queue_and_occupancy(self) -> None:
        memory = HeroMemory.initial(3)
        # queue 20/40 = 0.5 but occupancy 13 % < 13.5 %: no master
        d = hero_step(
            config(), memory, [r(10, 0, 900), r(10, 0, 900), r(13, 20, 600)], [900, 900, 900]
        )
        assert d.roles == ("alinea",) * 3 and d.clusters == ()
        # occupancy 20 % but queue 11/40 = 0.275 < 0.3: no master
        d = hero_step(
            config(), memory, [r(10, 0, 900), r(10, 0, 900), r(20, 11, 600)], [900, 900, 900]
        )
        assert d.roles == ("alinea",) * 3

    def test_hysteresis(self) -> None:
        # a master at 7/40 = 0.175 (between 0.15 and 0.3) stays one; a non-master does not start
        readings = [r(10, 0, 900), r(10, 0, 900), r(20, 7, 600)]
        kept = hero_step(
            config(), HeroMemory((0.0, 0.0, 7.0), frozenset({2})), readings, [900, 900, 900]
        )
        assert kept.roles[2] == "master" and kept.clusters == ((2, (1,)),)
        fresh = hero_step(config(), HeroMemory((0.0, 0.0, 7.0)), readings, [900, 900, 900])
        assert fresh.roles[2] == "alinea"

    def test_master_stops_at_another_master(self) -> None:
        # M1 and M3 both masters: M3 recruits M2 (13/40 >= 0.3 would extend) but stops at M1;
        # M1 is at the chain's start and has no slave.
        d = hero_step(
            config(),
            HeroMemory.initial(3),
            [r(18, 20, 600), r(13, 13, 900), r(18, 20, 600)],
            [700, 900, 700],
        )
        assert d.roles == ("master", "slave", "master")
        assert sorted(d.clusters) == [(0, ()), (2, (1,))]

    def test_chains_are_separate_freeways(self) -> None:
        # M3 alone on its freeway: a master with nothing upstream to recruit
        d = hero_step(
            config(chains=((0, 1), (2,))),
            HeroMemory.initial(3),
            [r(10, 2, 1000), r(13, 13, 900), r(18, 20, 600)],
            [1200, 900, 700],
        )
        assert d.roles == ("alinea", "alinea", "master")
        assert d.clusters == ((2, ()),)
        assert d.rates_veh_h == (1550.0, 1040.0, 490.0)

    def test_slave_target_capped_at_storage(self) -> None:
        # master over its storage: 50/40 = 1.25 -> w_min = 1.0 x 40 (not 50) at M2;
        # M2: minimum-queue rate (39 - 40) 30 + 900 = 870 = its queue-control rate -> 870.
        d = hero_step(
            config(),
            HeroMemory.initial(3),
            [r(10, 0, 900), r(10, 39, 900), r(20, 50, 600)],
            [900, 1000, 900],
        )
        assert d.rates_veh_h[1] == 870.0
        assert "minimum queue 40.0 veh" in (d.notes[1] or "")
        # M3 itself: queue control (50 - 40) 30 + 600 = 900 over ALINEA 900 - 350 = 550
        assert d.rates_veh_h[2] == 900.0
        assert "queue control active" in (d.notes[2] or "")

    def test_slave_never_exceeds_storage(self) -> None:
        # slave M2 already past its storage: queue control (45 - 40) 30 + 900 = 1050 wins over
        # min(ALINEA 900 + 70 x 2 = 1040, minimum-queue rate (45 - 20) 30 + 900 = 1650) = 1040
        d = hero_step(
            config(),
            HeroMemory.initial(3),
            [r(10, 0, 900), r(13, 45, 900), r(18, 20, 600)],
            [900, 900, 700],
        )
        assert d.roles[1] == "slave" and d.rates_veh_h[1] == 1050.0


class TestMissingInformation:
    def test_nan_queue_falls_back_and_breaks_the_chain(self) -> None:
        # M2's queue is NaN: ALINEA without queue control, 900 + 70 (15 - 14) = 970; M3 cannot
        # recruit past it, so M1 is not recruited either (plain ALINEA 1200 + 350 = 1550).
        d = hero_step(
            config(),
            HeroMemory.initial(3),
            [r(10, 2, 1000), r(14, math.nan, 900), r(18, 20, 600)],
            [1200, 900, 700],
        )
        assert d.rates_veh_h == (1550.0, 970.0, 490.0)
        assert d.roles == ("alinea", "fallback", "master")
        assert d.clusters == ((2, ()),)
        assert d.notes[1] == "ALINEA fallback: queue_veh=nan is not a number"
        assert d.notes[2] is not None
        assert "cannot recruit 'M2': queue_veh=nan is not a number" in d.notes[2]
        assert d.memory.previous_queue_veh == (2.0, None, 20.0)

    def test_missing_neighbour_reading(self) -> None:
        # nothing arrived from M2: it holds its last applied rate; M3 cannot recruit it
        d = hero_step(
            config(),
            HeroMemory.initial(3),
            [r(10, 2, 1000), None, r(18, 20, 600)],
            [1200, 900, 700],
        )
        assert d.rates_veh_h[1] == 900.0 and d.roles[1] == "fallback"
        assert d.notes[1] == "ALINEA fallback, holding 900 veh/h: no reading"
        assert "cannot recruit 'M2': no reading" in (d.notes[2] or "")

    def test_nan_occupancy_cannot_be_master_but_keeps_queue_control(self) -> None:
        # M3: no occupancy, so ALINEA holds 700; queue control (45 - 40) 30 + 600 = 750 wins
        d = hero_step(
            config(),
            HeroMemory.initial(3),
            [r(10, 0, 900), r(10, 0, 900), r(math.nan, 45, 600)],
            [900, 900, 700],
        )
        assert d.roles[2] == "fallback" and d.rates_veh_h[2] == 750.0
        note = d.notes[2] or ""
        assert "ALINEA fallback, holding 700 veh/h: occupancy_pct=nan" in note
        assert "queue control active" in note

    def test_master_with_bad_reading_is_released(self) -> None:
        d = hero_step(
            config(),
            HeroMemory((0.0, 0.0, 20.0), frozenset({2})),
            [r(10, 0, 900), r(10, 0, 900), r(18, 20, -5.0)],
            [900, 900, 700],
        )
        assert d.roles[2] == "fallback" and d.memory.masters == frozenset()
        assert "served_veh_h=-5.0 is negative" in (d.notes[2] or "")
        assert "released as master" in (d.notes[2] or "")
        assert d.rates_veh_h[2] == 490.0  # ALINEA; no queue control without a demand

    def test_after_a_bad_queue_the_demand_restarts_from_served(self) -> None:
        hero = Hero(config(chains=((0,), (1,), (2,))))
        hero.decide([r(15, 10, 900)] * 3, [900] * 3)
        hero.decide([r(15, math.nan, 900)] * 3, [900] * 3)
        assert hero.memory.previous_queue_veh == (None, None, None)
        # queue 45: queue control (45 - 40) 30 + 900 = 1050 (demand = served, no history)
        d = hero.decide([r(15, 45, 900)] * 3, [900] * 3)
        assert d.rates_veh_h == (1050.0,) * 3


class TestValidation:
    @pytest.mark.parametrize(
        ("params", "field"),
        [
            ({"k_r": 0.0}, "k_r"),
            ({"activation_queue_share": 1.5}, "activation_queue_share"),
            ({"deactivation_queue_share": 0.3}, "deactivation_queue_share"),
            ({"deactivation_queue_share": math.nan}, "deactivation_queue_share"),
            ({"activation_occupancy_share": 0.0}, "activation_occupancy_share"),
            ({"max_slaves": 0}, "max_slaves"),
            ({"max_slaves": 1.5}, "max_slaves"),
        ],
    )
    def test_bad_params(self, params: dict[str, object], field: str) -> None:
        with pytest.raises(ConfigError, match=field):
            HeroParams(**params)  # type: ignore[arg-type]

    @pytest.mark.parametrize(
        "chains", [((0, 1),), ((0, 1, 2), (1,)), ((0, 1, 2), ()), ((0, 1, 3),), ((0, 1, True),)]
    )
    def test_chains_must_partition_the_meters(self, chains: tuple) -> None:
        with pytest.raises(ConfigError, match="chains"):
            config(chains=chains)

    def test_config_values(self) -> None:
        with pytest.raises(ConfigError, match="queue_limit_veh"):
            HeroConfig(IDS, (15.0,) * 3, (40.0, 0.0, 40.0), ((0, 1, 2),), 120.0)
        with pytest.raises(ConfigError, match="target_occupancy_pct"):
            HeroConfig(IDS, (15.0, 100.0, 15.0), (40.0,) * 3, ((0, 1, 2),), 120.0)
        with pytest.raises(ConfigError, match="2 entries for 3 meters"):
            HeroConfig(IDS, (15.0, 15.0), (40.0,) * 3, ((0, 1, 2),), 120.0)
        with pytest.raises(ConfigError, match="interval_s"):
            HeroConfig(IDS, (15.0,) * 3, (40.0,) * 3, ((0, 1, 2),), 0.0)

    def test_caller_bugs_raise(self) -> None:
        readings = [r(15, 0, 900)] * 3
        with pytest.raises(MeasurementError, match="one reading"):
            hero_step(config(), HeroMemory.initial(3), readings[:2], [900, 900])
        with pytest.raises(MeasurementError, match="RampReading"):
            hero_step(config(), HeroMemory.initial(3), [*readings[:2], (15, 0, 900)], [900] * 3)
        with pytest.raises(RateOutOfRangeError, match="last.applied"):
            hero_step(config(), HeroMemory.initial(3), readings, [900, math.nan, 900])

    def test_memory_unchanged_by_a_failed_step(self) -> None:
        hero = Hero(config())
        hero.decide([r(15, 10, 900)] * 3, [900] * 3)
        before = hero.memory
        with pytest.raises(RateOutOfRangeError):
            hero.decide([r(15, 10, 900)] * 3, [900, 2000, 900])
        assert hero.memory is before
        hero.reset()
        assert hero.memory == HeroMemory.initial(3)


def test_output_always_in_bounds_and_roles_known() -> None:
    rng = np.random.default_rng(0)
    bounds = RateBounds(200.0, 1800.0)
    hero = Hero(config())
    values = [math.nan, math.inf, -1.0, 0.0, 1e6]
    for _ in range(300):
        readings = [
            None
            if rng.random() < 0.05
            else r(
                float(rng.choice([*values, *rng.uniform(0, 100, 5)])),
                float(rng.choice([*values, *rng.uniform(0, 60, 5)])),
                float(rng.choice([*values, *rng.uniform(0, 1800, 5)])),
            )
            for _ in IDS
        ]
        d = hero.decide(readings, rng.uniform(200.0, 1800.0, 3).tolist())
        assert all(bounds.contains(x) for x in d.rates_veh_h)
        assert set(d.roles) <= set(ROLES)


def test_hero_readings() -> None:
    # meters on stations 2 and 0; queue = on the ramp + waiting; served = 8 veh / 120 s
    readings = hero_readings(
        [11.0, 12.0, 13.0], [4.0, 5.0], [1.0, math.nan], [8.0, 10.0], [2, 0], 120.0
    )
    assert readings[0] == RampReading(13.0, 5.0, 240.0)
    assert readings[1].occupancy_pct == 11.0 and math.isnan(readings[1].queue_veh)
    assert readings[1].served_veh_h == 300.0
    assert readings[1].problems() == ["queue_veh=nan is not a number"]


def test_wait_limits_floor_every_role() -> None:
    # Step 1 of TestThreeRampChain with a 60 s wait limit at every ramp: r_w = w x 60 veh/h.
    # M3 (master): ALINEA 490, r_w = 20 x 60 = 1200 -> 1200.
    # M2 (slave): max(r_w = 13 x 60 = 780, min(ALINEA 1040, minimum-queue 690)) = 780.
    # M1 (slave): max(r_w = 2 x 60 = 120, 460) = 460: the wait limit is far.
    limited = HeroConfig(IDS, (15.0,) * 3, (40.0,) * 3, ((0, 1, 2),), 120.0, max_wait_s=(60.0,) * 3)
    d = Hero(limited).decide([r(10, 2, 1000), r(13, 13, 900), r(18, 20, 600)], [1200, 900, 700])
    assert d.rates_veh_h == (460.0, 780.0, 1200.0)
    assert d.roles == ("slave", "slave", "master")
    assert d.notes[2] is not None and "wait limit active: queue 20 veh within 60 s" in d.notes[2]
    with pytest.raises(ConfigError, match="max_wait_s"):
        HeroConfig(IDS, (15.0,) * 3, (40.0,) * 3, ((0, 1, 2),), 120.0, max_wait_s=(60.0, 0.0, 60.0))
