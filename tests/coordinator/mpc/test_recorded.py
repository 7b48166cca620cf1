"""The SQP on states drawn from RECORDED glendale data, with the SINDYc model fitted on them.

``data/glendale_sindyc_states.npz`` (8 KB) holds

* 50 states (x(k) in %, u(k-1) in veh/h, float32; ``seed_k`` says which) drawn with seed 5 from
  the 90 states of the recorded ALINEA runs seeds 101-103 of the glendale study setup
  (``results/glendale_mpc/training/trajectories``);
* the SINDYc model fitted on seeds 101-102 with the study's settings
  (``results/glendale_mpc/models/sindyc.json``, coefficients as float32): validation rejected it,
  it is strongly nonlinear (its held-rate rollouts reach 1e20 % within four steps) and the MPC
  problem on it has many local optima — the hard nonconvex case of issue 5;
* ``ipopt_merit``: what :class:`~rampnet.coordinator.mpc.reference.IpoptMPC` (cold start: u_prev
  held and
  its rollout) reaches on each state for the default :class:`MPCConfig` (CasADi 3.8.2, IPOPT
  with MUMPS), re-checked here on a few states when CasADi is installed.

The full comparison on all 90 states (and the DMDc model) is ``benchmarks/mpc_vs_ipopt.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rampnet.coordinator.identification.sindyc import SINDYcModel
from rampnet.coordinator.mpc import SQPMPC, MPCConfig
from rampnet.coordinator.mpc.problem import rollout

DATA = Path(__file__).parent / "data" / "glendale_sindyc_states.npz"


@pytest.fixture(scope="module")
def recorded():
    with np.load(DATA) as d:
        data = {k: d[k] for k in d.files}
    model = SINDYcModel(
        station_ids=tuple(str(s) for s in data["station_ids"]),
        meter_ids=tuple(str(s) for s in data["meter_ids"]),
        coefficients=data["coefficients"].astype(np.float64),
        powers=data["powers"].astype(np.int64),
        u_scale=float(data["u_scale"]),
    )
    states = list(zip(data["x0"].astype(float), data["u_prev"].astype(float), strict=True))
    return model, states, data["ipopt_merit"]


@pytest.fixture(scope="module")
def sqp_runs(recorded):
    """Per state: the SQP's result and its last QP solution's rates, unclipped (veh/h)."""
    model, states, _ = recorded
    mpc = SQPMPC(model, MPCConfig())
    runs = []
    for x0, u_prev in states:
        res = mpc.solve(x0, u_prev, warm=False)
        runs.append((res, mpc.last_qp_rates))
    return runs


@pytest.fixture(scope="module")
def sqp_results(sqp_runs):
    return [res for res, _ in sqp_runs]


def test_bundled_ipopt_reference_is_reproduced(recorded) -> None:
    pytest.importorskip("casadi", reason="CasADi (test extra) is not installed")
    from rampnet.coordinator.mpc.reference import IpoptMPC

    model, states, ref = recorded
    ipopt = IpoptMPC.from_model(model, MPCConfig())
    for i in (0, 17, 33, 49):
        assert ipopt.solve(*states[i], warm=False).merit == pytest.approx(ref[i], rel=1e-3)


def test_sqp_plans_respect_the_bounds_on_recorded_states(recorded, sqp_runs) -> None:
    model, states, _ = recorded
    cfg = MPCConfig()
    # The returned plans are clipped into [r_min, r_max]; the QP's own solutions are not. OSQP
    # stops at a primal residual <= eps_abs + eps_rel * max(|Az|, |z|) in scaled rates; the
    # constraint values are occupancies up to ~100 % and scaled rates up to 18, so a QP rate may
    # leave its box by at most (eps_abs + 100 eps_rel) * rate_scale = 0.1 veh/h.
    slack = (cfg.osqp_eps_abs + 100.0 * cfg.osqp_eps_rel) * cfg.rate_scale
    lowest, highest = np.inf, -np.inf
    for (x0, u_prev), (res, qp_rates) in zip(states, sqp_runs, strict=True):
        assert res.ok, res.message
        assert qp_rates is not None and qp_rates.shape == res.u_plan.shape
        lowest, highest = min(lowest, qp_rates.min()), max(highest, qp_rates.max())
        assert qp_rates.min() >= cfg.r_min - slack and qp_rates.max() <= cfg.r_max + slack
        # the plan's states are its own rollout, and the merit counts their bound violations
        np.testing.assert_array_equal(res.x_pred, rollout(model, x0, res.u_plan))
        x = res.x_pred[1:]
        violation = np.maximum(x - cfg.x_max, 0.0) + np.maximum(cfg.x_min - x, 0.0)
        du = np.diff(np.vstack([u_prev, res.u_plan]), axis=0)
        extra = (
            cfg.du_regularisation / cfg.rate_scale**2 * np.sum(du**2)
            + cfg.slack_penalty * violation.sum()
            + cfg.slack_penalty_quadratic * np.sum(violation**2)
        )
        assert res.max_violation == pytest.approx(violation.max())
        assert res.merit - res.objective == pytest.approx(extra, rel=1e-9, abs=1e-9)
    # both rate bounds are active on these states: the check above is not vacuous
    assert lowest < cfg.r_min + 1.0 and highest > cfg.r_max - 1.0


def test_sqp_reaches_ipopt_on_most_recorded_states(recorded, sqp_results) -> None:
    """Measured: within 1 % of IPOPT or lower on 43 of 50 (lower on 28), worst 1.14x."""
    ratio = np.array([r.merit for r in sqp_results]) / recorded[2]
    assert np.sum(ratio <= 1.01) >= 40
    assert np.sum(ratio < 0.999) >= 20
    assert ratio.max() <= 1.5


@pytest.mark.xfail(
    strict=True,
    reason="known shortfall (issue 5, open): on the recorded glendale SINDYc model the SQP "
    "(multiple shooting where the rollout blows up, multi-start) is within 1 % of IPOPT or lower "
    "on 43 of these 50 recorded states (lower on 28) and up to 1.14x its objective on the rest; "
    "the bar is 1 % on all",
)
def test_sqp_within_one_percent_of_ipopt_on_all_recorded_states(recorded, sqp_results) -> None:
    ratio = np.array([r.merit for r in sqp_results]) / recorded[2]
    assert ratio.max() <= 1.01, f"SQP above IPOPT by up to {ratio.max() - 1:.1%}"


def test_sqp_within_one_percent_of_ipopt_on_the_shipped_validated_model(recorded) -> None:
    """On the validated SINDYc model the project ships for glendale (fitted on 7 recorded ALINEA
    runs with dither), the SQP meets the issue's bar on all 50 recorded states (benchmark: 90 of
    90, worst 1.001x, 1.3 ms against IPOPT's 27.6 ms median)."""
    pytest.importorskip("casadi", reason="CasADi (test extra) is not installed")
    from rampnet import networks
    from rampnet.coordinator.identification.model_io import load_model
    from rampnet.coordinator.mpc.reference import IpoptMPC

    model = load_model(networks.bundled_model("glendale", "sindyc"), require_accepted=True)
    _, states, _ = recorded
    cfg = MPCConfig()
    sqp, ipopt = SQPMPC(model, cfg), IpoptMPC.from_model(model, cfg)
    slack = (cfg.osqp_eps_abs + 100.0 * cfg.osqp_eps_rel) * cfg.rate_scale  # as above
    ratios = []
    for x0, u_prev in states:
        mine, ref = sqp.solve(x0, u_prev, warm=False), ipopt.solve(x0, u_prev, warm=False)
        qp_rates = sqp.last_qp_rates
        assert mine.ok and qp_rates is not None
        assert qp_rates.min() >= cfg.r_min - slack and qp_rates.max() <= cfg.r_max + slack
        ratios.append(mine.merit / ref.merit)
    assert max(ratios) <= 1.01, max(ratios)
