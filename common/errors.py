"""The exception hierarchy shared by every rampnet package.

Each error subclasses :class:`RampnetError` and the built-in it behaves like, so callers can catch
either ``RampnetError`` or, say, ``ValueError``.
"""

from __future__ import annotations


class RampnetError(Exception):
    """Base class of every error rampnet raises on purpose."""


class ConfigError(RampnetError, ValueError):
    """A configuration value (TOML entry, command-line option, constructor argument) is invalid."""


class ScenarioError(ConfigError):
    """A scenario file is malformed or names something its SUMO network does not have."""


class NetworkBuildError(RampnetError, RuntimeError):
    """Building a bundled network (netconvert, route or detector generation) failed."""


class RateOutOfRangeError(RampnetError, ValueError):
    """A metering rate (veh/h) outside [r_min, r_max] or not finite was commanded."""


class MeasurementError(RampnetError, ValueError):
    """A measurement is unusable: NaN, infinite, negative or out of its physical range."""


class SimulationError(RampnetError, RuntimeError):
    """The SUMO simulation failed or was used out of order (e.g. stepped before reset)."""


class DatasetError(RampnetError, ValueError):
    """A trajectory or dataset is unusable: wrong shapes, NaN, out-of-range values, bad file."""


class ModelError(RampnetError, ValueError):
    """A model cannot be fitted, evaluated, saved or loaded (bad coefficients, bad model file)."""


class SolverError(ModelError):
    """An MPC or QP solve did not end optimal: its status, or a residual above its tolerance.

    A :class:`ModelError` (the model could not be turned into an optimal plan), so ``except
    ModelError`` catches it too.
    """


class ConformanceError(RampnetError, AssertionError):
    """A law or controller breaks its family's contract (the conformance checks).

    An ``AssertionError`` too, as PettingZoo's API tests raise; the message names the check, the
    inputs and the offending value.
    """


class ProtocolError(RampnetError, ValueError):
    """A bus message is unusable: not decodable, wrong schema, bad value, bad or no signature.

    Attributes
    ----------
    reason : str
        A short machine-readable reason (``malformed``, ``schema``, ``signature``, ``value`` …)
        under which receivers count rejected messages.
    """

    def __init__(self, message: str, reason: str = "malformed") -> None:
        super().__init__(message)
        self.reason = reason


class BusError(RampnetError, RuntimeError):
    """The Zenoh bus could not be opened, or a peer the run depends on is gone."""
