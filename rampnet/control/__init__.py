"""Controllers as the command line names them, and one episode of one controller in this process.

A :class:`ControllerSpec` (``alinea+q``, ``hero``, ``sindyc-mpc:model.json@study``,
``policy:PATH`` …) builds a :class:`StepController` for a scenario; :func:`run_episode` runs it on
the SUMO world; :func:`preflight` checks every input of a run before anything starts. Trained
policies live in :mod:`rampnet.control.policies`.
"""

from rampnet.control.episode import EpisodeResult, run_episode
from rampnet.control.preflight import ModelVerdict, preflight
from rampnet.control.specs import ControllerSpec, parse_controllers
from rampnet.control.step_controllers import StepController, StepDecision

__all__ = [
    "ControllerSpec",
    "EpisodeResult",
    "ModelVerdict",
    "StepController",
    "StepDecision",
    "parse_controllers",
    "preflight",
    "run_episode",
]
