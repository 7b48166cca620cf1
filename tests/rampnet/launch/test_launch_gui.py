"""``rampnet launch --gui``: the bridge runs its world in sumo-gui (under the session's Xvfb), the
rest as without it; the flag reaches the bridge's config file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rampnet.cli.main import main
from rampnet.common.configfile import read_config
from rampnet.common.errors import ConfigError
from rampnet.control.episode import run_episode
from rampnet.control.specs import ControllerSpec
from rampnet.launch.config import LaunchConfig
from rampnet.launch.run import launch
from rampnet.networks import load_scenario
from rampnet.sim.bridge import BridgeConfig, BridgeProcessConfig
from rampnet.sim.gui import SETTINGS_FILE, GuiSettings

pytestmark = pytest.mark.timeout(300)


def test_launch_gui_runs_the_bridges_world_in_sumo_gui(display, tmp_path: Path) -> None:
    scenario = load_scenario("single").with_control(duration_s=240.0, burn_in_s=120.0)
    spec = ControllerSpec.parse("alinea")
    config = LaunchConfig(spec, seed=2, deadline_s=30.0, gui=True, gui_delay_ms=2.0)
    out = launch(scenario, config, tmp_path / "run", progress=False)
    bridge = read_config(tmp_path / "run" / "config" / "bridge.json", BridgeProcessConfig)
    assert bridge.bridge.gui and bridge.bridge.gui_settings == GuiSettings(delay_ms=2.0)
    sumo = tmp_path / "run" / "bridge" / "sumo"
    assert 'showLinkRules="true"' in (sumo / SETTINGS_FILE).read_text()
    assert "Starting server on port" in (sumo / "sumo.log").read_text()  # TraCI, not libsumo
    assert json.loads((tmp_path / "run" / "runs.json").read_text())["gui"] == {"delay_ms": 2.0}
    # The same run as in-process on libsumo.
    in_process = run_episode(scenario, spec, seed=2)
    rates = [m.rate_veh_h for m in out.result.measurements]
    np.testing.assert_array_equal(rates, [m.rate_veh_h for m in in_process.measurements])
    assert out.result.metrics.tts_veh_h == in_process.metrics.tts_veh_h
    assert set(out.distributed["exit_codes"].values()) == {0}


def test_launch_gui_without_a_display_is_refused_before_any_start(tmp_path, monkeypatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    config = LaunchConfig(ControllerSpec.parse("alinea"), gui=True)
    with pytest.raises(ConfigError, match=r"needs a display and \$DISPLAY is not set"):
        launch(load_scenario("single"), config, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def test_a_gui_delay_without_the_gui_is_refused(tmp_path: Path, capsys) -> None:
    with pytest.raises(ConfigError, match=r"--gui-delay 5 needs --gui"):
        LaunchConfig(ControllerSpec.parse("alinea"), gui_delay_ms=5.0)
    with pytest.raises(ConfigError, match=r"--gui-delay 5 needs --gui"):
        BridgeConfig(gui_delay_ms=5.0)
    out = tmp_path / "out"
    args = ["--scenario", "single", "--out", str(out), "--gui-delay", "5"]
    assert main(["launch", *args]) == 2
    assert main(["bridge", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("--gui-delay 5 needs --gui") == 2
    assert not out.exists()
