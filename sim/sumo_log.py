"""SUMO's own messages of a run: written to ``sumo.log`` in the run's output folder, counted.

A run with an output folder gets SUMO's ``--message-log`` and ``--error-log`` pointed at
``<output folder>/sumo.log`` (:data:`SUMO_LOG`): SUMO's messages, its warnings and errors
included, go to that file. ``--no-warnings`` stays on for the console (in SUMO it only detaches
the terminal from the warnings; the log file keeps them), so parallel runs do not flood it. A run
without an output folder keeps no log, and SUMO's warnings are not shown.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["SUMO_LOG", "WARNING_PREFIX", "count_warnings", "log_options"]

#: The log file's name in a run's output folder.
SUMO_LOG = "sumo.log"
#: How SUMO starts a warning's line.
WARNING_PREFIX = "Warning: "


def log_options(output_dir: Path | None) -> tuple[tuple[str, str], ...]:
    """SUMO options (long name, value) writing the run's messages to ``output_dir/sumo.log``.

    Parameters
    ----------
    output_dir : Path or None
        The run's output folder; None: no log (an empty tuple).
    """
    if output_dir is None:
        return ()
    path = str(Path(output_dir) / SUMO_LOG)
    return (("message-log", path), ("error-log", path))


def count_warnings(path: Path) -> int | None:
    """The warnings SUMO wrote to a run's log: lines starting with ``Warning: ``.

    Parameters
    ----------
    path : Path
        A ``sumo.log`` (:data:`SUMO_LOG`).

    Returns
    -------
    int or None
        The count; None when there is no such file (a run without an output folder, on another
        machine, or whose scenario sends SUMO's log elsewhere).
    """
    try:
        with Path(path).open(encoding="utf-8", errors="replace") as fh:
            return sum(1 for line in fh if line.startswith(WARNING_PREFIX))
    except FileNotFoundError:
        return None
