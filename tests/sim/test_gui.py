"""The world in sumo-gui (under the session's Xvfb): the same run as sumo's, the meter's signal
drawn, the settings file, and what the GUI refuses; the env's ``render_mode``."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rampnet import sim
from rampnet.common.errors import ConfigError, SimulationError
from rampnet.networks import load_scenario
from rampnet.sim.gui import (
    SCHEME,
    SETTINGS_FILE,
    VIEW_ID,
    GuiSettings,
    gui_options,
    gui_settings,
    meter_view,
    write_gui_settings,
)
from rampnet.sim.world import World

pytestmark = pytest.mark.timeout(300)

#: sumo-gui's link-rule colours of a green ("G") and a red ("r") signal.
GREEN, RED = (0, 255, 0), (255, 0, 0)


@pytest.fixture(scope="module")
def short():
    """``single`` with a dark burn-in of one interval and three metered ones (120 s each)."""
    return load_scenario("single").with_control(burn_in_s=120, duration_s=360)


def test_settings_file_selects_a_scheme_that_draws_the_signals(tmp_path: Path) -> None:
    path = write_gui_settings(tmp_path / "run", GuiSettings(delay_ms=25))
    assert path == tmp_path / "run" / SETTINGS_FILE
    root = ET.parse(path).getroot()
    assert root.tag == "viewsettings"
    scheme = root.find("scheme")
    assert scheme is not None and scheme.get("name") == SCHEME
    edges = scheme.find("edges")
    assert edges is not None and edges.get("showLinkRules") == "true"  # the signals' bars
    delay = root.find("delay")
    assert delay is not None and delay.get("value") == "25"
    options = gui_options(GuiSettings(delay_ms=25, window_size=(800, 600)), path)
    assert options == ["--gui-settings-file", str(path), "--start", "--quit-on-end",
                       "--delay", "25", "--window-size", "800,600"]  # fmt: skip


@pytest.mark.parametrize("delay", [-1.0, float("nan"), 10_001.0, "5"])
def test_a_bad_delay_is_refused_naming_it(delay) -> None:
    with pytest.raises(ConfigError, match=r"--gui-delay.*got"):
        GuiSettings(delay_ms=delay)


def test_settings_from_the_flags() -> None:
    assert gui_settings(False) is None
    assert gui_settings(True, 40.0) == GuiSettings(delay_ms=40.0)
    with pytest.raises(ConfigError, match=r"--gui-delay 40 needs --gui"):
        gui_settings(False, 40.0)
    with pytest.raises(ConfigError, match="window_size"):
        GuiSettings(window_size=(1280, 50))


def test_view_boundary_is_the_meter_lanes_with_a_margin() -> None:
    assert meter_view([[(0.0, 0.0), (50.0, 10.0)], [(200.0, -5.0)]], margin_m=10.0) == (
        -10.0, -15.0, 210.0, 20.0)  # fmt: skip
    with pytest.raises(ConfigError, match="no meter lane"):
        meter_view([])


def test_gui_is_refused_on_libsumo_and_with_a_gui_option_of_the_scenario(short) -> None:
    with pytest.raises(ConfigError, match="backend='traci'"):
        World(short, gui=True)
    with pytest.raises(ConfigError, match=r"rampnet sets SUMO option --delay itself.*'5'"):
        World(short, backend="traci", gui=True, sumo_args=("--delay", "5"))
    with World(short) as world, pytest.raises(SimulationError, match="needs the GUI"):
        world.screenshot(Path("x.png"))


def test_gui_without_a_display_is_refused_before_sumo_starts(short, monkeypatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(ConfigError, match=r"needs a display and \$DISPLAY is not set.*Xvfb"):
        World(short, backend="traci", gui=True)


def _near(image: np.ndarray, pixel: tuple[int, int], colour: tuple[int, int, int]) -> int:
    """Pixels of ``colour`` within 20 px of ``pixel`` (column, row)."""
    col, row = pixel
    patch = image[max(row - 20, 0) : row + 21, max(col - 20, 0) : col + 21]
    return int(np.all(patch == colour, axis=2).sum())


def test_sumo_gui_runs_the_same_world_and_draws_the_meter(display, short, tmp_path) -> None:
    def run(world: World, shots: dict[int, Path]) -> list[dict]:
        records = [world.reset(seed=3).to_record()]
        # k = 0 dark (all green); k = 1 at r_min starts green (its first onset is the interval's
        # start); k = 2 at r_min starts red: the 18 s cycle's next onset is 6 s into it.
        for k, (rate, dark) in enumerate([(600.0, True), (200.0, False), (200.0, False)]):
            if k in shots:
                world.screenshot(shots[k])  # taken at the end of the interval's first step
            records.append(world.step([rate], dark=[dark]).to_record())
        return records

    with World(short) as world:
        plain = run(world, {})
    shots = {0: tmp_path / "dark.png", 2: tmp_path / "red.png"}
    settings = GuiSettings(window_size=(1280, 800))
    with World(short, backend="traci", gui=settings, output_dir=tmp_path / "sumo") as world:
        shown = run(world, shots)
        (x0, y0), (x1, y1) = world._backend.api.gui.getBoundary(VIEW_ID)
        stop_x, stop_y = world._backend.api.lane.getShape("ramp_meter_0")[-1]
    assert shown == plain  # every measurement of every interval, exactly
    assert (tmp_path / "sumo" / SETTINGS_FILE).is_file()
    dark = np.asarray(Image.open(shots[0]).convert("RGB"))
    red = np.asarray(Image.open(shots[2]).convert("RGB"))
    height, width, _ = dark.shape
    assert width > 600 and height > 400
    assert len(np.unique(dark.reshape(-1, 3), axis=0)) > 3  # the network, not a blank view
    # The view is zoomed onto the meter: its stop line is inside it.
    assert x0 < stop_x < x1 and y0 < stop_y < y1
    pixel = (round((stop_x - x0) / (x1 - x0) * width), round((y1 - stop_y) / (y1 - y0) * height))
    assert _near(dark, pixel, GREEN) >= 5 and _near(dark, pixel, RED) == 0
    assert _near(red, pixel, RED) >= 5 and _near(red, pixel, GREEN) == 0


def test_env_human_render_mode_runs_in_sumo_gui(display, tmp_path) -> None:
    env = sim.parallel_env("single", duration_s=360, burn_in_s=120, render_mode="human")
    try:
        assert env.render_mode == "human" and "human" in env.metadata["render_modes"]
        assert env.world.gui == GuiSettings() and env.world._backend.name == "traci"
        env.reset(seed=2)
        steps = 0
        while env.agents:
            assert env.render() is None  # sumo-gui draws itself
            if steps == 1:
                env.world.screenshot(tmp_path / "env.png")  # works only in the GUI
            env.step({a: np.array([900.0], dtype=np.float32) for a in env.agents})
            steps += 1
        assert steps == 3
        image = np.asarray(Image.open(tmp_path / "env.png").convert("RGB"))
        assert len(np.unique(image.reshape(-1, 3), axis=0)) > 3
    finally:
        env.close()


def test_env_refuses_other_render_modes_and_keeps_libsumo_by_default() -> None:
    with pytest.raises(
        ValueError, match=r"render_mode must be None or one of \['human'\].*'rgb_array'"
    ):
        sim.parallel_env("single", render_mode="rgb_array")
    with pytest.raises(ConfigError, match="backend='traci'"):
        sim.parallel_env("single", render_mode="human", backend="libsumo")
    env = sim.parallel_env("single")  # no SUMO starts before reset
    try:
        assert env.render_mode is None and env.world.gui is None
        assert env.world._backend.name == "libsumo"
    finally:
        env.close()
