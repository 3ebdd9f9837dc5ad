"""The one bridge between Zenoh callbacks and an asyncio event loop.

Zenoh calls back on its own threads; everything a process decides happens on
its event loop. The bridge's callbacks run directly on Zenoh's network thread
(``indirect=False``) and do nothing but copy what the handler needs into plain
data (`delivery.Delivery` for a sample, `delivery.Request` for a query: key,
payload bytes, encoding, attachment, parameters) and hand that to the loop with
``call_soon_threadsafe``, so:

* a handler never reads a Zenoh object after Zenoh's callback returned;
* a sample whose key tag names another key than the one it arrived on (a
  Zenoh reconnect mixed up key ids: `delivery`) is dropped there, counted in
  `misdelivered`, and never reaches a handler;

* items reach the loop in the order they arrived, across all subscriptions of
  the bridge (a plan published before a clock tick is handled before it);
* no extra Python thread is started per subscription, so an open session
  cannot keep the interpreter from exiting;
* a query is always finalized (dropped) once its handler is done: a query that
  is kept makes the querier wait for its whole timeout.

After `close` nothing more is delivered (Zenoh may still call back for a
moment after a session closes).
"""

from __future__ import annotations

import asyncio
import inspect
import logging
from typing import Any, Awaitable, Callable

import zenoh

from .delivery import Delivery, MisdeliveryLog, Request, misdelivered

log = logging.getLogger(__name__)

SampleHandler = Callable[[Delivery], Any]
QueryHandler = Callable[[Request], Awaitable[None] | None]


class AioBridge:
    """Subscriptions, queryables and gets of one session, delivered on one event loop."""

    def __init__(self, session: zenoh.Session, loop: asyncio.AbstractEventLoop | None = None) -> None:
        self.session = session
        self.loop = loop or asyncio.get_running_loop()
        self.closed = False
        self._entities: list[Any] = []
        self._tasks: set[asyncio.Task] = set()
        self.misdelivered = MisdeliveryLog()   # samples dropped for a key tag of another key

    # -- delivery --------------------------------------------------------------------
    def _post(self, function: Callable[..., Any], *args: Any) -> bool:
        if self.closed:
            return False
        try:
            self.loop.call_soon_threadsafe(function, *args)
        except RuntimeError:   # the loop is closed: the process is going away
            return False
        return True

    def _run(self, handler: Callable[[Any], Any], item: Any, finalize: Callable[[], None] | None) -> None:
        if self.closed:
            if finalize:
                finalize()
            return
        try:
            outcome = handler(item)
        except Exception:   # noqa: BLE001 - one bad message must not stop the process
            log.exception("handler for %s failed", getattr(item, "key_expr", item))
            outcome = None
        if inspect.isawaitable(outcome):
            task = self.loop.create_task(self._await(outcome, finalize))
            self._tasks.add(task)
            task.add_done_callback(self._tasks.discard)
        elif finalize:
            finalize()

    @staticmethod
    async def _await(outcome: Awaitable[Any], finalize: Callable[[], None] | None) -> None:
        try:
            await outcome
        except asyncio.CancelledError:
            raise
        except Exception:   # noqa: BLE001
            log.exception("async handler failed")
        finally:
            if finalize:
                finalize()

    def _forward(self, handler: SampleHandler) -> zenoh.handlers.Callback:
        def arrived(sample: zenoh.Sample) -> None:
            if self.closed:
                return
            delivery = Delivery.of(sample)   # copied now: nothing is read from Zenoh's sample later
            if misdelivered(delivery.key_expr, delivery.attachment):
                self._post(self.misdelivered.dropped, delivery.key_expr)
                return
            self._post(self._run, handler, delivery, None)
        return zenoh.handlers.Callback(arrived, indirect=False)

    # -- declarations ------------------------------------------------------------------
    def subscribe(self, key: str, handler: SampleHandler) -> None:
        """Call ``handler(delivery)`` on the loop for every sample on ``key`` (a `Delivery`: plain copies)."""
        self._entities.append(self.session.declare_subscriber(key, self._forward(handler)))

    def subscribe_liveliness(self, key: str, handler: SampleHandler, history: bool = True) -> None:
        """Call ``handler(delivery)`` on the loop when a token on ``key`` appears (PUT) or goes (DELETE)."""
        self._entities.append(self.session.liveliness().declare_subscriber(key, self._forward(handler),
                                                                           history=history))

    def queryable(self, key: str, handler: QueryHandler) -> None:
        """Call ``handler(request)`` on the loop (it may be async; a `Request`: key, parameters, payload and
        encoding copied, and the query kept only to reply); the query is dropped when it returns."""
        def arrived(query: zenoh.Query) -> None:
            if self.closed:
                query.drop()
                return
            request = Request(query)
            if not self._post(self._run, handler, request, request.drop):
                request.drop()
        self._entities.append(self.session.declare_queryable(
            key, zenoh.handlers.Callback(arrived, indirect=False)))

    async def get(self, selector: str, *, timeout: float, **options: Any) -> list[zenoh.Reply]:
        """Every reply to a get, without blocking the loop (the get waits in a worker thread)."""
        replies = self.session.get(selector, timeout=timeout, **options)
        return await asyncio.to_thread(list, replies)

    def close(self) -> None:
        """Stop delivering; undeclare everything this bridge declared."""
        self.closed = True
        for entity in reversed(self._entities):
            try:
                entity.undeclare()
            except Exception:   # noqa: BLE001 - the session may be closed already
                pass
        self._entities.clear()
        for task in list(self._tasks):
            task.cancel()
