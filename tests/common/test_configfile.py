"""Config dataclasses to JSON files and back: equal objects, clear errors naming field and value."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import pytest

from rampnet.common.configfile import (
    config_from_dict,
    config_to_dict,
    default_of,
    read_config,
    write_config,
)
from rampnet.common.errors import ConfigError
from rampnet.common.wire.bus import BusConfig
from rampnet.common.wire.faults import FaultSpec


@dataclass(frozen=True)
class Inner:
    rate: float = 600.0
    kind: Literal["a", "b"] = "a"

    def __post_init__(self) -> None:
        if not 0 < self.rate <= 1800:
            raise ConfigError(f"rate must be in (0, 1800] veh/h, got {self.rate!r}")


@dataclass(frozen=True)
class Outer:
    name: str
    inner: Inner = field(default_factory=Inner)
    bus: BusConfig = field(default_factory=BusConfig)
    faults: FaultSpec | None = None
    path: Path | None = None
    steps: tuple[int, ...] = ()


def sample() -> Outer:
    return Outer(
        name="x",
        inner=Inner(rate=900.0, kind="b"),
        bus=BusConfig(mode="client", connect=("tcp/127.0.0.1:7447",), multicast_scouting=False),
        faults=FaultSpec(drop=0.25, types=("plan",), stall_s=1.5, stall_steps=(3, 4)),
        path=Path("/tmp/model.json"),
        steps=(1, 2, 3),
    )


def test_a_config_round_trips_through_its_file(tmp_path) -> None:
    config = sample()
    path = write_config(tmp_path / "sub" / "outer.json", config)
    data = json.loads(path.read_text())
    assert data["path"] == "/tmp/model.json" and data["faults"]["stall_steps"] == [3, 4]
    back = read_config(path, Outer)
    assert back == config and isinstance(back.path, Path) and back.steps == (1, 2, 3)
    assert config_from_dict(Outer, config_to_dict(config)) == config


def test_fields_left_out_take_their_defaults_and_ints_serve_as_floats() -> None:
    assert config_from_dict(Outer, {"name": "y", "inner": {"rate": 700}}) == Outer(
        "y", Inner(700.0)
    )


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"inner": {"rate": 5000.0}}, "rate must be in (0, 1800] veh/h, got 5000.0"),
        ({"inner": {"rate": "fast"}}, "field 'inner.rate' = 'fast' is not float"),
        ({"inner": {"rate": True}}, "field 'inner.rate' = True is not float"),
        ({"inner": {"kind": "c"}}, "field 'inner.kind' = 'c' is not one of 'a', 'b'"),
        ({"bus": {"mode": "star"}}, "field 'bus.mode' = 'star' is not one of"),
        ({"faults": {"drop": 2.0}}, "fault drop share must be in [0, 1], got 2.0"),
        ({"colour": "red"}, "unknown field(s) ['colour']"),
    ],
)
def test_a_bad_value_names_the_file_the_field_and_the_value(tmp_path, change, message) -> None:
    data = {**config_to_dict(sample()), **change}
    if "inner" in change:
        data["inner"] = {**config_to_dict(sample())["inner"], **change["inner"]}
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ConfigError) as info:
        read_config(path, Outer)
    assert str(path) in str(info.value) and message in str(info.value)


def test_a_missing_field_a_missing_file_and_no_json_are_config_errors(tmp_path) -> None:
    with pytest.raises(ConfigError, match="field 'name' is missing"):
        config_from_dict(Outer, {})
    with pytest.raises(ConfigError, match="gone.json"):
        read_config(tmp_path / "gone.json", Outer)
    (tmp_path / "text.json").write_text("name = 'x'")
    with pytest.raises(ConfigError, match="not JSON"):
        read_config(tmp_path / "text.json", Outer)


def test_default_of_reads_the_dataclass_default() -> None:
    assert default_of(Inner, "rate") == 600.0
    assert default_of(Outer, "inner") == Inner()
    with pytest.raises(KeyError):
        default_of(Outer, "name")
