"""MPC configuration validation, result immutability and input checks."""

from __future__ import annotations

import numpy as np
import pytest

from rampnet.common.errors import ConfigError, MeasurementError, RampnetError, RateOutOfRangeError
from rampnet.coordinator.mpc import SQPMPC, MPCConfig, MPCResult, MPCStatus
from rampnet.coordinator.mpc.problem import Problem, check_u_prev, check_x0
from rampnet.coordinator.mpc.synthetic import corridor_model


def test_defaults_are_the_studys() -> None:
    cfg = MPCConfig()
    assert cfg.horizon == 4
    assert (cfg.q_weight, cfg.p_weight, cfg.r_weight, cfg.target) == (1.0, 1.0, 0.0, 15.0)
    assert (cfg.x_min, cfg.x_max, cfg.r_min, cfg.r_max) == (0.0, 80.0, 200.0, 1800.0)
    assert cfg.du_regularisation > 0


@pytest.mark.parametrize(
    "kwargs",
    [
        {"horizon": 0},
        {"horizon": 2.5},
        {"horizon": True},
        {"q_weight": -1.0},
        {"p_weight": [1.0, np.nan]},
        {"r_weight": [[1.0]]},
        {"target": []},
        {"x_min": 80.0, "x_max": 80.0},
        {"x_min": -1.0},
        {"r_min": 0.0},
        {"r_min": 1800.0, "r_max": 200.0},
        {"x_max": float("inf")},
        {"slack_penalty": 0.0},
        {"slack_penalty_quadratic": -1.0},
        {"du_regularisation": -1e-6},
        {"du_regularisation": 0.0},  # with r_weight = 0: only semidefinite
        {"rate_scale": 0.0},
        {"formulation": "dense"},
        {"max_iter": 0},
        {"tol_step": 0.0},
        {"tol_decrease": -1.0},
        {"tol_model": 0.0},
        {"globalisation": "filter"},
        {"trust_radius": 0.0},
        {"shooting": "direct"},
        {"tol_defect": 0.0},
        {"hessian": "bfgs"},
        {"hessian_dense_max": -1},
        {"starts": "r_min"},
        {"starts": ("r_min", "lowest")},
        {"random_starts": -1},
        {"starts_after": 0},
        {"screen_iter": 0},
        {"screen_keep": 0},
        {"armijo": 1.0},
        {"backtrack": 0.0},
        {"min_step": 1.5},
        {"osqp_eps_abs": 0.0},
        {"osqp_max_iter": 0},
        {"osqp_polish": 1},
        {"osqp_rho": -1.0},
        {"osqp_check_termination": -1},
        {"osqp_scaling": 1.5},
        {"osqp_adaptive_rho_interval": 0},
        {"osqp_adaptive_rho_interval": 2.5},
    ],
)
def test_invalid_config_raises(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        MPCConfig(**kwargs)


def test_vector_settings_are_normalised_and_frozen() -> None:
    cfg = MPCConfig(q_weight=np.array([1.0, 2.0]), target=[10, 20], r_weight=0.0)
    assert cfg.q_weight == (1.0, 2.0)
    assert cfg.target == (10.0, 20.0)
    hash(cfg)  # frozen and hashable
    with pytest.raises(AttributeError):
        cfg.horizon = 3  # type: ignore[misc]
    assert MPCConfig(du_regularisation=0.0, r_weight=1e-4).du_regularisation == 0.0


def test_vector_sizes_must_match_the_model() -> None:
    model = corridor_model(3)
    with pytest.raises(ConfigError, match="target has 2 entries"):
        SQPMPC(model, MPCConfig(target=[15.0, 15.0]))
    with pytest.raises(ConfigError, match="r_weight"):
        SQPMPC(model, MPCConfig(r_weight=[0.0, 0.0]))
    pr = Problem.build(MPCConfig(horizon=3, q_weight=[1, 2, 3], p_weight=5.0), 3, 3)
    np.testing.assert_array_equal(pr.stage_q, [[1, 2, 3], [1, 2, 3], [5, 5, 5]])


def test_model_shapes_are_checked() -> None:
    class Bad:
        station_ids = ("a", "b")
        meter_ids = ("r",)

        def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
            return np.zeros(3)

        def jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return np.eye(2), np.zeros((2, 1))

    with pytest.raises(ConfigError, match="predict has shape"):
        SQPMPC(Bad())
    with pytest.raises(ConfigError, match="not a DynamicsModel"):
        SQPMPC(object())  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("x0", "match"),
    [
        ([10.0, np.nan, 10.0], r"x0\[1\] = nan"),
        ([10.0, 10.0, -0.5], r"x0\[2\] = -0.5"),
        ([101.0, 10.0, 10.0], r"x0\[0\] = 101.0"),
        ([10.0, 10.0], r"shape \(3,\)"),
        ([10.0, np.inf, 10.0], r"x0\[1\] = inf"),
    ],
)
def test_bad_x0_rejected(x0: list, match: str) -> None:
    with pytest.raises(MeasurementError, match=match):
        check_x0(x0, 3)
    mpc = SQPMPC(corridor_model(3))
    with pytest.raises(MeasurementError, match=match):
        mpc.solve(x0, [500.0] * 3)


@pytest.mark.parametrize(
    ("u_prev", "match"),
    [
        ([500.0, 199.0, 500.0], r"u_prev\[1\] = 199.0"),
        ([500.0, 500.0, 1900.0], r"u_prev\[2\] = 1900.0"),
        ([np.nan, 500.0, 500.0], r"u_prev\[0\] = nan"),
        ([500.0, 500.0], r"shape \(3,\)"),
    ],
)
def test_bad_u_prev_rejected(u_prev: list, match: str) -> None:
    mpc = SQPMPC(corridor_model(3))
    with pytest.raises(RateOutOfRangeError, match=match):
        mpc.solve([20.0] * 3, u_prev)
    with pytest.raises(RampnetError):
        check_u_prev(u_prev, 3, 200.0, 1800.0)


def test_u_prev_rounding_is_clipped() -> None:
    u = check_u_prev([1800.0 + 1e-9, 200.0 - 1e-9], 2, 200.0, 1800.0)
    np.testing.assert_array_equal(u, [1800.0, 200.0])


def test_result_is_immutable_and_status_ok() -> None:
    res = MPCResult(rates=np.ones(2), u_plan=np.ones((3, 2)), x_pred=np.ones((4, 5)),
                    objective=1.0, merit=1.0, max_violation=0.0, status=MPCStatus.MAX_ITER,
                    iterations=1, qp_iterations=3, qp_setups=0, solve_time=1e-3)  # fmt: skip
    with pytest.raises(ValueError):
        res.rates[0] = 5.0
    with pytest.raises(AttributeError):
        res.status = MPCStatus.OPTIMAL  # type: ignore[misc]
    assert res.ok
    assert not MPCStatus.SOLVER_ERROR.ok and not MPCStatus.INFEASIBLE.ok
    assert MPCStatus.OPTIMAL.ok and MPCStatus.STALLED.ok


@pytest.mark.parametrize("interval", [1, 50])
def test_the_rho_update_interval_reaches_osqp(interval: int) -> None:
    """The setting is what OSQP runs with (a setup would silently drop an unknown name)."""
    mpc = SQPMPC(corridor_model(3), MPCConfig(osqp_adaptive_rho_interval=interval))
    assert mpc.solve([30.0, 25.0, 20.0], [900.0, 900.0, 900.0]).ok
    assert mpc._qp._solver.settings.adaptive_rho_interval == interval
