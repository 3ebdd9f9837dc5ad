"""The console's HTTP API, beside the page (docs/view.md, "The HTTP API"; the OpenAPI document is
`openapi.document` at ``/api/openapi.json``).

Reading (``GET``) needs the read token; writing (``POST /api/tasks``,
``DELETE /api/tasks/{id}``) the write token, which exists only when the
console holds the submitter's credential (tsotan_view/console.py). Every
answer about a task comes from the coordinator's own reply.
"""

from __future__ import annotations

import asyncio
import json
from typing import Any

from aiohttp import web

from tsotan_dist.protocol import MAX_TEXT, ProtocolError, TaskReply, TaskSubmit

from .console import BusConsole, ConsoleError
from .doors import may_write
from .model import ROBOT_STATES, TASK_STATES, MissionView, finite_or_none
from .openapi import document

MAX_BATCH = 1000
MAX_BODY_BYTES = 1 << 20
SUBMIT_CONCURRENCY = 8
EVENT_POLL_S = 0.1


def _dumps(value) -> str:
    return json.dumps(value, separators=(",", ":"), allow_nan=False)


def _json(value: Any, status: int = 200) -> web.Response:
    return web.json_response(value, status=status, dumps=_dumps)


def _problem(status: int, message: str) -> web.Response:
    return _json({"error": message[:MAX_TEXT * 2]}, status)


def _reply_json(reply: TaskReply) -> dict:
    out = {"status": reply.status, "id": reply.task_id, "cell": list(reply.cell) if reply.cell else None,
           "reason": reply.reason}
    if reply.errands:
        out["errands"] = [list(c) for c in reply.errands]
    return out


def _one_task(item: Any, where: str) -> TaskSubmit:
    """One task of a POST body: {"x", "y"} or {"cell": [x, y]} or {"errands": [[x, y], ...]} (visited in
    order), optional "id"."""
    if not isinstance(item, dict):
        raise ValueError(f"{where}: a task is an object")
    errands: tuple = ()
    if "errands" in item:
        chain = item["errands"]
        if not isinstance(chain, list) or not chain or not all(isinstance(c, list) and len(c) == 2 for c in chain):
            raise ValueError(f"{where}: errands must be a non-empty list of cells [x, y]")
        errands, cell = tuple(tuple(c) for c in chain), [None, None]
    elif "cell" in item:
        cell = item["cell"]
    else:
        cell = [item.get("x"), item.get("y")]
    if not isinstance(cell, list) or len(cell) != 2:
        raise ValueError(f"{where}: cell must be [x, y]")
    try:
        return TaskSubmit(cell[0], cell[1], item.get("id"), errands)
    except ProtocolError as error:
        raise ValueError(f"{where}: {error.reason}") from None


def add_routes(app: web.Application, view: MissionView, console: BusConsole | None, mode: str = "live") -> None:
    async def mission(request: web.Request) -> web.Response:
        return _json(mission_json(view, mode, may_write(request) and console is not None))

    async def tasks(request: web.Request) -> web.Response:
        wanted = [s for s in request.query.get("state", "").split(",") if s]
        unknown = [s for s in wanted if s not in TASK_STATES]
        if unknown:
            return _problem(400, f"unknown state {unknown[0]!r}: one of {', '.join(TASK_STATES)}")
        rows = view.task_list()
        if wanted:
            rows = [row for row in rows if row["state"] in wanted]
        return _json({"t": view.t, "tasks": rows})

    async def robots(_request: web.Request) -> web.Response:
        return _json({"t": view.t, "robots": view.robot_list()})

    async def openapi(_request: web.Request) -> web.Response:
        return _json(document())

    async def events(request: web.Request) -> web.StreamResponse:
        response = web.StreamResponse(headers={"Content-Type": "text/event-stream", "Cache-Control": "no-store"})
        await response.prepare(request)
        after = int(request.query["after"]) if request.query.get("after", "").isdigit() else 0
        try:
            # A client that went away is noticed here, not only at the next write: a quiet stream would
            # otherwise live on until the server's shutdown timeout.
            while request.transport is not None and not request.transport.is_closing():
                for event in [e for e in view.events if e["seq"] > after]:
                    await response.write(f"id: {event['seq']}\ndata: {_dumps(event)}\n\n".encode())
                    after = event["seq"]
                await asyncio.sleep(EVENT_POLL_S)
        except (ConnectionResetError, asyncio.CancelledError):
            pass
        return response

    async def submit(request: web.Request) -> web.Response:
        refused = _writable(request, console)
        if refused is not None:
            return refused
        if request.content_length is not None and request.content_length > MAX_BODY_BYTES:
            return _problem(413, f"at most {MAX_BODY_BYTES} bytes")
        try:
            body = json.loads(await request.text())
        except (ValueError, UnicodeDecodeError) as error:
            return _problem(400, f"the body is not JSON: {error}")
        single = isinstance(body, dict) and "tasks" not in body
        items = [body] if single else (body.get("tasks") if isinstance(body, dict) else body)
        if not isinstance(items, list) or not 1 <= len(items) <= MAX_BATCH:
            return _problem(400, f"send one task, or a list (or {{\"tasks\": [...]}}) of 1 to {MAX_BATCH}")
        try:
            requests = [_one_task(item, f"tasks[{k}]") for k, item in enumerate(items)]
        except ValueError as error:
            return _problem(400, str(error))
        gate = asyncio.Semaphore(SUBMIT_CONCURRENCY)

        async def one(task: TaskSubmit) -> dict:
            async with gate:
                return _reply_json(await console.submit(task))
        try:
            replies = await asyncio.gather(*(one(task) for task in requests))
        except ConsoleError as error:
            return _problem(504, str(error))
        except ProtocolError as error:
            return _problem(502, f"unreadable reply from the coordinator: {error.reason}")
        if single:
            return _json(replies[0], 201 if replies[0]["status"] == "accepted" else 422)
        return _json({"replies": replies})

    async def cancel(request: web.Request) -> web.Response:
        refused = _writable(request, console)
        if refused is not None:
            return refused
        task_id = request.match_info["task_id"]
        try:
            reply = await console.cancel(task_id)
        except ProtocolError as error:
            return _problem(400, error.reason)
        except ConsoleError as error:
            return _problem(504, str(error))
        status = {"cancelled": 200, "done": 409, "unknown": 404}[reply.status]
        return _json({"status": reply.status, "id": reply.task_id, "reason": reply.reason, "t": reply.t}, status)

    app.router.add_get("/api/mission", mission)
    app.router.add_get("/api/tasks", tasks)
    app.router.add_post("/api/tasks", submit)
    app.router.add_delete("/api/tasks/{task_id}", cancel)
    app.router.add_get("/api/robots", robots)
    app.router.add_get("/api/events", events)
    app.router.add_get("/api/openapi.json", openapi)


def _writable(request: web.Request, console: BusConsole | None) -> web.Response | None:
    if not may_write(request):
        return _problem(403, "writing needs the write token")
    if console is None:
        return _problem(503, "this console has no submitter credential: it only reads (tsotan view "
                             "--submitter-config FILE)")
    return None


def mission_json(view: MissionView, mode: str, can_write: bool) -> dict:
    rows = view.robot_rows()
    tasks = [row["state"] for row in view.task_rows()]
    status = view.status
    omega = finite_or_none(status.omega) if status is not None else None
    gamma = view.info.gamma if view.info is not None else None
    return {
        "mission": view.mission, "mode": mode, "t": view.t, "over": view.over, "joined_at": view.joined_at,
        "robots": {state: sum(row["state"] == state for row in rows) for state in ROBOT_STATES},
        "tasks": {state: tasks.count(state) for state in TASK_STATES},
        "J": finite_or_none(status.assignment_makespan) if status is not None else None,
        "omega": omega, "gamma": gamma,
        "gamma_omega": round(gamma * omega, 3) if omega is not None and gamma is not None else None,
        "status_t": status.t if status is not None else None,
        "tick_s": view.info.tick_s if view.info is not None else None,
        "can_write": can_write,
    }
