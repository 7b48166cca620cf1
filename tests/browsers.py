"""The headless Chromium the browser tests drive (the report's, the dashboard's)."""

from __future__ import annotations

import shutil

import pytest


def chromium() -> str:
    """The Chromium binary on this machine; skips the test without one (CI, with
    RAMPNET_NO_SKIPS=1, turns that skip into a failure: `.ci/run` installs chromium)."""
    for name in ("chromium", "chromium-browser", "/usr/bin/chromium"):
        found = shutil.which(name)
        if found:
            return found
    pytest.skip("Chromium not found (chromium / chromium-browser on PATH, /usr/bin/chromium)")
