"""Tests of the local control laws (rampnet.agents.laws, rampnet.agents.queue_override).

Expected rates are computed by hand from the laws' formulas (in the docstrings of
:mod:`rampnet.agents.laws`, the study's and ALINEA's standard forms), so a wrong gain, sign,
clipping or state update changes an exact number.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rampnet.agents.laws import (
    LAW_NAMES,
    Alinea,
    AlineaParams,
    ControlLaw,
    Decision,
    FixedRate,
    FLAlinea,
    FLAlineaParams,
    LocalMeasurement,
    NoControl,
    PIAlinea,
    PIAlineaParams,
    check_applied_rate,
    make_law,
)
from rampnet.agents.queue_override import (
    QueueControl,
    QueueOverride,
    QueueOverrideParams,
    wait_limit_rate,
)
from rampnet.common.errors import ConfigError, RampnetError, RateOutOfRangeError
from rampnet.common.rates import RateBounds

BOUNDS = RateBounds()


def meas(occ: float = 15.0, flow: float = 4000.0, queue: float = 0.0) -> LocalMeasurement:
    return LocalMeasurement(occupancy_pct=occ, flow_veh_h=flow, queue_veh=queue)


def all_laws() -> list[ControlLaw]:
    return [
        NoControl(BOUNDS),
        FixedRate(700.0, BOUNDS),
        Alinea(BOUNDS),
        PIAlinea(BOUNDS),
        FLAlinea(3, BOUNDS),
        QueueOverride(Alinea(BOUNDS), queue_limit_veh=40.0, interval_s=120.0),
    ]


# ------------------------------------------------------------------------------------------
# Data types
# ------------------------------------------------------------------------------------------


class TestLocalMeasurement:
    def test_good_has_no_problems(self) -> None:
        assert meas(0.0, 0.0, 0.0).problems() == []
        assert meas(100.0, 9000.0, 80.0).problems() == []

    def test_not_validated_on_construction(self) -> None:
        m = LocalMeasurement(math.nan, -1.0, math.inf)
        assert math.isnan(m.occupancy_pct)

    def test_each_problem_named_with_value(self) -> None:
        problems = LocalMeasurement(math.nan, -5.0, math.inf).problems()
        assert problems == [
            "occupancy_pct=nan is not a number",
            "flow_veh_h=-5.0 is negative",
            "queue_veh=inf is not finite",
        ]

    def test_occupancy_above_100(self) -> None:
        assert meas(occ=100.5).problems() == ["occupancy_pct=100.5 is above 100 %"]

    def test_non_number(self) -> None:
        m = LocalMeasurement(None, 1.0, 1.0)  # type: ignore[arg-type]
        assert m.problems() == ["occupancy_pct=None is not a number"]

    def test_field_subset(self) -> None:
        m = LocalMeasurement(math.nan, -5.0, 3.0)
        assert m.problems(("flow_veh_h",)) == ["flow_veh_h=-5.0 is negative"]
        with pytest.raises(ValueError, match="speed"):
            m.problems(("speed",))


def test_decision_rejects_non_finite_rate() -> None:
    with pytest.raises(RateOutOfRangeError):
        Decision(math.nan)
    assert Decision(np.float64(900.0)).rate_veh_h == 900.0


# ------------------------------------------------------------------------------------------
# Individual laws
# ------------------------------------------------------------------------------------------


def test_no_control_is_dark() -> None:
    law = NoControl(BOUNDS)
    assert law.decide(meas(occ=40.0), 200.0) == Decision(1800.0)
    # uses no measurement: a broken detector changes nothing
    assert law.decide(meas(occ=math.nan), 900.0) == Decision(1800.0)
    assert NoControl(RateBounds(100.0, 1500.0)).decide(meas(), 500.0).rate_veh_h == 1500.0


class TestFixedRate:
    def test_constant(self) -> None:
        law = FixedRate(650.0, BOUNDS)
        assert law.decide(meas(occ=40.0), 1800.0) == Decision(650.0)
        assert law.decide(meas(occ=1.0), 200.0) == Decision(650.0)

    @pytest.mark.parametrize("rate", [199.9, 1800.1, math.nan, math.inf, "900"])
    def test_outside_bounds_rejected(self, rate: object) -> None:
        with pytest.raises(ConfigError, match="rate_veh_h"):
            FixedRate(rate, BOUNDS)  # type: ignore[arg-type]

    def test_bounds_inclusive(self) -> None:
        assert FixedRate(200.0).rate_veh_h == 200.0
        assert FixedRate(1800.0).rate_veh_h == 1800.0


class TestAlinea:
    def test_hand_computed_step(self) -> None:
        # 900 + 70 * (15 - 20) = 550
        assert Alinea(BOUNDS).decide(meas(occ=20.0), 900.0) == Decision(550.0)

    def test_below_target_raises_rate(self) -> None:
        # 900 + 70 * (15 - 10) = 1250
        assert Alinea(BOUNDS).decide(meas(occ=10.0), 900.0) == Decision(1250.0)

    def test_clipped_at_both_bounds(self) -> None:
        law = Alinea(BOUNDS)
        # 300 + 70 * (15 - 30) = -750 -> 200
        assert law.decide(meas(occ=30.0), 300.0) == Decision(200.0)
        # 1700 + 70 * (15 - 5) = 2400 -> 1800
        assert law.decide(meas(occ=5.0), 1700.0) == Decision(1800.0)

    def test_custom_params(self) -> None:
        law = Alinea(BOUNDS, AlineaParams(k_r=50.0, target_occupancy_pct=18.0))
        # 1000 + 50 * (18 - 22) = 800
        assert law.decide(meas(occ=22.0), 1000.0).rate_veh_h == 800.0

    def test_bumpless_from_applied_rate(self) -> None:
        law = Alinea(BOUNDS)
        assert law.decide(meas(occ=17.0), 1000.0).rate_veh_h == 860.0  # 1000 - 140
        # the MPC then applied 1234.5 veh/h; ALINEA resumes from that, not from its own 860
        assert law.decide(meas(occ=17.0), 1234.5).rate_veh_h == 1094.5  # 1234.5 - 140
        # no windup: after saturating at r_min, one good step moves off the bound at once
        assert law.decide(meas(occ=60.0), 200.0).rate_veh_h == 200.0
        assert law.decide(meas(occ=13.0), 200.0).rate_veh_h == 340.0  # 200 + 140

    def test_ignores_unused_fields(self) -> None:
        m = LocalMeasurement(20.0, math.nan, math.nan)
        assert Alinea(BOUNDS).decide(m, 900.0) == Decision(550.0)

    @pytest.mark.parametrize(
        ("occ", "text"),
        [
            (math.nan, "occupancy_pct=nan"),
            (math.inf, "occupancy_pct=inf"),
            (-math.inf, "occupancy_pct=-inf"),
            (-2.0, "occupancy_pct=-2.0"),
            (130.0, "occupancy_pct=130.0"),
        ],
    )
    def test_bad_occupancy_holds_and_reports(self, occ: float, text: str) -> None:
        d = Alinea(BOUNDS).decide(meas(occ=occ), 730.0)
        assert d.rate_veh_h == 730.0
        assert d.note is not None and text in d.note and "held" in d.note

    def test_good_step_has_no_note(self) -> None:
        assert Alinea(BOUNDS).decide(meas(occ=15.0), 900.0).note is None

    @pytest.mark.parametrize("bad", [-1.0, 0.0, math.nan, math.inf])
    def test_invalid_gain(self, bad: float) -> None:
        with pytest.raises(ConfigError, match="k_r"):
            AlineaParams(k_r=bad)

    @pytest.mark.parametrize("bad", [0.0, 100.0, -5.0, math.nan])
    def test_invalid_target(self, bad: float) -> None:
        with pytest.raises(ConfigError, match="target_occupancy_pct"):
            AlineaParams(target_occupancy_pct=bad)

    def test_params_type_checked(self) -> None:
        with pytest.raises(ConfigError):
            Alinea(BOUNDS, PIAlineaParams())  # type: ignore[arg-type]


class TestPIAlinea:
    def test_first_and_second_step(self) -> None:
        law = PIAlinea(BOUNDS)
        # first step, no P term: 900 + 70 * (15 - 20) = 550
        assert law.decide(meas(occ=20.0), 900.0) == Decision(550.0)
        assert law.previous_occupancy_pct == 20.0
        # second: 550 - 35 * (18 - 20) + 70 * (15 - 18) = 550 + 70 - 210 = 410
        assert law.decide(meas(occ=18.0), 550.0) == Decision(410.0)
        # third, from an MPC rate of 1000: 1000 - 35 * (16 - 18) + 70 * (15 - 16) = 1000
        assert law.decide(meas(occ=16.0), 1000.0) == Decision(1000.0)

    def test_custom_gains(self) -> None:
        law = PIAlinea(BOUNDS, PIAlineaParams(k_p=10.0, k_r=20.0, target_occupancy_pct=20.0))
        assert law.decide(meas(occ=25.0), 800.0).rate_veh_h == 700.0  # 800 + 20 * (-5)
        # 700 - 10 * (30 - 25) + 20 * (20 - 30) = 700 - 50 - 200 = 450
        assert law.decide(meas(occ=30.0), 700.0).rate_veh_h == 450.0

    def test_nan_holds_and_keeps_last_good_occupancy(self) -> None:
        law = PIAlinea(BOUNDS)
        assert law.decide(meas(occ=20.0), 900.0).rate_veh_h == 550.0
        held = law.decide(meas(occ=math.nan), 550.0)
        assert held.rate_veh_h == 550.0
        assert held.note is not None and "occupancy_pct=nan" in held.note
        assert law.previous_occupancy_pct == 20.0
        # next good step differences against 20 (the last good one), not NaN:
        # 550 - 35 * (17 - 20) + 70 * (15 - 17) = 550 + 105 - 140 = 515
        d = law.decide(meas(occ=17.0), 550.0)
        assert d == Decision(515.0)

    def test_nan_on_first_step_leaves_no_state(self) -> None:
        law = PIAlinea(BOUNDS)
        law.decide(meas(occ=-1.0), 900.0)
        assert law.previous_occupancy_pct is None
        assert law.decide(meas(occ=20.0), 900.0).rate_veh_h == 550.0  # still no P term

    def test_reset_forgets_previous_occupancy(self) -> None:
        law = PIAlinea(BOUNDS)
        law.decide(meas(occ=40.0), 900.0)
        law.reset()
        assert law.previous_occupancy_pct is None
        # without the reset this would be 550 - 35 * (20 - 40) = 1250
        assert law.decide(meas(occ=20.0), 900.0).rate_veh_h == 550.0

    def test_clipped_at_both_bounds(self) -> None:
        law = PIAlinea(BOUNDS)
        assert law.decide(meas(occ=40.0), 500.0).rate_veh_h == 200.0  # 500 - 1750
        # 1700 - 35 * (2 - 40) + 70 * (15 - 2) = 1700 + 1330 + 910 -> 1800
        assert law.decide(meas(occ=2.0), 1700.0).rate_veh_h == 1800.0

    def test_invalid_params(self) -> None:
        with pytest.raises(ConfigError, match="k_p"):
            PIAlineaParams(k_p=-1.0)
        assert PIAlineaParams(k_p=0.0).k_p == 0.0


class TestFLAlinea:
    def test_three_lanes(self) -> None:
        law = FLAlinea(3, BOUNDS)
        assert law.target_flow_veh_h == pytest.approx(4860.0)  # 0.9 * 1800 * 3
        # 900 + 1 * (4860 - 4500) = 1260
        assert law.decide(meas(flow=4500.0), 900.0).rate_veh_h == pytest.approx(1260.0)
        # 900 + (4860 - 5200) = 560
        assert law.decide(meas(flow=5200.0), 900.0).rate_veh_h == pytest.approx(560.0)

    def test_clipped_at_both_bounds(self) -> None:
        law = FLAlinea(3, BOUNDS)
        assert law.decide(meas(flow=6000.0), 900.0).rate_veh_h == 200.0  # 900 - 1140
        assert law.decide(meas(flow=1000.0), 900.0).rate_veh_h == 1800.0  # 900 + 3860

    def test_custom_params(self) -> None:
        law = FLAlinea(2, BOUNDS, FLAlineaParams(k_f=0.5, target_flow_veh_h_per_lane=1500.0))
        # 1000 + 0.5 * (3000 - 3400) = 800
        assert law.decide(meas(flow=3400.0), 1000.0).rate_veh_h == 800.0

    @pytest.mark.parametrize(
        ("flow", "text"),
        [(math.nan, "flow_veh_h=nan"), (math.inf, "flow_veh_h=inf"), (-1.0, "flow_veh_h=-1.0")],
    )
    def test_bad_flow_holds_and_reports(self, flow: float, text: str) -> None:
        d = FLAlinea(3, BOUNDS).decide(meas(flow=flow), 640.0)
        assert d.rate_veh_h == 640.0
        assert d.note is not None and text in d.note

    def test_uses_only_flow(self) -> None:
        d = FLAlinea(3, BOUNDS).decide(LocalMeasurement(math.nan, 4500.0, math.nan), 900.0)
        assert d.rate_veh_h == pytest.approx(1260.0) and d.note is None

    @pytest.mark.parametrize("lanes", [0, -1, 2.5, True, "3"])
    def test_invalid_lanes(self, lanes: object) -> None:
        with pytest.raises(ConfigError, match="n_lanes"):
            FLAlinea(lanes, BOUNDS)  # type: ignore[arg-type]

    def test_numpy_lane_count(self) -> None:
        assert FLAlinea(np.int64(4), BOUNDS).target_flow_veh_h == pytest.approx(6480.0)


# ------------------------------------------------------------------------------------------
# Queue override
# ------------------------------------------------------------------------------------------


class TestQueueOverride:
    def make(self, inner: ControlLaw | None = None) -> QueueOverride:
        return QueueOverride(inner or Alinea(BOUNDS), queue_limit_veh=40.0, interval_s=120.0)

    def test_inactive_below_limit(self) -> None:
        law = self.make()
        # first step, d = 900: r_q = (10 - 40) * 30 + 900 = 0 < ALINEA's 550
        assert law.decide(meas(occ=20.0, queue=10.0), 900.0) == Decision(550.0)
        # queue grew 10 -> 14 at 550 veh/h: d = 4 * 30 + 550 = 670,
        # r_q = (14 - 40) * 30 + 670 = -110 < ALINEA's 550 - 70 * 5 = 200 -> inner unchanged
        assert law.decide(meas(occ=20.0, queue=14.0), 550.0) == Decision(200.0)

    def test_engages_past_limit_with_hand_computed_rate(self) -> None:
        law = self.make()
        # first step, no w(k-1): d = r(k-1) = 900, r_q = (50 - 40) * 30 + 900 = 1200 > 550
        d = law.decide(meas(occ=20.0, queue=50.0), 900.0)
        assert d.rate_veh_h == 1200.0
        assert d.note is not None
        assert "queue override active" in d.note and "queue_veh=50" in d.note
        assert "limit 40" in d.note
        # queue 50 -> 56 at 1200 veh/h: d = 6 * 30 + 1200 = 1380,
        # r_q = (56 - 40) * 30 + 1380 = 1860 -> clipped to 1800
        d = law.decide(meas(occ=20.0, queue=56.0), 1200.0)
        assert d.rate_veh_h == 1800.0
        assert d.note is not None and "capped at r_max" in d.note
        # queue drained 56 -> 38 at 1800: d = -18 * 30 + 1800 = 1260,
        # r_q = (38 - 40) * 30 + 1260 = 1200 < ALINEA 1800 - 350 = 1450 -> inner wins
        assert law.decide(meas(occ=20.0, queue=38.0), 1800.0) == Decision(1450.0)

    def test_engages_when_queue_would_pass_limit(self) -> None:
        # queue 35 < 40, but growing 6 veh per interval: at ALINEA's rate it would pass 40
        law = self.make()
        law.decide(meas(occ=15.0, queue=29.0), 600.0)  # first step; ALINEA 600
        # d = (35 - 29) * 30 + 600 = 780; r_q = (35 - 40) * 30 + 780 = 630 > ALINEA 600
        d = law.decide(meas(occ=15.0, queue=35.0), 600.0)
        assert d.rate_veh_h == 630.0
        assert d.note is not None and "would reach 41.0 veh" in d.note

    def test_rate_is_max_of_inner_and_queue_rate(self) -> None:
        law = self.make(FixedRate(1500.0, BOUNDS))
        # r_q = (50 - 40) * 30 + 900 = 1200 < fixed 1500: the override never lowers a rate
        assert law.decide(meas(queue=50.0), 900.0) == Decision(1500.0)

    def test_nan_queue_holds_and_keeps_last_good_queue(self) -> None:
        law = self.make()
        law.decide(meas(occ=20.0, queue=30.0), 900.0)
        held = law.decide(meas(occ=20.0, queue=math.nan), 700.0)
        assert held.rate_veh_h == 700.0
        assert held.note is not None and "queue_veh=nan" in held.note
        assert law.previous_queue_veh == 30.0
        # two intervals since the good 30: d = (42 - 30) * 30 / 2 + 700 = 880,
        # r_q = (42 - 40) * 30 + 880 = 940 > ALINEA 700 - 350 = 350
        assert law.decide(meas(occ=20.0, queue=42.0), 700.0).rate_veh_h == 940.0

    def test_negative_queue_held(self) -> None:
        d = self.make().decide(meas(queue=-3.0), 800.0)
        assert d.rate_veh_h == 800.0 and d.note is not None and "queue_veh=-3.0" in d.note

    def test_inner_hold_still_protected_by_override(self) -> None:
        law = self.make()
        # ALINEA holds 900 (NaN occupancy); r_q = (50 - 40) * 30 + 900 = 1200
        d = law.decide(meas(occ=math.nan, queue=50.0), 900.0)
        assert d.rate_veh_h == 1200.0
        assert d.note is not None and "occupancy_pct=nan" in d.note
        assert "queue override active" in d.note
        # no override needed: the inner hold and its note pass through
        d = law.decide(meas(occ=math.nan, queue=0.0), 900.0)
        assert d.rate_veh_h == 900.0 and d.note is not None and "occupancy_pct=nan" in d.note

    def test_inner_state_tracks_through_wrapper_and_reset(self) -> None:
        inner = PIAlinea(BOUNDS)
        law = self.make(inner)
        law.decide(meas(occ=20.0, queue=50.0), 900.0)
        assert inner.previous_occupancy_pct == 20.0
        law.reset()
        assert inner.previous_occupancy_pct is None and law.previous_queue_veh is None
        # after reset: first step again, d = 900 -> r_q = 900 + (41 - 40) * 30 = 930
        assert law.decide(meas(occ=15.0, queue=41.0), 900.0).rate_veh_h == 930.0

    def test_bounds_from_inner(self) -> None:
        b = RateBounds(300.0, 1200.0)
        law = QueueOverride(Alinea(b), 40.0, 120.0)
        assert law.bounds is b
        assert law.decide(meas(occ=20.0, queue=80.0), 900.0).rate_veh_h == 1200.0

    def test_invalid_settings(self) -> None:
        with pytest.raises(ConfigError, match="interval_s"):
            QueueOverride(Alinea(BOUNDS), 40.0, 0.0)
        with pytest.raises(ConfigError, match="queue_limit_veh"):
            QueueOverride(Alinea(BOUNDS), -1.0, 120.0)
        with pytest.raises(ConfigError, match="inner"):
            QueueOverride("alinea", 40.0, 120.0)  # type: ignore[arg-type]
        assert QueueOverrideParams(0.0, 60.0).queue_limit_veh == 0.0


def test_queue_control_raises_any_proposed_rate() -> None:
    control = QueueControl(40.0, 120.0, BOUNDS)
    # first step, d = 900: r_q = (50 - 40) * 30 + 900 = 1200 over the proposed 300
    d = control.apply(Decision(300.0, "from elsewhere"), 50.0, 900.0, "metaline")
    assert d.rate_veh_h == 1200.0
    assert d.note is not None and "at the metaline rate 300" in d.note
    assert d.note.endswith("; metaline: from elsewhere")
    # below the limit the proposal passes unchanged: d = (44 - 50) * 30 + 1200 = 1020,
    # r_q = (44 - 40) * 30 + 1020 = 1140 < 1500
    assert control.apply(Decision(1500.0), 44.0, 1200.0, "x") == Decision(1500.0)
    held = control.apply(Decision(1500.0), math.nan, 1500.0, "x")
    assert held.rate_veh_h == 1500.0 and "queue_veh=nan" in (held.note or "")
    control.reset()
    assert control.previous_queue_veh is None
    with pytest.raises(ConfigError, match="RateBounds"):
        QueueControl(40.0, 120.0, (200.0, 1800.0))  # type: ignore[arg-type]


# ------------------------------------------------------------------------------------------
# Rules shared by every law
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("law", all_laws(), ids=lambda law: law.name)
@pytest.mark.parametrize("last", [math.nan, math.inf, -math.inf, 199.0, 1800.5, "900"])
def test_bad_last_applied_raises(law: ControlLaw, last: object) -> None:
    with pytest.raises(RateOutOfRangeError, match="last.applied"):
        law.decide(meas(), last)  # type: ignore[arg-type]


def test_bad_last_applied_leaves_state_untouched() -> None:
    law = PIAlinea(BOUNDS)
    with pytest.raises(RateOutOfRangeError):
        law.decide(meas(occ=30.0), math.nan)
    assert law.previous_occupancy_pct is None


def test_check_applied_rate() -> None:
    assert check_applied_rate(np.float64(200.0), BOUNDS) == 200.0
    with pytest.raises(RateOutOfRangeError, match="2000"):
        check_applied_rate(2000.0, BOUNDS)
    assert issubclass(RateOutOfRangeError, RampnetError)


@pytest.mark.parametrize("law", all_laws(), ids=lambda law: law.name)
def test_output_always_finite_and_in_bounds(law: ControlLaw) -> None:
    rng = np.random.default_rng(0)
    values = [math.nan, math.inf, -math.inf, -1.0, 0.0, 1e300, 150.0]
    for _ in range(300):
        m = LocalMeasurement(
            float(rng.choice([*values, *rng.uniform(0, 100, 5)])),
            float(rng.choice([*values, *rng.uniform(0, 9000, 5)])),
            float(rng.choice([*values, *rng.uniform(0, 120, 5)])),
        )
        last = float(rng.uniform(200.0, 1800.0))
        d = law.decide(m, last)
        assert math.isfinite(d.rate_veh_h)
        assert 200.0 <= d.rate_veh_h <= 1800.0


# ------------------------------------------------------------------------------------------
# Registry
# ------------------------------------------------------------------------------------------


class TestRegistry:
    def test_names(self) -> None:
        assert LAW_NAMES == ("none", "fixed", "alinea", "pi-alinea", "fl-alinea")

    @pytest.mark.parametrize(
        ("name", "params", "cls"),
        [
            ("none", {}, NoControl),
            ("fixed", {"rate_veh_h": 900.0}, FixedRate),
            ("alinea", {}, Alinea),
            ("pi-alinea", {"k_p": 20.0}, PIAlinea),
            ("fl-alinea", {"n_lanes": 3}, FLAlinea),
        ],
    )
    def test_builds_each(self, name: str, params: dict[str, object], cls: type) -> None:
        law = make_law(name, BOUNDS, **params)
        assert type(law) is cls and law.name == name and law.bounds is BOUNDS

    def test_params_reach_the_law(self) -> None:
        law = make_law("alinea", BOUNDS, k_r=50.0, target_occupancy_pct=18.0)
        assert law.decide(meas(occ=22.0), 1000.0).rate_veh_h == 800.0
        fl = make_law("fl-alinea", BOUNDS, n_lanes=2, k_f=0.5, target_flow_veh_h_per_lane=1500.0)
        assert fl.decide(meas(flow=3400.0), 1000.0).rate_veh_h == 800.0
        assert make_law("fixed", BOUNDS, rate_veh_h=650.0).decide(meas(), 900.0).rate_veh_h == 650

    def test_fresh_state_per_call(self) -> None:
        a = make_law("pi-alinea", BOUNDS)
        b = make_law("pi-alinea", BOUNDS)
        a.decide(meas(occ=30.0), 900.0)
        assert b.decide(meas(occ=20.0), 900.0).rate_veh_h == 550.0

    def test_unknown_name_lists_valid(self) -> None:
        with pytest.raises(ConfigError, match="'ALINEA'") as info:
            make_law("ALINEA", BOUNDS)
        for name in LAW_NAMES:
            assert name in str(info.value)

    def test_unknown_param_named_with_valid_list(self) -> None:
        with pytest.raises(ConfigError, match="gain") as info:
            make_law("alinea", BOUNDS, gain=70.0)
        assert "k_r" in str(info.value) and "target_occupancy_pct" in str(info.value)
        with pytest.raises(ConfigError, match="k_r"):
            make_law("none", BOUNDS, k_r=70.0)

    def test_missing_required_param(self) -> None:
        with pytest.raises(ConfigError, match="n_lanes"):
            make_law("fl-alinea", BOUNDS)
        with pytest.raises(ConfigError, match="rate_veh_h"):
            make_law("fixed", BOUNDS)

    @pytest.mark.parametrize(
        ("name", "params", "field"),
        [
            ("alinea", {"k_r": -70.0}, "k_r"),
            ("pi-alinea", {"target_occupancy_pct": 150.0}, "target_occupancy_pct"),
            ("fl-alinea", {"n_lanes": 0}, "n_lanes"),
            ("fl-alinea", {"n_lanes": 3, "k_f": math.nan}, "k_f"),
            ("fixed", {"rate_veh_h": 5000.0}, "rate_veh_h"),
        ],
    )
    def test_invalid_param_value(self, name: str, params: dict[str, object], field: str) -> None:
        with pytest.raises(ConfigError, match=field):
            make_law(name, BOUNDS, **params)

    def test_bounds_type_checked(self) -> None:
        with pytest.raises(ConfigError, match="RateBounds"):
            make_law("alinea", (200.0, 1800.0))  # type: ignore[arg-type]


def test_wait_limit_raises_the_rate_to_serve_the_queue_in_time() -> None:
    # limit 40 veh is far, but 30 vehicles at ALINEA's 600 veh/h: the last waits 180 s > 120 s
    law = QueueOverride(Alinea(BOUNDS), 40.0, 120.0, max_wait_s=120.0)
    d = law.decide(meas(occ=15.0, queue=30.0), 600.0)
    # first step: d = 600, r_q = (30 - 40) * 30 + 600 = 300; r_w = 30 * 3600 / 120 = 900
    assert d.rate_veh_h == 900.0
    assert d.note is not None and "would wait 180 s (limit 120 s)" in d.note
    assert "wait-limit rate 900.0 veh/h" in d.note
    # the storage floor above the wait floor: the note says the storage bound decided
    d = law.decide(meas(occ=15.0, queue=50.0), 900.0)
    # d = 20 * 30 + 900 = 1500, r_q = 10 * 30 + 1500 = 1800; r_w = 1500
    assert d.rate_veh_h == 1800.0 and d.note is not None and "limit 40 veh" in d.note
    # no wait limit: the storage rule only, as before
    plain = QueueOverride(Alinea(BOUNDS), 40.0, 120.0)
    assert plain.decide(meas(occ=15.0, queue=30.0), 600.0) == Decision(600.0)
    assert wait_limit_rate(30.0, 120.0) == 900.0
    with pytest.raises(ConfigError, match="max_wait_s"):
        QueueOverride(Alinea(BOUNDS), 40.0, 120.0, max_wait_s=0.0)
