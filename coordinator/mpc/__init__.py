"""Model predictive control of the ramp meters: the public entry point.

The study's MPC (the paper cited in README, its MPC section): quadratic tracking of the desired
occupancy ô over a horizon of N control steps with a terminal weight, a rate-change penalty,
soft occupancy bounds and hard rate bounds, on an identified
:class:`~coordinator.model.DynamicsModel`.

* :class:`SQPMPC` (``sindyc-mpc``): SQP over OSQP for a nonlinear model (:mod:`.sqp`).
* :class:`LinearMPC` (``dmd-mpc``): one QP per step for an affine model (:mod:`.linear`).
* :class:`MPCConfig`, :class:`MPCResult`, :class:`MPCStatus`: settings and outcome
  (:mod:`.config`).
* The CasADi/IPOPT reference lives in :mod:`coordinator.mpc.reference` (imported on use only).

Typical use::

    mpc = SQPMPC(model, MPCConfig(horizon=4, target=15.0))
    res = mpc.solve(occupancy, last_rates)     # warm-started from the previous solve
    meters.apply(res.rates)                    # res.status says how the plan was obtained
"""

from __future__ import annotations

from coordinator.mpc.config import MPCConfig, MPCResult, MPCStatus
from coordinator.mpc.linear import LinearMPC
from coordinator.mpc.sqp import JACOBIAN_SPARSITY, SQPMPC, probe_sparsity

__all__ = [
    "JACOBIAN_SPARSITY",
    "LinearMPC",
    "MPCConfig",
    "MPCResult",
    "MPCStatus",
    "SQPMPC",
    "probe_sparsity",
]
