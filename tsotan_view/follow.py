"""Feed a `MissionView` from a mission's Zenoh keys: subscriptions and two gets, nothing written.

Everything arrives on the asyncio loop through `AioBridge`, in arrival order.
A viewer that connects mid-mission subscribes first, then asks once for what
is not repeated on the bus: the mission's map and parameters (``mission``),
each robot's hello, and the coordinator's `MissionSnapshot` (``snapshot``:
every robot and task with its state, the occupied cells, the J/Ω history, as
the coordinator held them after one timestep), which the view applies under
what the stream already brought newer (tsotan_view/model.py).
"""

from __future__ import annotations

import asyncio
import logging
from typing import Callable

import zenoh

from tsotan_dist.keys import MissionKeys
from tsotan_dist.protocol import (ClockTick, Message, MissionEvent, MissionInfo, MissionSnapshot, MissionStatus,
                                  OccupiedCells, Plan, ProtocolError, RobotHello, RobotState, Shutdown, TaskEvent)
from tsotan_dist.transport.aio import AioBridge
from tsotan_dist.transport.delivery import Delivery, misdelivered

from .model import MissionView

log = logging.getLogger(__name__)

ASK_TIMEOUT_S = 2.0
SNAPSHOT_TIMEOUT_S = 5.0   # the coordinator answers between two ticks


class BusFollower:
    """Keeps `view` up to date with mission `keys` on `session`; calls `changed()` after each update."""

    def __init__(self, session: zenoh.Session, keys: MissionKeys, view: MissionView,
                 changed: Callable[[], None] = lambda: None) -> None:
        self.session = session
        self.keys = keys
        self.view = view
        self.changed = changed
        self.bridge: AioBridge | None = None
        self.snapshot: asyncio.Task | None = None   # the snapshot asked for at start, applied when it comes

    async def start(self) -> None:
        keys = self.keys
        self.bridge = bridge = AioBridge(self.session)
        for key, kind in ((keys.mission_info, MissionInfo), (keys.all_hellos, RobotHello),
                          (keys.all_states, RobotState), (keys.all_plans, Plan),
                          (keys.clock, ClockTick), (keys.occupied, OccupiedCells), (keys.tasks_events, TaskEvent),
                          (keys.status, MissionStatus), (keys.control, Shutdown),
                          (keys.mission_events, MissionEvent)):
            bridge.subscribe(key, self._handler(kind))
        bridge.subscribe_liveliness(keys.all_alive, self._liveliness, history=True)
        await asyncio.gather(self._ask(keys.mission_info, MissionInfo), self._ask(keys.all_hellos, RobotHello))
        # After the hellos (it is newer). Not waited for: before the mission's first tick the coordinator
        # holds the query until it starts, and a view started with the mission sees it all anyway.
        self.snapshot = asyncio.create_task(self._ask(keys.snapshot, MissionSnapshot, SNAPSHOT_TIMEOUT_S))

    async def _ask(self, selector: str, kind: type[Message], timeout: float = ASK_TIMEOUT_S) -> None:
        """What was put before this viewer listened: one get, every answer applied like a sample."""
        replies = await self.bridge.get(selector, timeout=timeout, target=zenoh.QueryTarget.ALL,
                                        consolidation=zenoh.ConsolidationMode.NONE)
        for reply in replies:
            if reply.ok is not None:
                self._take(Delivery.of(reply.ok), kind)

    def _handler(self, kind: type[Message]):
        def handle(sample: Delivery) -> None:
            if sample.is_put:
                self._take(sample, kind)
        return handle

    def _take(self, sample: Delivery, kind: type[Message]) -> None:
        if misdelivered(sample.key_expr, sample.attachment):   # a reply to a get (samples are checked by the bridge)
            return
        try:
            message = kind.decode(sample.payload, sample.encoding)
        except ProtocolError as error:
            log.warning("dropped a message on %s: %s", sample.key_expr, error.reason)
            return
        robot_id = getattr(message, "robot_id", None)
        if robot_id is not None and self.keys.robot_of(sample.key_expr) != robot_id:
            log.warning("dropped %s from %s on %s", kind.TYPE, robot_id, sample.key_expr)
            return
        self.view.apply(message)
        self.changed()

    def _liveliness(self, sample: Delivery) -> None:
        robot_id = self.keys.robot_of(sample.key_expr)
        if robot_id is not None:
            self.view.set_alive(robot_id, sample.kind == zenoh.SampleKind.PUT)
            self.changed()

    def close(self) -> None:
        if self.snapshot is not None:
            self.snapshot.cancel()
        if self.bridge is not None:
            self.bridge.close()
