"""The dashboard's address and settings: bad values are refused, naming the value."""

from __future__ import annotations

import pytest

from rampnet.common.errors import ConfigError
from rampnet.common.wire.bus import BusConfig
from rampnet.dashboard.config import DashboardConfig, parse_bind


@pytest.mark.parametrize(
    ("text", "expected"),
    [("8765", ("127.0.0.1", 8765)), ("0.0.0.0:80", ("0.0.0.0", 80)), ("[::1]:9000", ("::1", 9000)),
     ("localhost:8000", ("localhost", 8000))],
)  # fmt: skip
def test_a_port_alone_binds_the_loopback(text, expected) -> None:
    assert parse_bind(text) == expected


@pytest.mark.parametrize("text", ["", "http", "host:", ":99999", "127.0.0.1:0", "1.2.3.4:-1"])
def test_a_bad_address_is_refused_naming_it(text) -> None:
    with pytest.raises(ConfigError, match=f"dashboard address {text!r}"):
        parse_bind(text)


def test_the_config_is_validated() -> None:
    assert DashboardConfig().host == "127.0.0.1"
    for changes, match in [({"port": 0}, "outside"), ({"host": "a b"}, "not an address"),
                           ({"window_steps": 0}, "window_steps"),
                           ({"exit_after_end_s": -1.0}, "exit_after_end_s"),
                           ({"bus": "tcp/x"}, "BusConfig")]:  # fmt: skip
        with pytest.raises(ConfigError, match=match):
            DashboardConfig(**{"bus": BusConfig(), **changes})
