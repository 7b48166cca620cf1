"""The versions of the software a run used, recorded in its ``runs.json``."""

from __future__ import annotations

import platform
from importlib import metadata

__all__ = ["VERSION_PACKAGES", "software_versions"]

#: Distributions whose versions a run records, after Python's.
VERSION_PACKAGES = (
    "rampnet",
    "eclipse-sumo",
    "libsumo",
    "numpy",
    "pandas",
    "pysindy",
    "osqp",
    "eclipse-zenoh",
    "pettingzoo",
)


def software_versions() -> dict[str, str]:
    """Versions of Python and of :data:`VERSION_PACKAGES` in the running environment.

    Returns
    -------
    dict of str to str
        ``"python"`` then each distribution name -> version (``"not installed"`` if absent).
    """
    versions = {"python": platform.python_version()}
    for name in VERSION_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions
