"""The coordinator's task-cancellation service on ``tasks/cancel``.

A client *queries* the key with a `TaskCancel` (msgpack or JSON, ``{"id": ..}``)
and gets a `TaskCancelReply`: ``cancelled``, ``done`` or ``unknown``, with a
reason. The answer is the mission's own, never a guess: the query is kept
(not finalized) until the mission loop has taken the cancellation in at its
next timestep (`take`, from `World.cancellations`) and the policy has decided
it; then `answer` replies with what the policy says about the task (`outcome`)
and finalizes the query. So the reply of a cancellation comes about one tick
after it was asked, and "cancelled" means the task will never be done.

Who may cancel is who may submit: the hub's access rules let the ``submitter``
role query ``tasks/cancel`` (tsotan_dist/transport/access.py).

Zenoh calls back on its own threads; the callback only decodes and queues, so
it never waits on the mission. After `finish` (the mission is over) every
request is answered at once from the final state.
"""

from __future__ import annotations

import logging
import queue
import threading
from dataclasses import dataclass
from typing import Callable

import zenoh

from ..keys import MissionKeys
from ..protocol import ProtocolError, TaskCancel, TaskCancelReply, wire_format
from .sessions import undeclare_all

log = logging.getLogger(__name__)

Outcome = Callable[[str], TaskCancelReply]   # what the mission says about a task id now


@dataclass
class _Asked:
    task_id: str
    query: zenoh.Query | None
    reply_format: str


class CancelService:
    """Queues cancellations from the bus for the mission loop and answers them once decided."""

    def __init__(self) -> None:
        self._asked: queue.Queue[_Asked] = queue.Queue()
        self._taken: list[_Asked] = []          # handed to the mission loop, not answered yet
        self._final: Outcome | None = None
        self._lock = threading.Lock()
        self._keys: MissionKeys | None = None
        self._entities: list = []
        self._closed = False

    # -- the mission loop's side ----------------------------------------------------------
    def take(self, defer: Callable[[str], bool] = lambda task_id: False) -> list[str]:
        """The task ids asked since the last call, for the mission to cancel now; an id `defer` holds
        back (e.g. a submission accepted but not taken in yet) is offered again next time."""
        taken, later = [], []
        while True:
            try:
                asked = self._asked.get_nowait()
            except queue.Empty:
                break
            (later if defer(asked.task_id) else taken).append(asked)
        for asked in later:
            self._asked.put(asked)
        with self._lock:
            self._taken.extend(taken)
        return [asked.task_id for asked in taken]

    def answer(self, outcome: Outcome) -> None:
        """Reply to every cancellation taken so far, with what the mission says now."""
        with self._lock:
            taken, self._taken = self._taken, []
        for asked in taken:
            self._reply(asked, outcome(asked.task_id))

    def finish(self, outcome: Outcome) -> None:
        """The mission is over: answer everything still asked, and every later request at once."""
        with self._lock:
            self._final = outcome
            taken, self._taken = self._taken, []
        while True:
            try:
                taken.append(self._asked.get_nowait())
            except queue.Empty:
                break
        for asked in taken:
            self._reply(asked, outcome(asked.task_id))

    # -- the bus --------------------------------------------------------------------------
    def serve(self, session: zenoh.Session, keys: MissionKeys) -> CancelService:
        self._keys = keys
        self._entities = [session.declare_queryable(keys.tasks_cancel, self._on_query)]
        return self

    def _on_query(self, query: zenoh.Query) -> None:
        payload = query.payload.to_bytes() if query.payload is not None else b""
        encoding = query.encoding if query.payload is not None else None
        reply_format = wire_format(payload, encoding)
        if self._closed:
            query.drop()
            return
        try:
            request = TaskCancel.decode(payload, encoding)
        except ProtocolError as error:
            self._reply(_Asked("", query, reply_format),
                        TaskCancelReply("unknown", reason=f"malformed cancellation: {error.reason}"))
            return
        asked = _Asked(request.task_id, query, reply_format)
        with self._lock:
            final = self._final
        if final is not None:
            self._reply(asked, final(request.task_id))
        else:
            self._asked.put(asked)

    def _reply(self, asked: _Asked, reply: TaskCancelReply) -> None:
        if asked.query is None:
            return
        try:
            asked.query.reply(self._keys.tasks_cancel, reply.encode(asked.reply_format),
                              encoding=zenoh.Encoding(asked.reply_format))
        except Exception:   # noqa: BLE001 - the querier may have given up (timeout); nothing to tell it then
            log.debug("could not answer the cancellation of %s", asked.task_id, exc_info=True)
        finally:
            asked.query.drop()

    def close(self) -> None:
        self._closed = True
        undeclare_all(self._entities)
        self._entities = []
        # Queries still held would keep their queriers waiting for their whole timeout.
        with self._lock:
            taken, self._taken = self._taken, []
        while True:
            try:
                taken.append(self._asked.get_nowait())
            except queue.Empty:
                break
        for asked in taken:
            self._reply(asked, TaskCancelReply("unknown", asked.task_id or None, "the coordinator stopped"))
