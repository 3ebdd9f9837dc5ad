"""The coordinator's task-submission service on ``tasks/submit``.

Task generators either *query* the key (and get a `TaskReply`: accepted with
the task id, or rejected with a reason) or *put* on it (fire and forget; the
outcome still shows up on ``tasks/events``). Payloads are msgpack or JSON
(encoding ``application/json``, or no encoding and JSON bytes); a query is
answered in the format it came in (`wire_format`), so a plain JSON tool reads
a JSON reply even when it sets no encoding.

A submission is accepted when its cell is inside the map, not an obstacle, and
reachable by at least one robot; the mission supplies the reachability check,
since only it knows where the robots are and which cells are occupied.
Submitting an id again is idempotent: the same id with the same cell gets the
same task accepted again (and is handed to the mission only once), the same id
with another cell is rejected.

Accepted tasks reach the mission through a thread-safe queue (`accepted`)
and an optional callback; rejected ones through the optional ``on_reject``
callback, so that the mission can keep them in its result. Once
`refuse_new` is called (the mission is over), every new submission is
rejected with that reason. The reachability check and the callback run on a
thread of their own, not on Zenoh's network thread: they may take the
mission's locks while the mission waits for a gather without deadlocking it.

A flood is refused cheaply: with a `RateLimit` (a token bucket, by default
`DEFAULT_RATE` submissions per second with bursts of `DEFAULT_BURST_S` seconds'
worth), a submission beyond it is rejected before it is even decoded, with a
reply that says so. The limit is the service's, shared by every submitting
session: Zenoh 1.10 does not tell a queryable which session asked (a query's
``source_info`` is empty unless the querier sets it, and then it is the
querier's word), so one flooding session slows every submitter down, but it
cannot make the coordinator's memory or work grow.
"""

from __future__ import annotations

import itertools
import logging
import queue
import threading
import time
from dataclasses import dataclass
from typing import Callable, Protocol

import zenoh

from ..coords import Coord
from ..keys import MissionKeys
from ..maps import TERRAIN, GridMap
from ..protocol import MSGPACK, ProtocolError, TaskEvent, TaskReply, TaskSubmit, wire_format
from .delivery import tag_options
from .sessions import undeclare_all

log = logging.getLogger(__name__)
DEFAULT_RATE = 200.0     # submissions per second
DEFAULT_BURST_S = 5.0    # a burst may take this many seconds' worth at once


class RateLimit:
    """A token bucket: `rate` per second, at most `burst` at once (thread-safe)."""

    def __init__(self, rate: float, burst: float | None = None, clock: Callable[[], float] = time.monotonic) -> None:
        if not (isinstance(rate, (int, float)) and rate > 0):
            raise ValueError(f"a submission rate must be a positive number per second, got {rate!r}")
        self.rate = float(rate)
        self.burst = float(burst) if burst is not None else max(1.0, self.rate * DEFAULT_BURST_S)
        self._clock = clock
        self._tokens = self.burst
        self._at = clock()
        self._lock = threading.Lock()
        self.limited = 0

    def allow(self) -> bool:
        with self._lock:
            now = self._clock()
            self._tokens = min(self.burst, self._tokens + (now - self._at) * self.rate)
            self._at = now
            if self._tokens >= 1.0:
                self._tokens -= 1.0
                return True
            self.limited += 1
            return False

    @property
    def reason(self) -> str:
        return (f"too many submissions: at most {self.rate:g} per second (bursts of {self.burst:g}) for the "
                f"mission; slow down and submit again")


class Reachability(Protocol):
    def __call__(self, cell: Coord) -> bool:
        """Whether at least one robot can reach ``cell`` now."""
        ...


@dataclass(frozen=True)
class AcceptedTask:
    """A submitted task the mission must now serve."""

    task_id: str
    cell: Coord
    errands: tuple[Coord, ...] = ()      # a task of several errands: all of them, first one ``cell``


class SubmissionService:
    """Validates submissions and hands accepted tasks to the mission.

    `submit` is the whole decision and is usable without Zenoh; `serve` (or
    the constructor's ``session``) puts it on the bus.
    """

    def __init__(self, grid: GridMap, reachable: Reachability, *,
                 on_accept: Callable[[AcceptedTask], None] | None = None,
                 on_reject: Callable[[TaskReply], None] | None = None,
                 admission: Callable[[], str | None] | None = None,
                 clock: Callable[[], int] = lambda: 0, id_prefix: str = "sub",
                 rate: RateLimit | None = None) -> None:
        self.grid = grid
        self.reachable = reachable
        self.on_accept = on_accept
        self.on_reject = on_reject
        self.admission = admission   # a reason to refuse every new task now (e.g. the mission is full), or None
        self._refusal: str | None = None
        self.clock = clock
        self.id_prefix = id_prefix
        self.rate = rate
        self.accepted: queue.Queue[AcceptedTask] = queue.Queue()
        self._cells: dict[str, Coord | tuple[Coord, ...]] = {}   # a task's cell, or its errands
        self._numbers = itertools.count()
        self._lock = threading.Lock()
        self._session: zenoh.Session | None = None
        self._keys: MissionKeys | None = None
        self._entities: list = []
        self._closed = False

    # -- the decision ---------------------------------------------------------------------
    def reserve(self, task_id: str, cell: Coord, errands: tuple[Coord, ...] = ()) -> None:
        """Tell the service about a task the mission has already (e.g. initial tasks), so ids never clash."""
        with self._lock:
            self._cells[task_id] = errands or cell

    def knows(self, task_id: str) -> bool:
        """Whether `task_id` was accepted (or reserved) here."""
        with self._lock:
            return task_id in self._cells

    def refuse_new(self, reason: str) -> None:
        """From now on, reject every submission with ``reason`` (e.g. the mission is over)."""
        with self._lock:
            self._refusal = reason

    def submit(self, request: TaskSubmit) -> TaskReply:
        reply = self._decide(request)
        if not reply.accepted:
            self._rejected(reply)
        return reply

    def _rejected(self, reply: TaskReply) -> None:
        if self.on_reject is not None:
            self.on_reject(reply)

    def _decide(self, request: TaskSubmit) -> TaskReply:
        cell, errands = request.cell, request.errands
        key = errands or cell
        with self._lock:
            if self._refusal is not None:
                return TaskReply.reject(self._refusal, request.task_id, cell, errands)
            if request.task_id is not None and request.task_id in self._cells:
                known = self._cells[request.task_id]
                if known == key:
                    return TaskReply.accept(request.task_id, cell, errands)
                what = f"errands {[list(c) for c in known]}" if isinstance(known[0], tuple) else f"cell {list(known)}"
                return TaskReply.reject(f"task id {request.task_id} is already used for {what}",
                                        request.task_id, cell, errands)
            reason = next((f"errand {k + 1} of {len(errands)}: {why}" if errands else why
                           for k, why in enumerate(map(self._problem, request.chain)) if why is not None), None)
            if reason is None and self.admission is not None:
                reason = self.admission()
            if reason is not None:
                return TaskReply.reject(reason, request.task_id, cell, errands)
            task_id = request.task_id or self._fresh_id()
            self._cells[task_id] = key
        task = AcceptedTask(task_id, cell, errands)
        self.accepted.put(task)
        if self.on_accept is not None:
            self.on_accept(task)
        return TaskReply.accept(task_id, cell, errands)

    def _problem(self, cell: Coord) -> str | None:
        x, y = cell
        if not self.grid.in_bounds(cell):
            return f"cell [{x}, {y}] is outside the {self.grid.width}x{self.grid.height} map"
        if not self.grid.is_free(cell, TERRAIN):
            return f"cell [{x}, {y}] is an obstacle"
        if not self.reachable(cell):
            return f"cell [{x}, {y}] is unreachable by every robot"
        return None

    def _fresh_id(self) -> str:
        while True:
            candidate = f"{self.id_prefix}{next(self._numbers)}"
            if candidate not in self._cells:
                return candidate

    def handle(self, payload: bytes, encoding: object) -> TaskReply:
        """Decode and decide one submission; a malformed one is rejected with the decoding reason, one
        beyond the rate limit before it is decoded."""
        if self.rate is not None and not self.rate.allow():
            reply = TaskReply.reject(self.rate.reason)
            self._rejected(reply)
            return reply
        try:
            request = TaskSubmit.decode(payload, encoding)
        except ProtocolError as error:
            reply = TaskReply.reject(f"malformed submission: {error.reason}")
            self._rejected(reply)
            return reply
        try:
            return self.submit(request)
        except Exception as error:   # noqa: BLE001 - a failing reachability check must still be answered
            log.exception("submission %s failed", request)
            reply = TaskReply.reject(f"internal error: {type(error).__name__}", request.task_id, request.cell)
            self._rejected(reply)
            return reply

    # -- the bus --------------------------------------------------------------------------
    def serve(self, session: zenoh.Session, keys: MissionKeys) -> SubmissionService:
        """Answer queries and take puts on ``tasks/submit``; publish each outcome on ``tasks/events``."""
        self._session, self._keys = session, keys
        self._entities = [
            session.declare_queryable(keys.tasks_submit, self._on_query),
            session.declare_subscriber(keys.tasks_submit, self._on_put),
            session.declare_publisher(keys.tasks_events, encoding=zenoh.Encoding(MSGPACK),
                                      congestion_control=zenoh.CongestionControl.BLOCK),
        ]
        return self

    def _on_query(self, query: zenoh.Query) -> None:
        with query:
            if self._closed:
                return
            payload = query.payload.to_bytes() if query.payload is not None else b""
            encoding = query.encoding if query.payload is not None else None
            reply = self.handle(payload, encoding)
            answer_encoding = wire_format(payload, encoding)
            query.reply(self._keys.tasks_submit, reply.encode(answer_encoding),
                        encoding=zenoh.Encoding(answer_encoding))
            self._publish(reply)

    def _on_put(self, sample: zenoh.Sample) -> None:
        if self._closed or sample.kind != zenoh.SampleKind.PUT:
            return
        self._publish(self.handle(sample.payload.to_bytes(), sample.encoding))

    def _publish(self, reply: TaskReply) -> None:
        if reply.cell is None:
            return   # nothing to say about a submission that had no readable cell
        try:
            event = TaskEvent(reply.status, reply.task_id or "unnamed", reply.cell, self.clock(),
                              reason=reply.reason, errands=reply.errands)
            self._entities[2].put(event.encode(), **tag_options(self._keys.tasks_events))
        except Exception:   # noqa: BLE001 - the reply already went out; an event is best effort
            log.exception("could not publish the event for %s", reply)

    def close(self) -> None:
        self._closed = True
        undeclare_all(self._entities)
        self._entities = []
