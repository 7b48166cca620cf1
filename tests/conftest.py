"""Shared fixtures: bundled scenarios are built once per session into a temporary cache."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


@pytest.fixture(scope="session", autouse=True)
def _network_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Keep test builds out of the user's cache unless RAMPNET_CACHE is set already."""
    if "RAMPNET_CACHE" not in os.environ:
        os.environ["RAMPNET_CACHE"] = str(tmp_path_factory.mktemp("rampnet-cache"))
    return Path(os.environ["RAMPNET_CACHE"])
