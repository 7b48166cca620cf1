"""The on-disk cache of built networks.

Layout: ``<cache_root>/networks/<spec with ":" replaced by "_">-<key>/``, where ``key`` hashes
the builder's parameters, the source of this package (the builders) and the SUMO version. A
build goes into a temporary directory beside its final place and is moved there with
:func:`os.replace`, so a directory that exists is complete, and two processes building the same
network at once both end up using one of the two results.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

from rampnet.common.errors import NetworkBuildError

from . import build
from .model import Design
from .tomlout import SCENARIO_FILE

#: Environment variable overriding :func:`cache_root`.
CACHE_ENV = "RAMPNET_CACHE"


def cache_root() -> Path:
    """Root of rampnet's cache: ``$RAMPNET_CACHE`` if set, else ``~/.cache/rampnet``."""
    value = os.environ.get(CACHE_ENV)
    if value:
        return Path(value).expanduser()
    return Path.home() / ".cache" / "rampnet"


def sumo_version() -> str:
    """Version of the installed eclipse-sumo wheel (``"unknown"`` if it is not installed)."""
    try:
        return importlib.metadata.version("eclipse-sumo")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def source_digest() -> str:
    """SHA-256 over the source of every module of this package, in name order."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()


def build_key(spec: str, params: dict[str, object]) -> str:
    """The cache key (16 hex digits) of network ``spec`` built with ``params``."""
    blob = json.dumps(
        {"spec": spec, "params": params, "sumo": sumo_version(), "source": source_digest()},
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def network_dir(spec: str, params: dict[str, object]) -> Path:
    """Where network ``spec`` built with ``params`` lives in the cache."""
    name = f"{spec.replace(':', '_')}-{build_key(spec, params)}"
    return cache_root() / "networks" / name


def ensure_built(spec: str, params: dict[str, object], design: Callable[[], Design]) -> Path:
    """The scenario file of network ``spec``, building it first if it is not cached.

    Parameters
    ----------
    spec : str
        Normalised bundled spec (``"corridor:25"``).
    params : dict
        The builder's parameters (JSON-serialisable); part of the cache key.
    design : callable
        Returns the network's :class:`~rampnet.networks.model.Design`; called only on a cache miss.

    Returns
    -------
    Path
        ``<network dir>/scenario.toml``.

    Raises
    ------
    NetworkBuildError
        If the build fails (nothing is left in the cache then).
    """
    final = network_dir(spec, params)
    scenario = final / SCENARIO_FILE
    if scenario.is_file():
        return scenario
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", dir=final.parent))
    try:
        build.materialize(design(), tmp)
        tmp.chmod(0o755)
        try:
            os.replace(tmp, final)
        except OSError as exc:
            # Another process finished the same build first: use its result.
            if not scenario.is_file():
                raise NetworkBuildError(f"cannot move the built network to {final}: {exc}") from exc
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return scenario
