"""Watching a run in ``sumo-gui``: the settings file rampnet writes and the options it passes.

A world with a GUI (:class:`rampnet.sim.world.World` with ``gui=``) runs ``sumo-gui`` through
TraCI with ``--start`` (the simulation runs without waiting for a click), ``--quit-on-end`` (the
window closes with the run), ``--delay`` (ms of wall time between SUMO steps) and
``--gui-settings-file``, a file this module writes into the run's folder (:data:`SETTINGS_FILE`):
the scheme ``rampnet`` (SUMO's standard colours, the link rules drawn: each meter's signal is the
red or green bar at its stop line) and the delay. The world then
zooms the view onto its meters (:func:`meter_view`). The simulation is the one ``sumo`` runs
with the same options: the GUI only draws it.

Options that only ``sumo-gui`` reads (:data:`GUI_OPTIONS`) are rampnet's to set: a scenario's
own are refused by the world (its configuration or ``extra_args`` naming one).
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

from rampnet.common.errors import ConfigError

__all__ = [
    "GUI_OPTIONS",
    "MAX_DELAY_MS",
    "SCHEME",
    "SETTINGS_FILE",
    "VIEW_ID",
    "GuiSettings",
    "gui_options",
    "gui_settings",
    "meter_view",
    "require_display",
    "write_gui_settings",
]

#: The settings file's name in the run's folder.
SETTINGS_FILE = "gui-settings.xml"
#: The view scheme the settings file defines and selects.
SCHEME = "rampnet"
#: The id of sumo-gui's first (and here only) view, as TraCI's ``gui`` domain names it.
VIEW_ID = "View #0"
#: The longest delay between SUMO steps that ``--gui-delay`` takes (ms).
MAX_DELAY_MS = 10_000.0
#: SUMO options rampnet sets for the GUI (long names, without ``--``).
GUI_OPTIONS = ("gui-settings-file", "start", "quit-on-end", "delay", "demo", "game",
               "window-size")  # fmt: skip
#: Metres of margin around the meters' stop-line lanes in the first view.
_VIEW_MARGIN_M = 80.0


@dataclass(frozen=True)
class GuiSettings:
    """How a run shows in ``sumo-gui``.

    Parameters
    ----------
    delay_ms : float
        Wall time between two SUMO steps (ms; 0: as fast as SUMO draws), in [0,
        :data:`MAX_DELAY_MS`].
    window_size : tuple of (int, int), optional
        The window's width and height (pixels); None: sumo-gui's own choice.

    Raises
    ------
    ConfigError
        A delay that is not a finite number in that range, or a window size that is not two
        integers >= 100, naming it.
    """

    delay_ms: float = 0.0
    window_size: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        value = self.delay_ms
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not (math.isfinite(value) and 0.0 <= value <= MAX_DELAY_MS)
        ):
            raise ConfigError(
                f"GUI delay (--gui-delay) must be a number of ms in [0, {MAX_DELAY_MS:g}], "
                f"got {value!r}"
            )
        size = self.window_size
        if size is not None and (
            len(size) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 100 for v in size)
        ):
            raise ConfigError(
                f"GUI window_size must be (width, height), integers >= 100 pixels, got {size!r}"
            )


def require_display() -> None:
    """Refuse to start sumo-gui where it has no display to open (an X11 program on Linux).

    Raises
    ------
    ConfigError
        On Linux when ``$DISPLAY`` is not set, saying how to get a virtual display.
    """
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        raise ConfigError(
            "--gui (sumo-gui) needs a display and $DISPLAY is not set; on a machine without "
            "one start a virtual display (Xvfb :99 -screen 0 1280x800x24 &) and set DISPLAY=:99"
        )


def gui_settings(gui: bool, delay_ms: float = 0.0) -> GuiSettings | None:
    """The settings of ``--gui`` and ``--gui-delay MS`` (config fields ``gui``, ``gui_delay_ms``).

    Parameters
    ----------
    gui : bool
        Show the run in sumo-gui.
    delay_ms : float
        Its delay between SUMO steps (ms).

    Returns
    -------
    GuiSettings or None
        None without the GUI.

    Raises
    ------
    ConfigError
        A delay other than 0 without the GUI, or a bad delay (:class:`GuiSettings`).
    """
    if not gui:
        if delay_ms != 0:
            shown = f"{delay_ms:g}" if isinstance(delay_ms, int | float) else repr(delay_ms)
            raise ConfigError(f"--gui-delay {shown} needs --gui (the delay is the GUI's)")
        return None
    return GuiSettings(delay_ms=delay_ms)


def write_gui_settings(folder: Path, settings: GuiSettings) -> Path:
    """Write the settings file :data:`SETTINGS_FILE` into ``folder`` (created) and return it.

    Parameters
    ----------
    folder : Path
        The run's folder (its SUMO outputs), or a temporary one.
    settings : GuiSettings
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / SETTINGS_FILE
    delay = quoteattr(f"{settings.delay_ms:g}")
    path.write_text(
        f"""<?xml version="1.0" encoding="UTF-8"?>
<!-- written by rampnet for sumo-gui (rampnet.sim.gui): the meters' signals are the red and
     green bars at their stop lines (link rules) -->
<viewsettings>
    <scheme name={quoteattr(SCHEME)}>
        <edges laneEdgeMode="0" showLinkRules="true" showLinkDecals="true" showRails="true"
               laneShowBorders="true"/>
        <vehicles vehicleQuality="2" showBlinker="true"/>
        <junctions junctionMode="0" drawLinkTLIndex_show="false" junctionName_show="false"
                   tlsPhaseIndex_show="false" drawShape="true"/>
    </scheme>
    <delay value={delay}/>
</viewsettings>
""",
        encoding="utf-8",
    )
    return path


def gui_options(settings: GuiSettings, settings_file: Path) -> list[str]:
    """The ``sumo-gui`` command-line options for a run with ``settings``.

    Parameters
    ----------
    settings : GuiSettings
    settings_file : Path
        The file :func:`write_gui_settings` wrote.
    """
    options = [
        "--gui-settings-file", str(settings_file),
        "--start",
        "--quit-on-end",
        "--delay", f"{settings.delay_ms:g}",
    ]  # fmt: skip
    if settings.window_size is not None:
        options += ["--window-size", ",".join(map(str, settings.window_size))]
    return options


def meter_view(
    shapes: Iterable[Sequence[tuple[float, float]]], margin_m: float = _VIEW_MARGIN_M
) -> tuple[float, float, float, float]:
    """The first view's boundary: the meters' stop-line lanes with a margin around them.

    Parameters
    ----------
    shapes : iterable of sequences of (x, y)
        Each meter lane's shape (m, network coordinates).
    margin_m : float
        Margin on every side (m).

    Returns
    -------
    tuple of float
        ``(x_min, y_min, x_max, y_max)`` (m), as TraCI's ``gui.setBoundary`` takes it.

    Raises
    ------
    ConfigError
        If no shape has a point.
    """
    points = [p for shape in shapes for p in shape]
    if not points:
        raise ConfigError("no meter lane to centre the GUI's view on")
    xs, ys = [float(x) for x, _ in points], [float(y) for _, y in points]
    return (min(xs) - margin_m, min(ys) - margin_m, max(xs) + margin_m, max(ys) + margin_m)
