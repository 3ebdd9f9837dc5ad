"""The coordinator's side of the bus, apart from cost gathering and submissions.

It publishes plans, clock ticks, occupied cells, task events, mission status,
the mission's map and parameters (also answered to late askers) and shutdown, all reliably (``CongestionControl.BLOCK``: the default DROP
loses messages under load) and with one QoS, so an agent sees them in the
order they were published. It collects the robots' state reports and hellos.

Everything it publishes names the mission run's ``instance``; a hello or a
state report of another run is dropped, and so is a report the optional
``check`` finds impossible (a robot where it could not have got to).

Callbacks (``on_state``, ``on_hello``) run on a thread of their own (one per
subscription, not Zenoh's network thread): they may block, and must be
thread-safe.

Every message it publishes carries the tag of its key, and a report whose tag
names another key is dropped and counted (`misdelivered`): Zenoh can mix up
keys when a client reconnects (`transport.delivery`).
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Callable, Iterable, Mapping, Protocol

import zenoh

from ..coords import Coord
from ..keys import MissionKeys
from ..protocol import (MSGPACK, ClockTick, Message, MissionInfo, MissionStatus, OccupiedCells, Plan,
                        ProtocolError, RobotHello, RobotState, Shutdown, TaskEvent)
from .delivery import MisdeliveryLog, misdelivered, tag_options
from .sessions import undeclare_all

log = logging.getLogger(__name__)


class StateCheck(Protocol):
    def problem(self, state: RobotState, clock_t: int) -> str | None:
        """Why this report cannot be true now that the clock is at ``clock_t`` (None: believe it)."""
        ...


class CoordinatorBus:
    """Publishers and state collection of one mission, on the coordinator's (hub) session."""

    def __init__(self, session: zenoh.Session, keys: MissionKeys, *, instance: str | None = None,
                 on_state: Callable[[RobotState], None] | None = None,
                 on_hello: Callable[[RobotHello], None] | None = None, check: StateCheck | None = None) -> None:
        self.session = session
        self.keys = keys
        self.instance = instance
        self.check = check
        self._clock_t = 0
        self.on_state = on_state
        self.on_hello = on_hello
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._states: dict[str, RobotState] = {}
        self._state_changed = threading.Condition()
        self._closed = False
        self.misdelivered = MisdeliveryLog("coordinator")   # reports dropped for a key tag of another key
        self._subscribers = [
            session.declare_subscriber(keys.all_states, self._state),
            session.declare_subscriber(keys.all_hellos, self._hello),
        ]

    # -- publishing -----------------------------------------------------------------------
    def _put(self, key: str, message: Message) -> None:
        publisher = self._publishers.get(key)
        if publisher is None:
            publisher = self.session.declare_publisher(key, encoding=zenoh.Encoding(MSGPACK),
                                                       congestion_control=zenoh.CongestionControl.BLOCK)
            self._publishers[key] = publisher
        publisher.put(message.encode(), **tag_options(key))

    def publish_plan(self, plan: Plan) -> None:
        """Publish a plan for this mission run (``plan.instance`` is set to the bus's)."""
        plan = Plan(plan.robot_id, plan.round, plan.start_t, plan.cells, self.instance)
        self._put(self.keys.agent_plan(plan.robot_id), plan)

    def tick(self, t: int, moves: Mapping[str, Coord] | None = None) -> None:
        """Tick t: every robot goes to its planned cell, those in `moves` to the cell given there."""
        with self._state_changed:
            self._clock_t = max(self._clock_t, t)
        self._put(self.keys.clock, ClockTick(t, self.instance, tuple((moves or {}).items())))

    def publish_occupied(self, t: int, cells: Iterable[Coord]) -> None:
        self._put(self.keys.occupied, OccupiedCells(t, tuple(cells), self.instance))

    def publish_event(self, event: TaskEvent) -> None:
        self._put(self.keys.tasks_events, event)

    def publish_status(self, status: MissionStatus) -> None:
        self._put(self.keys.status, status)

    def publish_mission_event(self, event: Message) -> None:
        """A `MissionEvent` for displays' events panels (robot failed or back, deadlock, ...)."""
        self._put(self.keys.mission_events, event)

    def serve_mission_info(self, info: MissionInfo) -> None:
        """Put the mission's map and parameters once, and answer every later get on the same key
        (a display that connects mid-mission asks)."""
        payload = info.encode()

        def answer(query: zenoh.Query) -> None:
            with query:
                if not self._closed:
                    query.reply(self.keys.mission_info, payload, encoding=zenoh.Encoding(MSGPACK))

        self._subscribers.append(self.session.declare_queryable(self.keys.mission_info, answer))
        self._put(self.keys.mission_info, info)

    def shutdown(self, reason: str = "mission over") -> None:
        self._put(self.keys.control, Shutdown(reason, self.instance))

    # -- collecting -----------------------------------------------------------------------
    def _decoded(self, sample: zenoh.Sample, kind: type[Message]) -> Message | None:
        if self._closed or sample.kind != zenoh.SampleKind.PUT:
            return None
        attachment = sample.attachment
        if misdelivered(str(sample.key_expr), attachment.to_bytes() if attachment is not None else None):
            self.misdelivered.dropped(str(sample.key_expr))
            return None
        try:
            message = kind.decode(sample.payload.to_bytes())
        except ProtocolError as error:
            log.warning("dropped a message on %s: %s", sample.key_expr, error.reason)
            return None
        if self.keys.robot_of(sample.key_expr) != message.robot_id:
            log.warning("dropped %s from %s on %s", kind.TYPE, message.robot_id, sample.key_expr)
            return None
        if not self._our_run(message):
            log.warning("dropped %s from %s of mission run %s", kind.TYPE, message.robot_id, message.instance)
            return None
        return message

    def _our_run(self, message: RobotHello | RobotState) -> bool:
        """A state report must name this run; a hello may name none (an agent not yet bound to a run)."""
        if self.instance is None or message.instance == self.instance:
            return True
        return isinstance(message, RobotHello) and message.instance is None

    def _state(self, sample: zenoh.Sample) -> None:
        state = self._decoded(sample, RobotState)
        if state is None:
            return
        with self._state_changed:
            if self.check is not None and self.check.problem(state, self._clock_t) is not None:
                return
            self._states[state.robot_id] = state
            self._state_changed.notify_all()
        if self.on_state is not None:
            self.on_state(state)

    def _hello(self, sample: zenoh.Sample) -> None:
        hello = self._decoded(sample, RobotHello)
        if hello is not None and self.on_hello is not None:
            self.on_hello(hello)

    @property
    def states(self) -> dict[str, RobotState]:
        """The latest state report of each robot."""
        with self._state_changed:
            return dict(self._states)

    def wait_states(self, t: int, robot_ids: Iterable[str], timeout: float) -> dict[str, RobotState]:
        """Wait until every robot in ``robot_ids`` reported timestep ``t`` (or later), or the timeout;
        returns the reports of those that did."""
        wanted = set(robot_ids)
        deadline = time.monotonic() + timeout
        with self._state_changed:
            while True:
                done = {r: s for r, s in self._states.items() if r in wanted and s.t >= t}
                left = deadline - time.monotonic()
                if done.keys() >= wanted or left <= 0:
                    return done
                self._state_changed.wait(left)

    def fetch_hellos(self, timeout: float = 1.0) -> dict[str, RobotHello]:
        """Ask every agent for its hello now (e.g. after a rejoin)."""
        hellos = {}
        for reply in self.session.get(self.keys.all_hellos, target=zenoh.QueryTarget.ALL,
                                      consolidation=zenoh.ConsolidationMode.NONE, timeout=timeout):
            if reply.ok is None:
                continue
            try:
                hello = RobotHello.decode(reply.ok.payload.to_bytes())
            except ProtocolError as error:
                log.warning("dropped a hello on %s: %s", reply.ok.key_expr, error.reason)
                continue
            if self.keys.robot_of(reply.ok.key_expr) == hello.robot_id and self._our_run(hello):
                hellos[hello.robot_id] = hello
        return hellos

    def close(self) -> None:
        self._closed = True
        undeclare_all([*self._subscribers, *self._publishers.values()])
        self._publishers.clear()
