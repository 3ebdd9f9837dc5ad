"""The view's web server (aiohttp): one page, its script, the frames as JSON and a WebSocket.

* ``GET /`` the page, ``GET /static/<file>`` its script and style (shipped in
  this package: nothing is fetched from the internet, the page works offline);
* ``GET /api/state`` what the page needs now, as JSON: live
  ``{"info", "frame", "history"}``, replay ``{"info", "frames", "history"}``;
* ``GET /ws`` (live only): a WebSocket that sends ``{"info": ...}`` once the
  mission's map is known, then ``{"frame": ..., "history": [new points]}``
  whenever the mission changed, at most every `PUSH_INTERVAL_S`. The first
  frame has every task; the next ones every robot but only the tasks changed
  since the frame before (``tasks_partial``), which the page merges: at 1,000
  tasks a frame is then a few kB instead of ~150 kB to build, send and parse.

* ``/api/mission``, ``/api/tasks`` (``GET``, ``POST``), ``/api/tasks/{id}``
  (``DELETE``), ``/api/robots``, ``/api/events``, ``/api/openapi.json`` (live
  only): the console's HTTP API (tsotan_view/api.py).

Every route is behind the doors (tsotan_view/doors.py): a token, the Host and
the Origin checked, 4xx on bad requests, header and idle timeouts. One frame
is built per change and shared by every open page, so the cost does not grow
with the number of viewers' robots times pages.
"""

from __future__ import annotations

import asyncio
import json
import logging
from importlib import resources
from typing import Protocol

from aiohttp import WSCloseCode, WSMsgType, web

from . import api
from .console import BusConsole
from .doors import IDLE_TIMEOUT_S, Doors, GuardedSite, doors_middleware, errors_middleware, quiet_aiohttp_logs
from .model import MissionView, info_json

log = logging.getLogger(__name__)

PUSH_INTERVAL_S = 0.05   # at most 20 frames a second: a 10 ticks/s mission is shown within a tick
SOCKETS = web.AppKey("sockets", set)
STATIC_TYPES = {".js": "text/javascript", ".css": "text/css", ".html": "text/html"}


class Source(Protocol):
    def state(self) -> dict: ...


class LiveSource:
    """A `MissionView` fed by the bus; `changed` is called by the follower after each update."""

    def __init__(self, view: MissionView) -> None:
        self.view = view
        self.wake = asyncio.Event()
        self._frame: tuple[int, dict] | None = None
        self._update: tuple[int, int, dict] | None = None

    def changed(self) -> None:
        self.wake.set()

    def info(self) -> dict | None:
        return info_json(self.view.info, "live") if self.view.info is not None else None

    def frame(self) -> dict:
        """The current frame, built at most once per version of the view."""
        if self._frame is None or self._frame[0] != self.view.version:
            self._frame = (self.view.version, self.view.frame())
        return self._frame[1]

    def update(self, since: int) -> dict:
        """The frame of the current version with only the tasks changed after version `since`."""
        version = self.view.version
        if self._update is None or self._update[:2] != (version, since):
            self._update = (version, since, self.view.frame(tasks_since=since))
        return self._update[2]

    def state(self) -> dict:
        return {"info": self.info(), "frame": self.frame(), "history": self.view.history}


class ReplaySource:
    def __init__(self, document: dict) -> None:
        self.document = document

    def state(self) -> dict:
        return self.document


def _static(name: str) -> bytes:
    return resources.files("tsotan_view").joinpath("static", name).read_bytes()


def build_app(source: Source, doors: Doors, console: BusConsole | None = None) -> web.Application:
    app = web.Application(middlewares=[doors_middleware(doors), errors_middleware],
                          client_max_size=api.MAX_BODY_BYTES)
    app[SOCKETS] = set()
    app.on_shutdown.append(_close_sockets)
    page = _static("index.html")

    async def index(_request: web.Request) -> web.Response:
        return web.Response(body=page, content_type="text/html")

    async def static(request: web.Request) -> web.Response:
        name = request.match_info["name"]
        suffix = name[name.rfind("."):] if "." in name else ""
        if "/" in name or suffix not in STATIC_TYPES:
            raise web.HTTPNotFound()
        try:
            body = _static(name)
        except FileNotFoundError:
            raise web.HTTPNotFound() from None
        return web.Response(body=body, content_type=STATIC_TYPES[suffix])

    async def state(_request: web.Request) -> web.Response:
        return web.json_response(source.state(), dumps=_dumps)

    app.router.add_get("/", index)
    app.router.add_get("/static/{name}", static)
    app.router.add_get("/api/state", state)
    if isinstance(source, LiveSource):
        async def push(request: web.Request) -> web.WebSocketResponse:
            return await _push(request, source)
        app.router.add_get("/ws", push)
        api.add_routes(app, source.view, console)
    return app


async def _close_sockets(app: web.Application) -> None:
    """On shutdown, open pages are told goodbye at once (the server would otherwise wait for them)."""
    for socket in list(app[SOCKETS]):
        await socket.close(code=WSCloseCode.GOING_AWAY, message=b"the view stopped")


def _dumps(value) -> str:
    return json.dumps(value, separators=(",", ":"), allow_nan=False)


async def _push(request: web.Request, source: LiveSource) -> web.WebSocketResponse:
    """Frames to one page until it goes away; what the page sends is ignored (the view is read-only)."""
    socket = web.WebSocketResponse(heartbeat=20)
    await socket.prepare(request)
    request.app[SOCKETS].add(socket)
    drain = asyncio.create_task(_ignore_incoming(socket))   # ends when the page goes
    sent_info, sent_history, sent_version = False, 0, -1
    try:
        while not drain.done():
            if not sent_info and source.view.info is not None:
                await socket.send_str(_dumps({"info": source.info()}))
                sent_info = True
            if source.view.version != sent_version:
                frame = source.frame() if sent_version < 0 else source.update(sent_version)
                sent_version = source.view.version
                history = source.view.history
                # A status of the same timestep replaces the last point: resend from it.
                start = max(0, min(sent_history, len(history)) - 1)
                await socket.send_str(_dumps({"frame": frame, "history": history[start:],
                                              "history_from": start}))
                sent_history = len(history)
            source.wake.clear()
            await asyncio.sleep(PUSH_INTERVAL_S)
            if source.view.version == sent_version and (sent_info or source.view.info is None):
                waiter = asyncio.create_task(source.wake.wait())
                await asyncio.wait({waiter, drain}, return_when=asyncio.FIRST_COMPLETED)
                waiter.cancel()
    except ConnectionResetError:
        pass
    finally:
        drain.cancel()
        request.app[SOCKETS].discard(socket)
    return socket


async def _ignore_incoming(socket: web.WebSocketResponse) -> None:
    async for message in socket:
        if message.type == WSMsgType.ERROR:
            break


async def serve(source: Source, host: str, port: int, doors: Doors,
                console: BusConsole | None = None) -> web.AppRunner:
    """Start serving on ``host:port`` (port 0: any free one); the caller cleans the runner up."""
    quiet_aiohttp_logs()
    runner = web.AppRunner(build_app(source, doors, console), access_log=None, keepalive_timeout=IDLE_TIMEOUT_S,
                           handle_signals=False)
    await runner.setup()
    site = GuardedSite(runner, host, port)
    await site.start()
    return runner


def bound_port(runner: web.AppRunner) -> int:
    return runner.addresses[0][1]
