"""Shared fixtures: every bundled spec built once per session into a private cache."""

from __future__ import annotations

import subprocess
import sys
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import pytest

from rampnet import networks

SPECS = ("single", "single:merge", "corridor:1", "corridor:3", "glendale", "bottleneck")
PROBE = Path(__file__).with_name("sumo_probe.py")


@dataclass(frozen=True)
class Built:
    """A built scenario: its TOML path, parsed TOML and the parsed SUMO files."""

    path: Path
    toml: dict
    net: object  # sumolib.net.Net
    loops: dict[str, tuple[str, float]]  # loop id -> (lane id, pos)


@pytest.fixture()
def cache(tmp_path, monkeypatch) -> Path:
    """A fresh, empty cache root for one test."""
    root = tmp_path / "cache"
    monkeypatch.setenv("RAMPNET_CACHE", str(root))
    return root


@pytest.fixture(scope="session")
def session_cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("rampnet-cache")


def load(path: Path) -> Built:
    import sumolib

    toml = tomllib.loads(path.read_text())
    base = path.parent
    net = sumolib.net.readNet(str(base / toml["sumo"]["net"]), withInternal=False)
    loops = {}
    for add in toml["sumo"]["additional"]:
        for el in ET.parse(base / add).getroot().iter("inductionLoop"):
            loops[el.get("id")] = (el.get("lane"), float(el.get("pos")))
    return Built(path, toml, net, loops)


@pytest.fixture(scope="session")
def built(session_cache) -> dict[str, Built]:
    """Every spec in SPECS, built once."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("RAMPNET_CACHE", str(session_cache))
        return {spec: load(networks.resolve(spec)) for spec in SPECS}


def probe(scenario: Path, *args: str, timeout: float = 900.0) -> dict:
    """Run tests/networks/sumo_probe.py on ``scenario`` in a subprocess; its JSON result."""
    import json

    proc = subprocess.run(
        [sys.executable, str(PROBE), str(scenario), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)
