"""The SQP against an independent solver: the same NLP in CasADi, solved by IPOPT.

Skipped when CasADi (a test extra) is not installed. The states are random draws; recorded
``glendale`` states can be added through :func:`_states` once recorded data exists.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("casadi", reason="CasADi (test extra) is not installed: no IPOPT reference")

from rampnet.common.errors import ConfigError  # noqa: E402
from rampnet.coordinator.mpc import SQPMPC, LinearMPC, MPCConfig, MPCStatus  # noqa: E402
from rampnet.coordinator.mpc.reference import IpoptMPC, casadi_available  # noqa: E402
from rampnet.coordinator.mpc.synthetic import AffineModel, glendale_like_model  # noqa: E402
from tests.coordinator.mpc.test_sqp import TwoStationModel  # noqa: E402


def _states(n: int, m: int, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """(x0, u_prev) pairs: occupancies 0..90 % (some above x_max = 80 %), rates 200..1800."""
    rng = np.random.default_rng(seed)
    return [(rng.uniform(0.0, 90.0, n), rng.uniform(200.0, 1800.0, m)) for _ in range(count)]


def _assert_bounds(res, cfg: MPCConfig, ref) -> None:  # noqa: ANN001
    assert np.all(res.u_plan >= cfg.r_min) and np.all(res.u_plan <= cfg.r_max)
    assert res.max_violation <= ref.max_violation + 1e-3  # states within bounds up to slack


@pytest.mark.parametrize("seed", [3, 11])
def test_sqp_matches_ipopt_on_glendale_sized_model(seed: int) -> None:
    model = glendale_like_model(seed=seed)
    cfg = MPCConfig()
    sqp, ipopt = SQPMPC(model, cfg), IpoptMPC.from_model(model, cfg)
    ratios = []
    for x0, u_prev in _states(8, 6, 50, seed):
        a = sqp.solve(x0, u_prev, warm=False)
        b = ipopt.solve(x0, u_prev, warm=False)
        assert b.status is MPCStatus.OPTIMAL, b.message
        assert a.status is MPCStatus.OPTIMAL, a.message
        assert a.merit <= 1.01 * b.merit
        assert a.objective <= 1.01 * b.objective or a.merit <= b.merit
        _assert_bounds(a, cfg, b)
        ratios.append(a.merit / b.merit)
    assert np.median(ratios) < 1.0 + 1e-4  # typically equal to ~1e-6


def test_sqp_matches_ipopt_in_receding_horizon() -> None:
    model = glendale_like_model(seed=5)
    cfg = MPCConfig(horizon=5, target=np.linspace(12, 20, 8))
    sqp, ipopt = SQPMPC(model, cfg), IpoptMPC.from_model(model, cfg)
    rng = np.random.default_rng(9)
    x, u = rng.uniform(15, 60, 8), np.full(6, 1000.0)
    for _ in range(20):
        a, b = sqp.solve(x, u), ipopt.solve(x, u)
        assert a.ok and b.status is MPCStatus.OPTIMAL
        assert a.merit <= 1.01 * b.merit
        _assert_bounds(a, cfg, b)
        u = np.asarray(a.rates)
        x = np.clip(model.predict(x, u) + rng.normal(0, 1.0, 8), 0, 100)


def test_slack_problem_matches_ipopt() -> None:
    model = TwoStationModel()
    cfg = MPCConfig(x_max=20.0)
    x0, u_prev = np.array([95.0, 20.0]), np.array([1000.0, 1000.0])
    a = SQPMPC(model, cfg).solve(x0, u_prev)
    b = IpoptMPC.from_model(model, cfg).solve(x0, u_prev)
    assert a.max_violation > 0 and b.max_violation > 0
    assert a.merit <= 1.001 * b.merit
    assert a.max_violation == pytest.approx(b.max_violation, rel=1e-3, abs=1e-3)


def test_linear_mpc_matches_ipopt() -> None:
    a_mat = np.array([[0.55, 0.0, 0.05], [0.2, 0.5, 0.05], [0.0, 0.2, 0.5]])
    b_mat = np.diag([0.01, 0.008, 0.012])
    model = AffineModel(a_mat, b_mat, np.array([2.0, 1.5, 1.0]))
    cfg = MPCConfig()
    lin, ipopt = LinearMPC(model, cfg), IpoptMPC.from_model(model, cfg)
    for x0, u_prev in _states(3, 3, 10, 0):
        ra, rb = lin.solve(x0, u_prev, warm=False), ipopt.solve(x0, u_prev, warm=False)
        assert ra.status is MPCStatus.OPTIMAL
        assert ra.merit <= rb.merit * (1 + 2e-4) + 1e-6


def test_reference_needs_casadi_step() -> None:
    assert casadi_available()

    class NoStep:
        station_ids = ("a",)
        meter_ids = ("r",)

    with pytest.raises(ConfigError, match="casadi_step"):
        IpoptMPC.from_model(NoStep())  # type: ignore[arg-type]


def test_ipopt_from_a_given_plan_and_the_exact_hessian_sqp() -> None:
    """IPOPT started at the SQP's plan stays there (a local optimum); the exact-Hessian SQP and
    multiple shooting reach the same objective as IPOPT on a mildly nonlinear model."""
    model = glendale_like_model(seed=3)
    cfg = MPCConfig()
    ipopt = IpoptMPC.from_model(model, cfg)
    for x0, u_prev in _states(8, 6, 4, 5):
        ref = ipopt.solve(x0, u_prev, warm=False)
        for opts in ({}, {"hessian": "exact"}, {"shooting": "multiple"}):
            res = SQPMPC(model, MPCConfig(**opts)).solve(x0, u_prev, warm=False)
            assert res.ok, res.message
            assert res.merit <= ref.merit * 1.001
            _assert_bounds(res, cfg, ref)
        polished = ipopt.solve(x0, u_prev, u_init=res.u_plan)
        assert polished.merit == pytest.approx(res.merit, rel=1e-3)
    with pytest.raises(ValueError):
        ipopt.solve(x0, u_prev, u_init=np.zeros((2, 6)))


@pytest.mark.parametrize("qpsol", ["osqp", "qrqp"])
def test_casadi_sqpmethod_reaches_ipopt_on_the_same_nlp(qpsol: str) -> None:
    """CasADi's own SQP on IpoptMPC's NLP (the benchmark's second anchor) lands on IPOPT's
    optimum; its rates as returned (before clipping) stay inside the bounds to 1e-6 veh/h."""
    from rampnet.coordinator.mpc.reference import CasadiSQPMPC

    model = glendale_like_model(seed=3)
    cfg = MPCConfig()
    ipopt = IpoptMPC.from_model(model, cfg)
    anchor = CasadiSQPMPC.from_model(model, cfg, qpsol=qpsol)
    for x0, u_prev in _states(8, 6, 5, 21):
        a, b = anchor.solve(x0, u_prev, warm=False), ipopt.solve(x0, u_prev, warm=False)
        assert a.status is MPCStatus.OPTIMAL and b.status is MPCStatus.OPTIMAL, a.message
        assert a.merit == pytest.approx(b.merit, rel=1e-6)
        raw = anchor.last_rates
        assert raw is not None and raw.shape == a.u_plan.shape
        assert raw.min() >= cfg.r_min - 1e-6 and raw.max() <= cfg.r_max + 1e-6
    failed = CasadiSQPMPC.from_model(model, cfg, qpsol=qpsol, sqp_options={"max_iter": 1})
    res = failed.solve(*_states(8, 6, 1, 4)[0], warm=False)
    assert res.status is not MPCStatus.OPTIMAL  # a failed solve says so
