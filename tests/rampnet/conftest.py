"""Fixtures of the application tests."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from rampnet.compare.run import run_comparison
from rampnet.control.specs import ControllerSpec
from rampnet.launch.config import LaunchConfig
from rampnet.launch.run import launch
from rampnet.networks import load_scenario


@pytest.fixture(scope="session")
def single_models(tmp_path_factory):
    """In-process MPC runs on `single`, with models identified from ALINEA training runs.

    Fitted on one seed's 8 samples, the SINDYc model has more terms than its data carry and its
    validation rejects it (``models/sindyc.rejected.json``; ``runs.json`` names the files); the
    tests need its plans, not its quality, so it runs with ``allow_rejected``.
    """
    scenario = load_scenario("single").with_control(duration_s=960.0, burn_in_s=360.0)
    out = tmp_path_factory.mktemp("inproc")
    comparison = run_comparison(scenario, [ControllerSpec.parse(c) for c in
                                           ("sindyc-mpc", "dmd-mpc", "sindyc-mpc@study")],
                                [1], out,
                                train_seeds=(101, 102, 103), progress=False,
                                allow_rejected=True)  # fmt: skip
    return scenario, out, {r.controller: r for r in comparison.results}


@dataclass(frozen=True)
class BusTiming:
    """Wall times of the distributed system on this machine, as loaded as it is now, and the
    timeouts the timing-sensitive tests derive from them (instead of fixed races).

    Attributes
    ----------
    step_s : float
        Worst time from the bridge publishing a measurement to the agent's applied rate
        arriving, plan included, in one fault-free run (s).
    startup_s : float
        From spawning the agents and the coordinator to every liveliness token (s).
    """

    step_s: float
    startup_s: float

    def plan_timeout_s(self, least_s: float = 1.0) -> float:
        """An agent's wait for a plan: 20 worst steps, at least ``least_s`` (LaunchConfig's
        default 1 s)."""
        return max(least_s, 20.0 * self.step_s)

    @property
    def margin_s(self) -> float:
        """The bridge's wait past the plan timeout: 40 worst steps, at least 2 s (LaunchConfig's
        default deadline is its default plan timeout + 2 s)."""
        return max(2.0, 40.0 * self.step_s)

    def restart_pace_s(self, least_s: float) -> float:
        """Pace per step that gives a restarted process two start-ups per step (s)."""
        return max(least_s, 2.0 * self.startup_s)


@pytest.fixture(scope="session")
def bus_timing(single_models, tmp_path_factory) -> BusTiming:
    """One fault-free distributed run of `single` (DMD-MPC), measured."""
    scenario, models, _ = single_models
    spec = ControllerSpec.parse(f"dmd-mpc:{models / 'models' / 'dmdc.json'}")
    out = launch(scenario, LaunchConfig(spec, seed=1, bridge_grace_s=2.0),
                 tmp_path_factory.mktemp("timing"), progress=False)  # fmt: skip
    assert out.distributed["sources"]["mpc"] == scenario.control.steps  # a sound run
    return BusTiming(out.distributed["latency_s"]["max"], out.distributed["startup_s"])
