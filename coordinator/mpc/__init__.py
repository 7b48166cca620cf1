"""Model predictive control of the ramp meters: the public entry point.

The study's MPC (the paper cited in README, its MPC section): quadratic tracking of the desired
occupancy ô over a horizon of N control steps with a terminal weight, a rate-change penalty,
soft occupancy bounds and hard rate bounds, on an identified
:class:`~rampnet.coordinator.model.DynamicsModel`.

* :class:`SQPMPC` (``sindyc-mpc``): SQP over OSQP for a nonlinear model (:mod:`.sqp`).
* :class:`LinearMPC` (``dmd-mpc``): one QP per step for an affine model (:mod:`.linear`).
* :class:`MPCConfig`, :class:`MPCResult`, :class:`MPCStatus`: settings and outcome
  (:mod:`.config`); a result checks itself (``res.is_optimal()``, ``res.check()``, which raises
  :class:`SolverError`), as does each QP solution it carries (:class:`QPSolution`,
  :mod:`.solution`).
* The CasADi/IPOPT reference lives in :mod:`rampnet.coordinator.mpc.reference` (imported on
  use only).

Typical use::

    mpc = SQPMPC(model, MPCConfig(horizon=4, target=15.0))
    res = mpc.solve(occupancy, last_rates)     # warm-started from the previous solve
    meters.apply(res.rates)                    # res.status says how the plan was obtained
"""

from __future__ import annotations

from rampnet.coordinator.mpc.config import MPCConfig, MPCResult, MPCStatus
from rampnet.coordinator.mpc.linear import LinearMPC
from rampnet.coordinator.mpc.solution import QPSolution, SolverError
from rampnet.coordinator.mpc.sqp import JACOBIAN_SPARSITY, SQPMPC, probe_sparsity

__all__ = [
    "JACOBIAN_SPARSITY",
    "LinearMPC",
    "MPCConfig",
    "MPCResult",
    "MPCStatus",
    "QPSolution",
    "SQPMPC",
    "SolverError",
    "probe_sparsity",
]
