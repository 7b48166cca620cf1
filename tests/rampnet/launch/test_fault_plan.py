"""``--inject`` values as one fault layer per process."""

from __future__ import annotations

import pytest

from rampnet.common.errors import ConfigError
from rampnet.common.wire.faults import FaultSpec
from rampnet.launch.fault_plan import FaultPlan, ProcessEvent


def test_each_role_gets_its_fault_layer_and_the_slow_coordinator_stalls() -> None:
    plan = FaultPlan.parse(["drop=0.3,seed=2", "agent:delay=1s", "slow-coordinator:1.6s@1-2",
                            "kill-agent:M1@3"], ("M1",))  # fmt: skip
    assert plan.for_role("coordinator") == FaultSpec(drop=0.3, seed=2, stall_s=1.6,
                                                     stall_steps=(1, 2))  # fmt: skip
    assert plan.for_role("agent") == FaultSpec(delay_s=1.0)
    assert plan.for_role("bridge") is None
    assert plan.events == (ProcessEvent("kill", "agent:M1", 3),)
    assert plan.describe()[-1] == "slow-coordinator:1.6s@1-2"
    only_slow = FaultPlan.parse(["slow-coordinator:2s@4"], ("M1",))
    assert only_slow.for_role("coordinator") == FaultSpec(stall_s=2.0, stall_steps=(4,))


def test_two_bus_faults_for_one_role_are_refused() -> None:
    # Before, the last one silently won.
    with pytest.raises(ConfigError, match="more than one bus fault for \\['agent'\\]"):
        FaultPlan.parse(["agent:drop=0.1", "agent:delay=2s"], ("M1",))
