"""Spec parsing, the bundled list and the cache root."""

from __future__ import annotations

from pathlib import Path

import pytest

from rampnet import networks
from rampnet.common.errors import ConfigError


def test_bundled_lists_every_family():
    items = networks.bundled()
    names = [b.name for b in items]
    assert names == [
        "single",
        "single:merge",
        "single:jam",
        "corridor",
        "glendale",
        "glendale:dark",
        "glendale:day",
        "glendale:storage",
        "glendale:morning",
        "bottleneck",
        "metro",
    ]
    assert all(b.description and b.example_spec for b in items)
    with pytest.raises(AttributeError):
        items[0].name = "x"  # frozen


@pytest.mark.parametrize(
    "spec",
    [
        "corridor:0",
        "corridor:abc",
        "corridor:201",
        "corridor:-3",
        "corridor:",
        "corridor",
        "nosuch",
        "glendale:2",
        "glendale:Storage",
        "bottleneck:2",
        "single:nope",
        "metro:9x9",
        "metro:",
        "Metro",
        "Single",
        "",
        "missing.toml",
        "no/such/dir",
    ],
)
def test_bad_specs_raise_config_error_naming_the_spec(spec, cache):
    with pytest.raises(ConfigError) as info:
        networks.resolve(spec)
    assert repr(spec) in str(info.value)
    assert "corridor:N" in str(info.value)  # lists the valid ones
    assert not (cache / "networks").exists() or not any((cache / "networks").iterdir())


def test_existing_toml_path_is_returned_as_is(tmp_path, cache):
    path = tmp_path / "mine.toml"
    path.write_text('name = "mine"\n')
    assert networks.resolve(str(path)) == Path(str(path))


def test_cache_root_honours_env(monkeypatch, tmp_path):
    monkeypatch.setenv("RAMPNET_CACHE", str(tmp_path / "c"))
    assert networks.cache_root() == tmp_path / "c"
    monkeypatch.delenv("RAMPNET_CACHE")
    assert networks.cache_root() == Path.home() / ".cache" / "rampnet"


def test_built_directory_name(cache):
    path = networks.resolve("corridor:07")
    assert path.name == "scenario.toml"
    assert path.parent.parent == cache / "networks"
    assert path.parent.name.startswith("corridor_7-")
    assert networks.resolve("corridor:7") == path
