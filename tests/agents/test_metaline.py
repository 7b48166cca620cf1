"""Tests of METALINE (rampnet.agents.metaline), with every rate computed by hand.

Two meters, three stations S1, S2, S3 (M1 reads S1, M2 reads S2), targets 15, 15, 20 %:

    K1 = [[35, 0, 0],      K2 = [[70, 35,  0],
          [0, 35, 10]]           [ 0, 70, 20]]
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rampnet.agents.laws import LocalMeasurement, PIAlinea
from rampnet.agents.metaline import (
    Metaline,
    MetalineConfig,
    MetalineDesign,
    MetalineGains,
    default_gains,
    load_gains,
)
from rampnet.common.errors import ConfigError, MeasurementError, RateOutOfRangeError
from rampnet.common.rates import RateBounds

K1 = [[35.0, 0.0, 0.0], [0.0, 35.0, 10.0]]
K2 = [[70.0, 35.0, 0.0], [0.0, 70.0, 20.0]]
STATIONS = ("S1", "S2", "S3")


def metaline(k1=K1, k2=K2, bounds: RateBounds | None = None) -> Metaline:
    return Metaline(
        MetalineConfig(
            ("M1", "M2"),
            STATIONS,
            (0, 1),
            (15.0, 15.0, 20.0),
            MetalineGains(k1, k2),
            bounds or RateBounds(),
        )
    )


def test_rates_from_given_matrices() -> None:
    law = metaline()
    # Step 1, no o(k-1): no K1 term.
    # M1: 900 + 70 (15 - 20) + 35 (15 - 10) = 900 - 350 + 175 = 725
    # M2: 900 + 70 (15 - 10) + 20 (20 - 25) = 900 + 350 - 100 = 1150
    d = law.decide([20.0, 10.0, 25.0], [900.0, 900.0])
    assert d.rates_veh_h == (725.0, 1150.0)
    assert d.sources == ("metaline", "metaline") and d.notes == (None, None)
    # Step 2, from the applied rates.
    # M1: 725 - 35 (18 - 20) + 70 (15 - 18) + 35 (15 - 12) = 725 + 70 - 210 + 105 = 690
    # M2: 1150 - [35 (12 - 10) + 10 (24 - 25)] + 70 (15 - 12) + 20 (20 - 24)
    #     = 1150 - 60 + 210 - 80 = 1220
    d = law.decide([18.0, 12.0, 24.0], [725.0, 1150.0])
    assert d.rates_veh_h == (690.0, 1220.0)


def test_bad_station_falls_back_to_alinea_for_the_ramps_using_it() -> None:
    law = metaline()
    law.decide([20.0, 10.0, 25.0], [900.0, 900.0])
    law.decide([18.0, 12.0, 24.0], [725.0, 1150.0])
    # S3 is NaN. M1 does not use S3:
    #   690 - 35 (17 - 18) + 70 (15 - 17) + 35 (15 - 13) = 690 + 35 - 140 + 70 = 655
    # M2 does: ALINEA on its own S2, 1220 + 70 (15 - 13) = 1360
    d = law.decide([17.0, 13.0, math.nan], [690.0, 1220.0])
    assert d.rates_veh_h == (655.0, 1360.0)
    assert d.sources == ("metaline", "local")
    assert d.notes[1] == (
        "ALINEA fallback on station 'S2': station 'S3': occupancy_pct=nan is not a number"
    )
    np.testing.assert_array_equal(law.previous_occupancy_pct, [17.0, 13.0, 24.0])
    # Next step: S3 differences against its last good 24.
    # M1: 655 - 0 + 70 (15 - 17) + 35 (15 - 13) = 585
    # M2: 1360 - [0 + 10 (22 - 24)] + 70 (15 - 13) + 20 (20 - 22) = 1360 + 20 + 140 - 40 = 1480
    d = law.decide([17.0, 13.0, 22.0], [655.0, 1360.0])
    assert d.rates_veh_h == (585.0, 1480.0)


def test_own_station_bad_holds() -> None:
    d = metaline().decide([-1.0, 10.0, 25.0], [900.0, 900.0])
    assert d.rates_veh_h == (900.0, 1150.0)
    assert (
        d.notes[0]
        == "held last applied rate 900 veh/h: station 'S1': occupancy_pct=-1.0 is negative"
    )


def test_clipped_and_windup_free() -> None:
    law = metaline()
    # M1: 300 + 70 (15 - 40) + 35 (15 - 30) = 300 - 1750 - 525 -> 200
    d = law.decide([40.0, 30.0, 20.0], [300.0, 1700.0])
    assert d.rates_veh_h[0] == 200.0
    # one good step leaves the bound at once: 200 - 35 (10 - 40) + 70 x 5 + 35 x 5 = 1775
    d = law.decide([10.0, 10.0, 20.0], [200.0, 1700.0])
    assert d.rates_veh_h[0] == 1775.0
    assert d.rates_veh_h[1] == 1800.0  # 1700 + 35 x 20 + 70 x 5 -> clipped


def test_zero_coupling_is_pi_alinea_at_every_ramp() -> None:
    hops = np.array([[0, 1, 2], [np.inf, 0, 1], [np.inf, np.inf, 0]], dtype=float)
    gains = default_gains((0, 1, 2), hops, MetalineDesign(coupling=0.0))
    law = Metaline(MetalineConfig(("M1", "M2", "M3"), STATIONS, (0, 1, 2), (15.0,) * 3, gains))
    pi = [PIAlinea() for _ in range(3)]
    rng = np.random.default_rng(1)
    applied = [900.0] * 3
    for _ in range(20):
        occ = rng.uniform(5.0, 35.0, 3).tolist()
        got = law.decide(occ, applied).rates_veh_h
        want = [
            p.decide(LocalMeasurement(o, 0.0, 0.0), a).rate_veh_h
            for p, o, a in zip(pi, occ, applied, strict=True)
        ]
        np.testing.assert_allclose(got, want)
        applied = list(got)


def test_default_gains_on_a_chain() -> None:
    hops = np.array([[0, 1, 2], [np.inf, 0, 1], [np.inf, np.inf, 0]], dtype=float)
    gains = default_gains((0, 1, 2), hops)
    np.testing.assert_array_equal(gains.k1, np.diag([35.0] * 3))
    np.testing.assert_array_equal(gains.k2, [[70, 35, 0], [0, 70, 35], [0, 0, 70]])
    two = default_gains((0, 2), hops, MetalineDesign(k_p=0.0, k_r=60.0, coupling_hops=2))
    np.testing.assert_array_equal(two.k2, [[60, 30, 15], [0, 0, 60]])
    assert not two.k1.any()
    with pytest.raises(ConfigError, match="square"):
        default_gains((0,), np.zeros((2, 3)))
    with pytest.raises(ConfigError, match="station index 3"):
        default_gains((3,), hops)


class TestGainsFile:
    def write(self, tmp_path: Path, text: str) -> Path:
        path = tmp_path / "gains.toml"
        path.write_text(text)
        return path

    def test_reads_matrices(self, tmp_path: Path) -> None:
        path = self.write(
            tmp_path,
            f'meters = ["M1", "M2"]\nstations = ["S1", "S2", "S3"]\nk1 = {K1}\nk2 = {K2}\n',
        )
        gains = load_gains(path, STATIONS, ("M1", "M2"))
        np.testing.assert_array_equal(gains.k1, K1)
        np.testing.assert_array_equal(gains.k2, K2)

    @pytest.mark.parametrize(
        ("text", "match"),
        [
            (f"k1 = {K1}\n", "missing keys \\['k2'\\]"),
            (f"k1 = {K1}\nk2 = {K2}\ngain = 3\n", "unknown keys \\['gain'\\]"),
            (f'meters = ["M2", "M1"]\nk1 = {K1}\nk2 = {K2}\n', "meters"),
            ("k1 = [[1, 2]]\nk2 = [[1, 2]]\n", "matrices are \\(1, 2\\)"),
            ("k1 = [[1, 2, 3], [1, 2]]\nk2 = [[1, 2, 3], [1, 2, 3]]\n", "matrix of numbers"),
            ("k1 = = 3", "not valid TOML"),
        ],
    )
    def test_bad_files(self, tmp_path: Path, text: str, match: str) -> None:
        with pytest.raises(ConfigError, match=match):
            load_gains(self.write(tmp_path, text), STATIONS, ("M1", "M2"))

    def test_missing_file(self, tmp_path: Path) -> None:
        with pytest.raises(ConfigError, match="does not exist"):
            load_gains(tmp_path / "none.toml", STATIONS, ("M1", "M2"))


class TestValidation:
    def test_gains(self) -> None:
        with pytest.raises(ConfigError, match="differ in shape"):
            MetalineGains([[1.0, 2.0]], [[1.0, 2.0, 3.0]])
        with pytest.raises(ConfigError, match="finite"):
            MetalineGains([[math.nan]], [[1.0]])
        with pytest.raises(ConfigError, match="matrix"):
            MetalineGains([1.0, 2.0], [1.0, 2.0])
        gains = MetalineGains(K1, K2)
        with pytest.raises(ValueError):
            gains.k1[0, 0] = 1.0  # read-only

    def test_design(self) -> None:
        for bad in ({"coupling": 1.5}, {"coupling_hops": -1}, {"k_r": 0.0}, {"k_p": -1.0}):
            with pytest.raises(ConfigError):
                MetalineDesign(**bad)  # type: ignore[arg-type]

    def test_config(self) -> None:
        gains = MetalineGains(K1, K2)
        with pytest.raises(ConfigError, match="shape"):
            MetalineConfig(("M1",), STATIONS, (0,), (15.0,) * 3, gains)
        with pytest.raises(ConfigError, match="meter_stations"):
            MetalineConfig(("M1", "M2"), STATIONS, (0, 3), (15.0,) * 3, gains)
        with pytest.raises(ConfigError, match="target_occupancy_pct"):
            MetalineConfig(("M1", "M2"), STATIONS, (0, 1), (15.0, 100.0, 15.0), gains)

    def test_caller_bugs_raise(self) -> None:
        law = metaline()
        with pytest.raises(MeasurementError, match="3 occupancies"):
            law.decide([15.0, 15.0], [900.0, 900.0])
        with pytest.raises(RateOutOfRangeError, match="last.applied"):
            law.decide([15.0] * 3, [900.0, 1900.0])
        assert np.isnan(law.previous_occupancy_pct).all()  # a failed step stores nothing


def test_output_always_in_bounds() -> None:
    rng = np.random.default_rng(0)
    law = metaline()
    values = [math.nan, math.inf, -1.0, 0.0, 150.0]
    for _ in range(300):
        occ = [float(rng.choice([*values, *rng.uniform(0, 100, 5)])) for _ in STATIONS]
        d = law.decide(occ, rng.uniform(200.0, 1800.0, 2).tolist())
        assert all(200.0 <= x <= 1800.0 for x in d.rates_veh_h)
        law.reset()
