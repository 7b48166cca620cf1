"""The district MPC on the bus (benchmarks/district_bus.py): one Zenoh process per district."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from rampnet.coordinator.districts.scheme import DistrictSettings

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "district_bus.py"
_spec = importlib.util.spec_from_file_location("district_bus", _PATH)
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


def test_the_districts_on_the_bus_take_the_in_process_decisions() -> None:
    model, config, split, states = bench.synthetic_case(8, 2, 4)
    settings = DistrictSettings(iterations=2, tolerance_pct=0.0, tolerance_veh_h=0.0)
    reference, records = bench.in_process(model, config, split, settings, states)
    bus = bench.bus_run(model, config, split, settings, states)
    assert bus["missing_plans"] == 0
    assert sum(n["late"] for n in bus["nodes"]) == 0
    assert np.array_equal(bus["rates"], reference)  # the same messages, the same plans
    # two districts, two iterations: a prediction each per iteration, and a plan each
    assert bus["boundary_messages_per_step"] == 4.0 == records[-1]["messages"]
    assert bus["bus_messages_per_step"] == 6.0
    assert all(n["steps"] == 4 for n in bus["nodes"]) and len(bus["latency_s"]) == 4
