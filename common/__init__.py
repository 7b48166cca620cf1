"""The ground floor: what every other package may import and which imports nothing of the
project: the errors, the scenario schema and the wire layer (:mod:`rampnet.common.wire`)."""
