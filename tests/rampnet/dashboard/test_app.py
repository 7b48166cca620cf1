"""The web app: GET only; every other method on every path is 405; nothing secret on the page."""

from __future__ import annotations

import json
import threading

import pytest
from starlette.testclient import TestClient

from rampnet.common.wire.protocol import Keys
from rampnet.dashboard.app import build_app
from rampnet.dashboard.state import RunState

from .test_state import applied, layout, state

KEY = bytes(range(32))


@pytest.fixture
def client() -> TestClient:
    run = RunState(Keys())
    run.set_layout(layout(), None)
    run.on_message(state(0), 0.0)
    run.on_message(applied(0, "M1"), 0.1)
    return TestClient(build_app(run, threading.Lock()))


PATHS = ["/", "/static/dashboard.js", "/api/snapshot", "/api/events", "/api/plan", "/nowhere"]


@pytest.mark.parametrize("method", ["POST", "PUT", "DELETE", "PATCH", "OPTIONS"])
@pytest.mark.parametrize("path", PATHS)
def test_a_request_that_would_change_anything_is_refused(client, method, path) -> None:
    response = client.request(method, path, content=b'{"rates_veh_h": [200]}')
    assert response.status_code == 405
    assert response.headers["allow"] == "GET, HEAD"


def test_the_page_its_script_and_the_snapshot_are_served(client) -> None:
    page = client.get("/")
    assert page.status_code == 200 and "/static/dashboard.js" in page.text
    assert "http" not in page.text.replace("http-equiv", "")  # no CDN: nothing from elsewhere
    assert "default-src 'self'" in page.headers["content-security-policy"]
    assert client.get("/static/dashboard.js").headers["content-type"].startswith("text/javascript")
    assert client.get("/static/../app.py").status_code == 404
    snapshot = client.get("/api/snapshot").json()
    assert snapshot["header"]["meters"] == ["M1", "M2"]
    assert snapshot["rows"][0]["source"] == ["mpc", None]


def test_no_secret_reaches_the_page(client) -> None:
    body = client.get("/api/snapshot").text
    assert KEY.hex() not in body and "RAMPNET_KEY" not in body
    fields = {"header", "rows", "version", "figures", "alarms", "presence", "coordinator", "ended",
              "bad_messages", "received"}  # fmt: skip
    assert set(json.loads(body)) == fields
