"""Ramp chains per freeway from the SUMO network (rampnet.control.ramp_chains)."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import pytest

from rampnet.common.errors import ConfigError
from rampnet.common.scenario import load_scenario as load_scenario_file
from rampnet.control.ramp_chains import ramp_chains
from rampnet.networks import load_scenario


def test_corridor_is_one_chain() -> None:
    assert ramp_chains(load_scenario("corridor:3")) == ((0, 1, 2),)


def test_glendale_has_one_chain_per_freeway() -> None:
    scenario = load_scenario("glendale")
    chains = ramp_chains(scenario)
    names = [[scenario.meter_ids[i] for i in chain] for chain in chains]
    # the connectors (edge priority 2) do not join the mainlines (3) into the triangle's ring
    assert names == [
        ["CA-134E OR #1", "CA-134E OR #2", "CA-134E OR #3"],
        ["I-5N OR #2"],
        ["CA-2S OR #1", "CA-2S OR #2"],
    ]


def test_ring_of_one_road_class_is_refused(tmp_path: Path) -> None:
    # the same triangle with its connectors promoted to the mainlines' class: one ring road
    source = load_scenario("glendale").path.parent
    copy = tmp_path / "glendale"
    shutil.copytree(source, copy)
    net = copy / "glendale.net.xml"
    text = net.read_text()
    for connector in ("134E_to_2S", "2S_to_5N", "5N_to_134E"):
        head = f'<edge id="{connector}" '
        start = text.index(head)
        end = text.index(">", start)
        text = text[:start] + text[start:end].replace('priority="2"', 'priority="3"') + text[end:]
    net.write_text(text)
    with pytest.raises(ConfigError, match="ring of one road class"):
        ramp_chains(load_scenario_file(copy / "scenario.toml"))


def test_two_meters_leading_to_one_are_refused() -> None:
    # M1 and M2 both read S1: each one's next meter downstream is M3
    scenario = load_scenario("corridor:3")
    meters = list(scenario.meters)
    meters[1] = dataclasses.replace(meters[1], station="S1")
    with pytest.raises(ConfigError, match="all lead to meter 'M3'"):
        ramp_chains(dataclasses.replace(scenario, meters=tuple(meters)))
