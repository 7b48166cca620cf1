"""The dashboard's web app (Starlette): the page, its script, a snapshot and a stream of updates.

Routes, every one ``GET`` (and ``HEAD``) only; any other method on any path is answered
``405 Method Not Allowed`` before routing, so no request can change anything:

==================  ========================================================================
``/``               the page (static HTML from the package)
``/static/<file>``  its script and style sheet (served from the package: no CDN, no build)
``/api/snapshot``   the whole state as JSON: header (meters, stations, freeways), every step's
                    row, figures, alarms
``/api/events``     server-sent events: an ``update`` with the rows changed since the last one
                    and the live figures, at each change (checked every 0.1 s) and at least
                    every second (alarms that come with time, e.g. a stale agent)
==================  ========================================================================
"""

from __future__ import annotations

import asyncio
import json
import threading
from collections.abc import AsyncIterator, Awaitable, Callable, MutableMapping
from importlib import resources
from typing import Any

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse, PlainTextResponse, Response, StreamingResponse
from starlette.routing import Route

from rampnet.dashboard.state import RunState

__all__ = ["READ_METHODS", "build_app"]

#: The only methods the dashboard answers.
READ_METHODS = ("GET", "HEAD")
_STATIC = {
    "dashboard.js": "text/javascript",
    "dashboard.css": "text/css",
    "favicon.svg": "image/svg+xml",
}
_HEADERS = {
    # Everything comes from this server; nothing is framed, sniffed or sent elsewhere.
    "Content-Security-Policy": "default-src 'self'; frame-ancestors 'none'; form-action 'none'",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-store",
}
Scope = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[MutableMapping[str, Any]]]
Send = Callable[[MutableMapping[str, Any]], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]


def _asset(name: str) -> bytes:
    return resources.files("rampnet.dashboard").joinpath("static", name).read_bytes()


class _ReadOnly:
    """ASGI middleware: 405 for any method but GET and HEAD, and the security headers."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["method"] not in READ_METHODS:
            response = PlainTextResponse(
                "the dashboard is read-only: GET only\n",
                status_code=405,
                headers={"Allow": ", ".join(READ_METHODS), **_HEADERS},
            )
            await response(scope, receive, send)
            return

        async def send_with_headers(message: MutableMapping[str, Any]) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                headers += [(k.lower().encode(), v.encode()) for k, v in _HEADERS.items()]
                message["headers"] = headers
            await send(message)

        await self.app(scope, receive, send_with_headers)


def build_app(state: RunState, lock: threading.Lock, heartbeat_s: float = 1.0) -> ASGIApp:
    """The dashboard's ASGI app over ``state`` (read under ``lock``).

    Parameters
    ----------
    state : RunState
        What the bus reader folds messages into.
    lock : threading.Lock
        The reader's lock.
    heartbeat_s : float
        Longest time between two updates on the event stream (s).

    Returns
    -------
    ASGI application
        Starlette behind the read-only middleware.
    """

    async def page(request: Request) -> Response:
        return Response(_asset("index.html"), media_type="text/html; charset=utf-8")

    async def static(request: Request) -> Response:
        name = request.path_params["name"]
        if name not in _STATIC:
            return PlainTextResponse("not found\n", status_code=404)
        return Response(_asset(name), media_type=_STATIC[name])

    async def snapshot(request: Request) -> Response:
        with lock:
            body = state.snapshot()
        return JSONResponse(body)

    async def events(request: Request) -> Response:
        async def stream() -> AsyncIterator[str]:
            sent_version, header_final = -1, False
            waited = heartbeat_s
            while True:
                if state.version != sent_version or waited >= heartbeat_s:
                    with lock:
                        version = state.version
                        update: dict[str, Any] = {
                            "rows": state.rows_since(sent_version),
                            **state.live(),
                        }
                        if not header_final:  # until the layout is in, the header grows
                            update["header"] = state.header()
                            header_final = state.layout is not None
                    sent_version, waited = version, 0.0
                    yield f"event: update\ndata: {json.dumps(update)}\n\n"
                await asyncio.sleep(0.1)
                waited += 0.1

        return StreamingResponse(
            stream(), media_type="text/event-stream", headers={"X-Accel-Buffering": "no"}
        )

    routes = [
        Route("/", page, methods=["GET"]),
        Route("/static/{name}", static, methods=["GET"]),
        Route("/api/snapshot", snapshot, methods=["GET"]),
        Route("/api/events", events, methods=["GET"]),
    ]
    return _ReadOnly(Starlette(routes=routes))
