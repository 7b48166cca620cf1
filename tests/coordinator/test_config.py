"""The coordinator's settings: what it plans with, and the settings each planner refuses."""

from __future__ import annotations

from pathlib import Path

import pytest

from rampnet.common.errors import ConfigError
from rampnet.coordinator.config import CoordinatorConfig


def test_a_network_law_planner_needs_no_model(tmp_path: Path) -> None:
    settings = tmp_path / "hero.toml"
    settings.write_text("max_slaves = 1\n")
    config = CoordinatorConfig(planner="hero", law_settings=settings)
    assert (config.planner, config.model_path, config.learn_online) == ("hero", None, False)
    assert CoordinatorConfig(planner="metaline", queue_override=True).queue_override


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"planner": "alinea"}, "planner must be one of \\('mpc', 'hero', 'metaline'\\)"),
        ({"planner": "hero", "learn_online": True}, "'hero' plans without .* learn_online"),
        ({"planner": "metaline", "model_path": Path("m.json")}, "without .* model_path"),
        ({"planner": "hero", "queue_override": True}, "queue_override is for metaline"),
        ({"planner": "hero", "law_settings": Path("gone.toml")}, "'gone.toml' does not exist"),
        ({"model_path": Path("m.json"), "queue_override": True}, "not the mpc"),
        ({}, "needs a model file or learn_online"),
    ],
)
def test_settings_a_planner_cannot_use_are_refused(changes: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        CoordinatorConfig(**changes)
