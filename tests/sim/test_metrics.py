"""Metric definitions on hand-made measurements."""

from __future__ import annotations

import numpy as np
import pytest

from rampnet.common.errors import ConfigError
from rampnet.sim.measurement import IntervalMeasurement
from rampnet.sim.metrics import flow_gain_veh_h, run_metrics


def _m(
    k: int, occ, flow, rate, queue, served, ramp_time, tts, arrived, waits=None
) -> IntervalMeasurement:
    a = np.asarray
    extra = {} if waits is None else {
        "ramp_waits_s": (a(waits, float),), "oldest_wait_s": a([7.0 * k]),
        "max_queue_incl_backlog_veh": a(queue, float) + 3,
    }  # fmt: skip
    return IntervalMeasurement(
        k=k, t_start_s=120.0 * k, t_end_s=120.0 * (k + 1),
        occupancy_pct=a(occ, float), flow_veh_h=a(flow, float), speed_m_s=a([20.0, 20.0]),
        rate_veh_h=a(rate, float), dark=a([False]), green_share_pct=a(rate, float) * 2 / 36,
        queue_veh=a(queue, float), max_queue_veh=a(queue, float) + 1, backlog_veh=a([0.0]),
        discharged_veh=a(served, float), ramp_time_veh_s=a(ramp_time, float),
        tts_veh_h=tts, arrived_veh=arrived, running_veh=10, waiting_veh=0, teleports=0, **extra,
    )  # fmt: skip


def test_metrics_by_hand() -> None:
    ms = [
        _m(-1, [90, 90], [0, 0], [1800], [99], [99], [9999], 99.0, 99),  # burn-in: ignored
        _m(0, [10, 20], [1000, 2000], [600], [5], [20], [600], 1.5, 30),
        _m(1, [30, 15], [3000, 1000], [900], [9], [30], [1400], 2.5, 40),
    ]
    r = run_metrics(ms, ["S1", "S2"], ["M1"], 15.0)
    np.testing.assert_allclose(r.occ_dev_pct, [(5 + 15) / 2, (5 + 0) / 2])
    np.testing.assert_allclose(r.flow_veh_h, [2000, 1500])
    np.testing.assert_allclose(r.mean_rate_veh_h, [750])
    np.testing.assert_allclose(r.green_share_pct, [750 * 2 / 36])
    np.testing.assert_allclose(r.max_queue_veh, [10])
    np.testing.assert_allclose(r.ramp_time_per_served_s, [2000 / 50])
    s = r.summary()
    assert s["tts_veh_h"] == 4.0 and s["throughput_veh"] == 70
    assert s["mean_occ_dev_pct"] == pytest.approx(6.25)
    assert s["ramp_time_per_served_s"] == pytest.approx(40.0)
    assert r.steps == 2
    # measurements written before waits were measured: NaN, not 0 s
    assert np.isnan(r.wait_mean_s[0]) and np.isnan(s["ramp_wait_p95_s"])
    assert np.isnan(s["max_ramp_queue_incl_backlog_veh"])


def test_waits_per_vehicle_over_the_window() -> None:
    ms = [
        _m(-1, [15, 15], [0, 0], [900], [0], [0], [0], 0.0, 0, waits=[999.0]),  # burn-in
        _m(0, [15, 15], [0, 0], [900], [4], [2], [0], 0.0, 0, waits=[10.0, 30.0]),
        _m(1, [15, 15], [0, 0], [900], [8], [3], [0], 0.0, 0, waits=[50.0, 250.0, 70.0]),
    ]
    r = run_metrics(ms, ["S1", "S2"], ["M1"], 15.0, wait_limit_s=[60.0])
    waits = np.array([10.0, 30.0, 50.0, 250.0, 70.0])
    np.testing.assert_allclose(r.wait_mean_s, [waits.mean()])
    np.testing.assert_allclose(r.wait_p95_s, [np.percentile(waits, 95)])
    np.testing.assert_allclose(r.wait_max_s, [250.0])
    np.testing.assert_allclose(r.wait_over_limit_pct, [40.0])  # 250 and 70 of five
    np.testing.assert_allclose(r.oldest_wait_end_s, [7.0])
    np.testing.assert_allclose(r.max_queue_incl_backlog_veh, [11.0])
    s = r.summary()
    assert s["ramp_wait_mean_s"] == pytest.approx(waits.mean())
    assert s["ramp_wait_over_limit_pct"] == pytest.approx(40.0)
    assert s["max_ramp_queue_incl_backlog_veh"] == 11.0


def test_a_measurement_round_trips_its_waits() -> None:
    m = _m(0, [15, 15], [0, 0], [900], [4], [2], [0], 0.0, 0, waits=[10.25, 30.5])
    back = IntervalMeasurement.from_record(m.to_record())
    np.testing.assert_allclose(back.ramp_waits_s[0], [10.25, 30.5])
    old = {k: v for k, v in m.to_record().items() if k not in ("ramp_waits_s", "oldest_wait_s")}
    older = IntervalMeasurement.from_record(old)  # a record from before waits were measured
    assert len(older.ramp_waits_s) == 1 and older.ramp_waits_s[0].size == 0
    assert np.isnan(older.oldest_wait_s[0])


def test_per_station_targets() -> None:
    ms = [_m(0, [10, 20], [0, 0], [600], [0], [0], [0], 0.0, 0)]
    r = run_metrics(ms, ["S1", "S2"], ["M1"], np.array([10.0, 25.0]))
    np.testing.assert_allclose(r.occ_dev_pct, [0.0, 5.0])
    assert np.isnan(r.ramp_time_per_served_s[0])  # nobody served: undefined, not 0


def test_no_analysis_window_is_an_error() -> None:
    with pytest.raises(ConfigError, match="analysis window"):
        run_metrics([_m(-1, [1, 1], [0, 0], [600], [0], [0], [0], 0.0, 0)], ["a", "b"], ["m"], 15)


def test_flow_gain() -> None:
    np.testing.assert_allclose(flow_gain_veh_h(np.array([3000, 1000]), np.array([2500, 1200])),
                               [500, -200])  # fmt: skip
