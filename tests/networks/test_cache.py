"""Determinism, cache hits, concurrent builds and netconvert failures."""

from __future__ import annotations

import tomllib

import pytest

from rampnet import networks
from rampnet.common.errors import NetworkBuildError
from rampnet.networks import build, cache


def _files(scenario) -> dict[str, bytes]:
    toml = tomllib.loads(scenario.read_text())
    names = [
        toml["sumo"]["net"],
        *toml["sumo"]["routes"],
        *toml["sumo"]["additional"],
        scenario.name,
    ]
    return {name: (scenario.parent / name).read_bytes() for name in names}


@pytest.mark.parametrize("spec", ["single", "single:merge", "corridor:3", "glendale"])
def test_builds_are_byte_identical(spec, tmp_path, monkeypatch):
    outputs = []
    for root in ("a", "b"):
        monkeypatch.setenv("RAMPNET_CACHE", str(tmp_path / root))
        outputs.append(_files(networks.resolve(spec)))
    assert outputs[0].keys() == outputs[1].keys()
    for name in outputs[0]:
        assert outputs[0][name] == outputs[1][name], name
    net = outputs[0][next(n for n in outputs[0] if n.endswith(".net.xml"))]
    assert b"generated on" not in net and str(tmp_path).encode() not in net


def test_second_resolve_is_a_cache_hit(cache, monkeypatch):
    first = networks.resolve("single")
    mtime = first.stat().st_mtime_ns

    def boom(*args, **kwargs):
        raise AssertionError("netconvert ran again")

    monkeypatch.setattr(build, "run_netconvert", boom)
    assert networks.resolve("single") == first
    assert first.stat().st_mtime_ns == mtime
    # Only the final directory is left: no temporary build directories.
    assert [p.name for p in (cache / "networks").iterdir()] == [first.parent.name]


def test_key_covers_params_sources_and_sumo(monkeypatch):
    key = cache.build_key("corridor:3", {"n": 3})
    assert key == cache.build_key("corridor:3", {"n": 3})
    assert key != cache.build_key("corridor:3", {"n": 4})
    monkeypatch.setattr(cache, "sumo_version", lambda: "0.0.0")
    assert key != cache.build_key("corridor:3", {"n": 3})
    monkeypatch.undo()
    monkeypatch.setattr(cache, "source_digest", lambda: "changed")
    assert key != cache.build_key("corridor:3", {"n": 3})


def test_losing_a_concurrent_build_uses_the_winner(cache, monkeypatch):
    """Another process finishing first makes os.replace fail; its result is used."""
    real = build.materialize

    def racing(design, out_dir):
        scenario = real(design, out_dir)
        winner = networks.cache.network_dir("single", {"variant": ""})
        winner.mkdir(parents=True)
        real(design, winner)
        (winner / "WINNER").write_text("")
        return scenario

    monkeypatch.setattr(build, "materialize", racing)
    path = networks.resolve("single")
    assert (path.parent / "WINNER").is_file()
    assert [p.name for p in (cache / "networks").iterdir()] == [path.parent.name]


def test_netconvert_failure_raises_with_its_stderr(cache, monkeypatch):
    monkeypatch.setattr(build, "NETCONVERT_OPTIONS", ("--no-such-option", "1"))
    with pytest.raises(NetworkBuildError) as info:
        networks.resolve("single")
    assert "no-such-option" in str(info.value)
    assert not any((cache / "networks").iterdir())  # nothing half-built is left
