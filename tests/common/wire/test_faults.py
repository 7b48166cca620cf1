"""The bus fault layer's spec and decisions."""

from __future__ import annotations

import pytest

from rampnet.common.errors import ConfigError
from rampnet.common.wire.faults import FaultInjector, FaultSpec


def test_parse() -> None:
    spec = FaultSpec.parse("drop=0.3,delay=2s,seed=7,types=plan+applied")
    assert spec == FaultSpec(drop=0.3, delay_s=2.0, seed=7, types=("plan", "applied"))
    assert FaultSpec.parse("delay=250ms").delay_s == 0.25
    assert FaultSpec.parse(str(spec)) == spec
    assert not FaultSpec.parse("").active
    for bad, match in [("drop=2", "drop share"), ("delay=fast", "duration"),
                       ("jitter=1", "unknown fault"), ("drop", "name=value"),
                       ("types=bogus", "unknown"), ("seed=x", "not a number")]:  # fmt: skip
        with pytest.raises(ConfigError, match=match):
            FaultSpec.parse(bad)


def test_drop_share_delay_and_types() -> None:
    injector = FaultInjector(FaultSpec(drop=0.3, delay_s=1.5, seed=1, types=("plan",)))
    fates = [injector.fate("plan") for _ in range(4000)]
    dropped = sum(f is None for f in fates) / len(fates)
    assert 0.27 < dropped < 0.33
    assert {f for f in fates if f is not None} == {1.5}
    assert injector.fate("applied") == 0.0  # not a faulty type
    assert FaultInjector(FaultSpec(drop=1.0)).fate("end") == 0.0  # the end is never lost
    again = FaultInjector(FaultSpec(drop=0.3, delay_s=1.5, seed=1, types=("plan",)))
    assert [again.fate("plan") for _ in range(4000)] == fates  # reproducible


def test_a_stall_blocks_the_sender_on_its_steps_only(monkeypatch) -> None:
    spec = FaultSpec.parse("stall=1.6s,steps=1-2,types=plan")
    assert spec == FaultSpec(stall_s=1.6, stall_steps=(1, 2), types=("plan",)) and spec.active
    assert FaultSpec.parse(str(spec)) == spec
    slept: list[float] = []
    monkeypatch.setattr("rampnet.common.wire.faults.time.sleep", slept.append)
    injector = FaultInjector(spec)
    for k in range(4):
        injector.stall("plan", k)
    injector.stall("applied", 1)  # not a faulty type
    injector.stall("end", 1)
    assert slept == [1.6, 1.6]
    for bad, match in [("steps=3-1", "empty"), ("steps=a", "not K or K1-K2"),
                       ("stall=-1s", "duration")]:  # fmt: skip
        with pytest.raises(ConfigError, match=match):
            FaultSpec.parse(bad)
