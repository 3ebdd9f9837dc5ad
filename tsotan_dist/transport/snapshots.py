"""The coordinator's ``snapshot`` queryable: the whole mission, for whatever joins late.

A display (the page, the console's API, ``tsotan view``) that connects
mid-mission subscribes to the stream, then asks ``snapshot`` once and applies
the answer first. The answer must be the mission as the coordinator holds it
at one timestep, never a mix of two: so a query is kept (not finalized) until
the mission loop, between two timesteps, builds the snapshot (`answer`, from
`ZenohWorld.sync`), after it has published that timestep's task events. One
snapshot is built per timestep however many queries wait, and none when no
one asked. After `finish` (the mission is over) queries are answered at once.
"""

from __future__ import annotations

import logging
import threading
from typing import Callable

import zenoh

from ..keys import MissionKeys
from ..protocol import MSGPACK, Message
from .sessions import undeclare_all

log = logging.getLogger(__name__)


class SnapshotService:
    def __init__(self) -> None:
        self._held: list[zenoh.Query] = []
        self._final: bytes | None = None
        self._lock = threading.Lock()
        self._keys: MissionKeys | None = None
        self._entities: list = []

    def serve(self, session: zenoh.Session, keys: MissionKeys) -> SnapshotService:
        self._keys = keys
        self._entities = [session.declare_queryable(keys.snapshot, self._on_query)]
        return self

    @property
    def asked(self) -> bool:
        with self._lock:
            return bool(self._held)

    def _on_query(self, query: zenoh.Query) -> None:
        with self._lock:
            final = self._final
            if final is None:
                self._held.append(query)
                return
        self._reply(query, final)

    def answer(self, build: Callable[[], Message]) -> None:
        """Build the snapshot now (in the mission loop) if anyone asked, and answer them all."""
        with self._lock:
            held, self._held = self._held, []
        if not held:
            return
        data = build().encode()
        for query in held:
            self._reply(query, data)

    def finish(self, build: Callable[[], Message]) -> None:
        """The mission is over: answer what is held and every later query with the final snapshot."""
        data = build().encode()
        with self._lock:
            self._final = data
            held, self._held = self._held, []
        for query in held:
            self._reply(query, data)

    def _reply(self, query: zenoh.Query, data: bytes) -> None:
        try:
            query.reply(self._keys.snapshot, data, encoding=zenoh.Encoding(MSGPACK))
        except Exception:   # noqa: BLE001 - the querier gave up (timeout)
            log.debug("could not answer a snapshot query", exc_info=True)
        finally:
            query.drop()

    def close(self) -> None:
        undeclare_all(self._entities)
        self._entities = []
        with self._lock:
            held, self._held = self._held, []
        for query in held:
            query.drop()     # no answer: the querier stops waiting at once
