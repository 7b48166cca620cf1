"""The StepController conformance checks: every controller family passes, and each check fails.

No SUMO: the measurements are made up for ``corridor:3`` (and the toy scenario); the MPCs plan
on SINDYc and DMDc models fitted to the synthetic corridor (its stations S1-S3 and meters M1-M3
are ``corridor:3``'s), the policies are untrained PPO zips.
"""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest

from rampnet.agents.conformance import ConformanceError, ConformanceReport
from rampnet.common.scenario import Scenario
from rampnet.common.wire.protocol import SOURCES
from rampnet.control.conformance import (
    REGIMES,
    STEP_CHECKS,
    check_step_controller,
    synthetic_measurement,
    synthetic_measurements,
)
from rampnet.control.policies.controller import PolicyController, PolicySettings, settings_path
from rampnet.control.specs import ControllerSpec
from rampnet.control.step_controllers import (
    HeroController,
    LocalLawsController,
    MetalineController,
    MPCController,
    StepController,
    StepDecision,
)
from rampnet.coordinator.identification.dmdc import DMDcModel
from rampnet.coordinator.identification.model_io import save_model
from rampnet.coordinator.identification.sindyc import SINDYcConfig, SINDYcModel
from rampnet.coordinator.identification.synthetic import CorridorConfig, corridor_dataset
from rampnet.coordinator.identification.topology import topology_from_scenario
from rampnet.networks import load_scenario
from rampnet.sim.measurement import IntervalMeasurement
from rampnet.sim.observation import agent_observation_space
from tests.rampnet.policy_files import save_policy
from tests.scenario_files import toy_measurement, toy_scenario

#: One spec per controller family and variant; {sindyc}, {sindyc_local} (the local library, for
#: the district MPC), {dmdc}, {rate}, {residual} are files.
SPECS = [
    "none",
    "fixed:600",
    "alinea",
    "pi-alinea",
    "fl-alinea",
    "alinea+q",
    "pi-alinea+q",
    "fl-alinea+q",
    "fixed:600+q",
    "hero",
    "metaline",
    "metaline+q",
    "sindyc-mpc:{sindyc}",
    "sindyc-mpc:{sindyc}@study",
    "sindyc-mpc:{sindyc}+q",
    "dmd-mpc:{dmdc}",
    "dmd-mpc:{dmdc}@study",
    "district-mpc:{sindyc_local}:2",
    "policy:{rate}",
    "policy:{residual}",
]


@pytest.fixture(scope="module")
def corridor() -> Scenario:
    return load_scenario("corridor:3")


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """Model and policy files for the specs' placeholders."""
    out = tmp_path_factory.mktemp("conformance")
    data = corridor_dataset(CorridorConfig(n=3, steps=30), range(6))
    rate = save_policy(out / "rate.zip", agent_observation_space("local"), low=-2.0, high=3.0)
    residual = save_policy(out / "residual.zip", agent_observation_space("neighbours"))
    PolicySettings("residual", 300.0, "neighbours").write(settings_path(residual))
    return {
        "sindyc": save_model(SINDYcModel.fit(data, SINDYcConfig()), out / "sindyc.json"),
        "dmdc": save_model(DMDcModel.fit(data), out / "dmdc.json"),
        "sindyc_local": save_model(
            SINDYcModel.fit(
                data,
                SINDYcConfig(library="local"),
                topology_from_scenario(load_scenario("corridor:3")),
            ),
            out / "sindyc_local.json",
        ),  # fmt: skip
        "rate": rate,
        "residual": residual,
    }


def _spec(template: str, files: dict[str, Path]) -> ControllerSpec:
    return ControllerSpec.parse(template.format(**{k: str(v) for k, v in files.items()}))


@pytest.mark.parametrize("template", SPECS)
def test_every_controller_conforms(template: str, corridor: Scenario, files) -> None:
    spec = _spec(template, files)
    report = check_step_controller(
        spec.build(corridor), corridor, build=lambda: spec.build(corridor), steps=8
    )
    assert isinstance(report, ConformanceReport)
    assert report.checks == STEP_CHECKS and report.decisions == 16


@pytest.mark.parametrize("template", ["alinea+q", "dmd-mpc:{dmdc}", "policy:{rate}", "hero"])
def test_a_fresh_controller_conforms_against_its_deep_copy(
    template: str, corridor: Scenario, files
) -> None:
    controller = _spec(template, files).build(corridor)
    report = check_step_controller(controller, corridor, steps=5, seed=4)
    assert report.checks == STEP_CHECKS and report.decisions == 15


def test_the_specs_cover_every_step_controller(corridor: Scenario, files) -> None:
    def subclasses(cls: type) -> set[type]:
        found = set(cls.__subclasses__())
        return found.union(*(subclasses(c) for c in found)) if found else set()

    public = {c for c in subclasses(StepController) if not c.__name__.startswith("_")}
    public = {c for c in public if not c.__module__.startswith("tests.")}
    built = {type(_spec(t, files).build(corridor)) for t in SPECS}
    assert {LocalLawsController, HeroController, MetalineController, MPCController,
            PolicyController} <= built  # fmt: skip
    assert public <= built, public - built


@pytest.mark.parametrize("template", ["none", "fixed:600", "alinea", "pi-alinea", "fl-alinea"])
def test_controllers_conform_on_the_toy_scenario(template: str, tmp_path: Path) -> None:
    """Four stations (one with two loops), three meters (one without storage, so no ``+q``;
    its SUMO files are placeholders, so no network law)."""
    scenario = toy_scenario(tmp_path)
    spec = ControllerSpec.parse(template)
    report = check_step_controller(
        spec.build(scenario), scenario, build=lambda: spec.build(scenario)
    )
    assert report.checks == STEP_CHECKS


def test_given_measurements_are_decided_in_order(tmp_path: Path) -> None:
    scenario = toy_scenario(tmp_path)
    spec = ControllerSpec.parse("alinea")
    measurements = [toy_measurement(k=k) for k in range(3)]
    report = check_step_controller(
        spec.build(scenario), scenario, build=lambda: spec.build(scenario),
        measurements=measurements,
    )  # fmt: skip
    assert report.decisions == 6


def test_synthetic_measurements_are_closed_loop_and_span_congestion(corridor: Scenario) -> None:
    decided: list[np.ndarray] = []

    def decide(measurement: IntervalMeasurement) -> np.ndarray:
        rates = np.full(3, 200.0 + 100.0 * measurement.k)
        decided.append(rates)
        return rates

    sequence = synthetic_measurements(corridor, decide, 8, seed=1)
    assert len(sequence) == 8
    np.testing.assert_array_equal(sequence[0].rate_veh_h, np.full(3, 1800.0))
    for previous, measurement in zip(decided, sequence[1:], strict=False):
        np.testing.assert_array_equal(measurement.rate_veh_h, previous)
    congested = sequence[REGIMES.index("congested")]
    assert congested.occupancy_pct.max() == 100.0 and congested.occupancy_pct.min() == 0.0
    assert np.all(congested.ramp_queue_veh > 36.0)
    for m in sequence:
        assert m.occupancy_pct.shape == (3,) and m.queue_veh.shape == (3,)
        assert np.all((m.occupancy_pct >= 0.0) & (m.occupancy_pct <= 100.0))
        assert np.all(m.served_veh_h <= m.rate_veh_h)
        assert m.interval_s == 120.0
    again = synthetic_measurements(corridor, lambda m: np.full(3, 200.0 + 100.0 * m.k), 8, seed=1)
    for a, b in zip(sequence, again, strict=True):
        np.testing.assert_array_equal(a.occupancy_pct, b.occupancy_pct)


def test_an_unknown_regime_is_refused(corridor: Scenario) -> None:
    with pytest.raises(ConformanceError, match="regime"):
        synthetic_measurement(corridor, 0, np.full(3, 900.0), "gridlock", np.random.default_rng())


# -- broken controllers: each check catches its breach ----------------------------------------


class Broken(StepController):
    """ALINEA-ish rates of the corridor's three meters, broken by ``how``."""

    def __init__(self, how: str, seed: int | None = 0) -> None:
        self.how = how
        self._rng = random.Random(seed)

    def __repr__(self) -> str:
        return f"Broken({self.how!r})"

    def decide(self, measurement: IntervalMeasurement) -> StepDecision:
        rates = np.clip(measurement.rate_veh_h + 70.0 * (15.0 - measurement.occupancy_pct),
                        200.0, 1800.0)  # fmt: skip
        sources: tuple[str, ...] = ("local",) * 3
        notes: tuple[tuple[str, str], ...] = ()
        solver: dict[str, object] = {}
        if self.how == "above" and measurement.k == 2:
            rates = rates.copy()
            rates[1] = 1800.5
        elif self.how == "nan":
            rates = np.where(measurement.occupancy_pct == 0.0, np.nan, rates)
        elif self.how == "shape":
            rates = rates[:2]
        elif self.how == "list":
            rates = rates.tolist()  # type: ignore[assignment]
        elif self.how == "int":
            rates = rates.astype(int)
        elif self.how == "source":
            sources = ("local", "alien", "local")
        elif self.how == "source-list":
            sources = ["local"] * 3  # type: ignore[assignment]
        elif self.how == "note":
            notes = (("X9", "held"),)
        elif self.how == "empty-note":
            notes = (("M1", ""),)
        elif self.how == "status":
            solver = {"status": 3}
        elif self.how == "iterations":
            solver = {"status": "optimal", "iterations": -1}
        elif self.how == "time":
            solver = {"status": "optimal", "solve_time_s": float("nan")}
        elif self.how == "x_pred":
            solver = {"status": "optimal", "x_pred": np.zeros((2, 3))}
        elif self.how == "noisy":
            rates = np.clip(rates + self._rng.uniform(-5.0, 5.0), 200.0, 1800.0)
        elif self.how == "raises" and measurement.k == 3:
            raise KeyError("M2")
        elif self.how == "not-a-decision":
            return rates  # type: ignore[return-value]
        return StepDecision(rates, sources, notes, solver)


@pytest.mark.parametrize(
    ("how", "check", "says"),
    [
        ("above", "decision", "rates_veh_h[1] (M2) = 1800.5 veh/h is not finite within"),
        ("nan", "decision", "= nan veh/h"),
        ("shape", "decision", "not an ndarray of shape (3,)"),
        ("list", "decision", "rates_veh_h is list"),
        ("int", "decision", "not a float"),
        ("source", "decision", "sources[1] = 'alien' is not a source"),
        ("source-list", "decision", "is not a tuple of 3 sources"),
        ("note", "decision", "note ('X9', 'held') is not a (meter id"),
        ("empty-note", "decision", "note ('M1', '')"),
        ("status", "decision", "solver['status'] = 3"),
        ("iterations", "decision", "solver['iterations'] = -1"),
        ("time", "decision", "solver['solve_time_s'] = nan"),
        ("x_pred", "decision", "solver['x_pred'] is not a list"),
        ("raises", "decision", "decide(step k=3) raised KeyError"),
        ("not-a-decision", "decision", "not a StepDecision"),
        ("noisy", "deterministic", "a fresh build of Broken('noisy') decided differently"),
    ],
)
def test_a_broken_controller_fails_the_check_it_breaks(
    how: str, check: str, says: str, corridor: Scenario
) -> None:
    with pytest.raises(ConformanceError) as info:
        check_step_controller(Broken(how), corridor, build=lambda: Broken(how, seed=None))
    message = str(info.value)
    assert message.startswith(f"{check}:"), message
    assert says in message, message


def test_the_broken_controllers_base_conforms(corridor: Scenario) -> None:
    """The breaches above are the only thing wrong with them."""
    assert check_step_controller(Broken("fine"), corridor).checks == STEP_CHECKS


def test_bad_station_targets_fail_the_interface(corridor: Scenario) -> None:
    controller = Broken("fine")
    controller.station_targets_pct = np.array([15.0, 150.0, 15.0])
    with pytest.raises(ConformanceError, match=r"interface: station_targets_pct\[1\] = 150.0"):
        check_step_controller(controller, corridor)
    controller.station_targets_pct = np.array([15.0, 15.0])
    with pytest.raises(ConformanceError, match="shape"):
        check_step_controller(controller, corridor)


def test_not_a_controller_is_refused(corridor: Scenario) -> None:
    with pytest.raises(ConformanceError, match="is not a StepController"):
        check_step_controller(object(), corridor)  # type: ignore[arg-type]


def test_sources_checked_are_the_protocols() -> None:
    assert {"local", "mpc", "policy", "hero-master", "metaline"} <= set(SOURCES)
