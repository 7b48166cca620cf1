"""What a planner's step says about its rates: a law's own sources, or ``mpc``."""

from __future__ import annotations

import numpy as np
import pytest

from rampnet.common.errors import ConfigError
from rampnet.coordinator.mpc.planning import PlanOutcome
from rampnet.coordinator.planner import LawOutcome, plan_sources


def test_sources_of_an_mpc_plan_a_law_step_and_no_plan() -> None:
    assert plan_sources(PlanOutcome(np.array([600.0, 700.0]))) == ("mpc", "mpc")
    law = LawOutcome(np.array([600.0, 700.0]), {"status": "ok"}, sources=("hero-slave", "local"),
                     notes=("recruited", None))  # fmt: skip
    assert plan_sources(law) == ("hero-slave", "local")
    assert plan_sources(PlanOutcome(None, {"status": "rejected_input"})) == ()
    assert plan_sources(LawOutcome(None, {"status": "rejected_input"})) == ()


def test_a_law_step_needs_one_known_source_and_note_per_rate() -> None:
    with pytest.raises(ConfigError, match="one source and one note per rate \\(2\\), got 1"):
        LawOutcome(np.array([600.0, 700.0]), sources=("mpc",), notes=(None, None))
    with pytest.raises(ConfigError, match="unknown rate sources \\['hold'\\]"):
        LawOutcome(np.array([600.0]), sources=("hold",), notes=(None,))
    with pytest.raises(ConfigError, match="per rate \\(0\\)"):
        LawOutcome(None, sources=("mpc",), notes=(None,))
