"""District MPC: the network's MPC split into districts that exchange boundary predictions.

* :mod:`.split`: the districts (:func:`split_districts`, :class:`DistrictSplit`), each with its
  own stations and meters and its boundary (the neighbours' stations and meters its model reads).
* :mod:`.model`: a district's model, the identified network-local model restricted to its
  stations, the boundary's trajectories over the horizon as known exogenous inputs.
* :mod:`.scheme`: the distributed MPC, districts iterating Jacobi (parallel) or Gauss-Seidel
  (sequential) on each other's boundary predictions
  (:class:`~rampnet.common.wire.protocol.BoundaryPrediction`).
"""

from __future__ import annotations
