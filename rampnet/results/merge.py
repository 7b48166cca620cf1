"""Several results folders read as one comparison: each (controller, seed) run once, one scenario.

``rampnet report A B …`` and ``benchmarks/coordination_table.py`` take a controller split over
folders (seeds 1-5 in one, 6-10 in another), or one comparison's controllers beside another's,
but refuse a (controller, seed) run in two folders (which of the two counts would be an accident
of the argument order) and folders of different scenarios or control settings.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from rampnet.common.errors import ConfigError

__all__ = ["check_same_scenario", "check_unique_runs"]


def check_unique_runs(summaries: Sequence[tuple[Path, pd.DataFrame]]) -> None:
    """Check that no (controller, seed) run is in two of the folders (or twice in one).

    Parameters
    ----------
    summaries : sequence of (Path, DataFrame)
        Each folder with its ``summary.csv`` (columns ``controller`` and ``seed``).

    Raises
    ------
    ConfigError
        If a (controller, seed) appears twice; the message names the controller, the seed and
        both folders.
    """
    seen: dict[tuple[str, int], Path] = {}
    for folder, frame in summaries:
        for controller, seed in zip(frame["controller"], frame["seed"], strict=True):
            key = (str(controller), int(seed))
            if key in seen:
                where = (
                    f"twice in folder {str(folder)!r}"
                    if seen[key] == folder
                    else f"in folder {str(seen[key])!r} and in folder {str(folder)!r}"
                )
                raise ConfigError(
                    f"controller {key[0]!r} seed {key[1]} is {where}: give each (controller, "
                    f"seed) run once"
                )
            seen[key] = folder


def check_same_scenario(
    folders: Sequence[tuple[Path, str | None, Mapping[str, Any] | None]],
) -> None:
    """Check that the folders ran the same scenario with the same control settings.

    Parameters
    ----------
    folders : sequence of (Path, str or None, mapping or None)
        Each folder with its scenario's name and its control settings (``runs.json``'s
        ``control``); None where the folder does not say (not checked).

    Raises
    ------
    ConfigError
        If two folders name different scenarios, or record different control settings; the
        message names both folders and what differs.
    """
    named = [(path, name) for path, name, _ in folders if name is not None]
    for path, name in named[1:]:
        first, first_name = named[0]
        if name != first_name:
            raise ConfigError(
                f"folder {str(first)!r} ran scenario {first_name!r} and folder {str(path)!r} "
                f"ran scenario {name!r}: a report compares the runs of one scenario"
            )
    controls = [(path, dict(c)) for path, _, c in folders if c is not None]
    for path, control in controls[1:]:
        first, first_control = controls[0]
        differ = sorted(k for k in set(control) | set(first_control)
                        if control.get(k) != first_control.get(k))  # fmt: skip
        if differ:
            shown = ", ".join(f"{k} {first_control.get(k)!r} vs {control.get(k)!r}" for k in differ)
            raise ConfigError(
                f"folders {str(first)!r} and {str(path)!r} ran with other control settings "
                f"({shown}): a report compares runs of the same settings"
            )
