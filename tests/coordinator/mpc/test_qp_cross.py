"""The QPs through qpsolvers (``MPCConfig.qp_solver``) against the direct OSQP path.

On the study problem (``study()``: Q = P = I, R = 0, N = 4) with the shipped glendale models
and recorded glendale states (``data/glendale_sindyc_states.npz``), Clarabel through qpsolvers
and OSQP give the same plans: to 0.05 veh/h and 1e-7 in the merit when OSQP solves to 1e-7 with
polishing (measured: 0.0012 veh/h SQP, 0.022 veh/h linear MPC); with OSQP's production
tolerances (1e-5, no polishing) the first moves to 2 veh/h (measured 1.2) and the merits to 1e-3
(measured 4e-4). Beyond the first move the plans may differ by more at the default tolerances:
with R = 0 the objective is nearly flat in the later stages' rates (measured up to 268 veh/h
apart at a merit 4e-4 apart).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from rampnet import networks
from rampnet.common.errors import ConfigError
from rampnet.coordinator.identification.model_io import load_model
from rampnet.coordinator.mpc import SQPMPC, LinearMPC, MPCConfig
from rampnet.coordinator.mpc.config import study
from rampnet.coordinator.mpc.qp_cross import QpsolversQP, check_backend

pytest.importorskip("clarabel", reason="Clarabel (test extra) is not installed")

DATA = Path(__file__).parent / "data" / "glendale_sindyc_states.npz"
ACCURATE_OSQP = {"osqp_eps_abs": 1e-7, "osqp_eps_rel": 1e-7, "osqp_polish": True,
                 "osqp_max_iter": 100_000}  # fmt: skip


@pytest.fixture(scope="module")
def states() -> list[tuple[np.ndarray, np.ndarray]]:
    with np.load(DATA) as d:
        pairs = list(zip(d["x0"].astype(float), d["u_prev"].astype(float), strict=True))
    return pairs[::5]  # 10 of the 50 recorded states


def _compare(mpc_class, kind: str, states, osqp_settings: dict) -> tuple[float, float, float]:
    model = load_model(networks.bundled_model("glendale", kind))
    direct = mpc_class(model, study(**osqp_settings))
    cross = mpc_class(model, study(qp_solver="clarabel"))
    plan = first = merit = 0.0
    for x0, u_prev in states:
        a, b = direct.solve(x0, u_prev, warm=False), cross.solve(x0, u_prev, warm=False)
        assert a.ok and b.ok, (a.message, b.message)
        assert "clarabel" in b.message or mpc_class is SQPMPC
        plan = max(plan, float(np.abs(a.u_plan - b.u_plan).max()))
        first = max(first, float(np.abs(a.rates - b.rates).max()))
        merit = max(merit, abs(a.merit - b.merit) / b.merit)
    return plan, first, merit


@pytest.mark.parametrize(("mpc_class", "kind"), [(SQPMPC, "sindyc"), (LinearMPC, "dmdc")])
def test_same_plans_as_accurate_osqp(mpc_class, kind, states) -> None:
    plan, _, merit = _compare(mpc_class, kind, states, ACCURATE_OSQP)
    assert plan <= 0.05, f"plans {plan:.3g} veh/h apart"
    assert merit <= 1e-7


@pytest.mark.parametrize(("mpc_class", "kind"), [(SQPMPC, "sindyc"), (LinearMPC, "dmdc")])
def test_same_first_moves_as_production_osqp(mpc_class, kind, states) -> None:
    _, first, merit = _compare(mpc_class, kind, states, {})
    assert first <= 2.0, f"first moves {first:.3g} veh/h apart"
    assert merit <= 1e-3


def test_duals_follow_osqps_convention() -> None:
    """A small QP with equality, one- and two-sided rows, active at both ends."""
    p = sp.csc_matrix(np.triu([[4.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 1.0]]))
    q = np.array([-8.0, 3.0, -1.0])
    a = sp.csc_matrix([[1.0, 1.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    lo = np.array([1.0, -np.inf, 0.0, -1.0])
    hi = np.array([1.0, 0.5, np.inf, 1.0])
    ref = osqp.OSQP()
    ref.setup(p, q, a, lo, hi, eps_abs=1e-10, eps_rel=1e-10, polishing=True, verbose=False)
    want = ref.solve(raise_error=True)
    mine = QpsolversQP("clarabel")
    mine.setup(p, q, a, lo, hi)
    got = mine.solve()
    assert got.info.status_val == osqp.SolverStatus.OSQP_SOLVED
    np.testing.assert_allclose(got.x, want.x, atol=1e-7)
    np.testing.assert_allclose(got.y, want.y, atol=1e-6)
    assert got.y[1] > 0 and got.y[2] < 0  # the upper row 2 and the lower row 3 are active
    # updated values in the same sparsity pattern (what the SQP sends each iteration)
    q2, px2 = np.array([1.0, -6.0, 0.0]), 2.0 * p.data  # (OSQP writes updates into p itself)
    ref.update(q=q2, Px=px2)
    mine.update(q=q2, Px=px2)
    np.testing.assert_allclose(mine.solve().x, ref.solve(raise_error=True).x, atol=1e-7)


def test_qp_solver_is_validated() -> None:
    assert MPCConfig().qp_solver == "osqp"
    assert check_backend("clarabel") == "clarabel"
    with pytest.raises(ConfigError, match="qp_solver.*'nope'"):
        MPCConfig(qp_solver="nope")
    with pytest.raises(ConfigError, match="qp_solver"):
        MPCConfig(qp_solver=3)  # type: ignore[arg-type]
