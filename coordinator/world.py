"""`ZenohWorld`: the mission loop's `World` when the robots are processes on the bus.

It is the only place where the shared mission loop meets Zenoh: plans go out
as each robot's `Plan`, the clock ticks, robots report where they are, the
liveliness tokens say who failed or came back, and outside task generators
feed `tasks/submit`. The built-in task generator is the mission's own
schedule, released here at exactly the timesteps the simulator uses, so a
launched mission and a simulated one decide the same things.

Robot failure, as the world sees it:

* a robot that does not report a timestep stands where it last reported (it
  never counts as having moved to its planned cell);
* a robot fails when its liveliness token goes (SIGKILL: milliseconds; a hung
  process: one lease), or when it stays silent for a whole step timeout with
  its token up; the per-step wait for reports only waits for robots whose
  token is up, so a hung robot stalls the mission for at most one lease;
* a failed robot rejoins once its token is up again *and* it reported a
  timestep after its failure: then it is connected and listening again, and
  the cell it reports is where it really stands.

When every robot has failed, the world says so at once (the mission status
names no robot alive), refuses every new submission with the reason
``no robot alive``, slows the clock down to at most `NO_ROBOT_TICKS_PER_S`
(it still ticks, so that a robot coming back can report and rejoin), and ends
the mission once ``mission.no_robot_grace_s`` passed without one coming back.

A cost request carries at most `MAX_TASKS` tasks, so the world admits a
submission only while the open tasks, the accepted ones not yet taken in and
the scheduled ones still to come stay below that; beyond, submissions are
refused ("the mission is full") rather than letting the next gather fail.

Every submission the `SubmissionService` rejects becomes a rejected task of
the mission (under an id of its own, ``<id>.rejected<n>`` or
``rejected.<n>``, which no submission can take), so the result lists it.
"""

from __future__ import annotations

import itertools
import logging
import queue
import threading
import time
from collections import deque

from tsotan_dist.coords import Coord
from tsotan_dist.mission import MissionSetup, TaskRelease
from tsotan_dist.policy import TsotanPolicy
from tsotan_dist.protocol import MAX_TASKS, MissionStatus, Plan, TaskEvent, TaskReply
from tsotan_dist.runner import progress_snapshot
from tsotan_dist.transport import CoordinatorBus, Presence, SubmissionService

log = logging.getLogger("coordinator")

PRESENCE_POLL_S = 0.01   # how often the wait for reports looks at who is still alive
NO_ROBOT_TICKS_PER_S = 20   # the clock of a mission without a live robot (not racing to max_timesteps)
NO_ROBOT = "no robot alive"

# Policy event types that are task events on the bus, with their names there.
TASK_EVENTS = {"task_accepted": "accepted", "assigned": "assigned", "task_completed": "completed",
               "task_rejected": "rejected", "errand_reached": "errand", "task_reopened": "reopened"}


class ZenohWorld:
    def __init__(self, setup: MissionSetup, bus: CoordinatorBus, presence: Presence,
                 submissions: SubmissionService, *, tick_s: float = 0.0, step_timeout_s: float = 5.0) -> None:
        self.setup = setup
        self.bus = bus
        self.presence = presence
        self.submissions = submissions
        self.tick_s = tick_s
        self.step_timeout_s = step_timeout_s
        self._schedule = deque(setup.releases)
        self._scheduled_ids = {release.id for release in setup.releases}
        self._last_release = max((r.release for r in setup.releases), default=0)
        self._known_alive = {robot.id for robot in setup.robots}
        self._published: dict[str, tuple[int, tuple[Coord, ...]]] = {}
        self._plan_round = 0
        self._events_sent = 0
        self._occupied: tuple[Coord, ...] = ()
        self._stop_reason: str | None = None
        self._stop_lock = threading.Lock()
        self._next_tick_at: float | None = None
        self._lateness_s = 0.0                      # the most a tick went out behind its schedule
        self._down_since: dict[str, int] = {}       # failed robot -> the timestep it was declared failed
        self._silent: set[str] = set()              # token up but no report within a step timeout
        self._refused: queue.Queue[TaskReply] = queue.Queue()
        self._refused_ids: set[str] = set()
        self._refused_numbers = itertools.count()
        submissions.on_reject = self._refused.put
        self._open_tasks = 0                        # as of the last step, plus those taken in since
        self._admit_lock = threading.Lock()
        submissions.admission = self._admission
        self.grace_s = setup.mission.no_robot_grace_s
        self._nobody_since: float | None = None    # wall time at which the last robot was counted failed

    # -- World ------------------------------------------------------------------------------
    def releases(self, t: int) -> list[TaskRelease]:
        due = []
        with self._admit_lock:
            while self._schedule and self._schedule[0].release <= t:
                due.append(self._schedule.popleft())
                self._open_tasks += 1
            while not self.submissions.accepted.empty():
                task = self.submissions.accepted.get_nowait()
                due.append(TaskRelease(task.task_id, task.cell, t, task.errands))
                self._open_tasks += 1
        return due

    def failures(self, t: int) -> list[str]:
        alive = self.presence.alive
        lost = sorted((self._known_alive - alive) | (self._known_alive & self._silent))
        for robot_id in lost:
            self._known_alive.discard(robot_id)
            self._down_since[robot_id] = t
            log.warning("robot %s %s at t=%d", robot_id,
                        "stopped reporting" if robot_id in alive else "lost its liveliness", t)
        self._silent -= set(lost)
        if lost and not self._known_alive:
            self._nobody_since = time.monotonic()
            log.warning("t=%d: %s; the mission ends in %g s unless one rejoins", t, NO_ROBOT, self.grace_s)
        return lost

    def rejoins(self, t: int) -> dict[str, Coord]:
        candidates = sorted((self.presence.alive & {r.id for r in self.setup.robots}) - self._known_alive)
        states = self.bus.states
        cells = {}
        for robot_id in candidates:
            state = states.get(robot_id)
            if state is None or state.t <= self._down_since.get(robot_id, -1):
                continue   # its token is back, but it has not answered a tick since it failed
            self._known_alive.add(robot_id)
            del self._down_since[robot_id]
            cells[robot_id] = state.cell
            log.warning("robot %s is back at %s (t=%d)", robot_id, list(state.cell), t)
        if cells:
            self._nobody_since = None
        return cells

    def step(self, t: int, planned: dict[str, Coord], policy: TsotanPolicy) -> dict[str, Coord]:
        self.sync(policy, t - 1)
        self._record_refused(policy, t)
        with self._admit_lock:
            self._open_tasks = len(policy.open_tasks)
        if self._nobody_since is not None and not self._nobody_waits():
            return {}
        if self.tick_s > 0:
            now = time.monotonic()
            due = now if self._next_tick_at is None else self._next_tick_at + self.tick_s
            # A tick that goes out late does not make the next ones hurry to catch up.
            self._next_tick_at = max(due, now)
            time.sleep(max(0.0, self._next_tick_at - now))
            self._lateness_s = max(self._lateness_s, time.monotonic() - due)
        self.bus.tick(t)
        reported = self._wait_reports(t, set(planned))
        alive = self.presence.alive
        cells = {}
        for robot_id, target in planned.items():
            state = reported.get(robot_id)
            if state is None:
                # No report: it did not move (a dead or hung robot stops where it last was).
                cells[robot_id] = policy.robots[robot_id].cell
                if robot_id in alive:
                    self._silent.add(robot_id)
                continue
            if state.cell != target:
                log.warning("robot %s reports %s at t=%d, planned %s", robot_id, list(state.cell), t, list(target))
            cells[robot_id] = state.cell
        return cells

    def _nobody_waits(self) -> bool:
        """With every robot failed: one slow tick more, or False once the grace period is over (then
        the mission stops)."""
        if time.monotonic() - self._nobody_since >= self.grace_s:
            self.request_stop(f"{NO_ROBOT} for {self.grace_s:g} s: every robot failed")
            return False
        time.sleep(max(0.0, 1.0 / NO_ROBOT_TICKS_PER_S - self.tick_s))
        return True

    def more_tasks_expected(self, t: int) -> bool:
        # Only asked when no task is open: the mission ends unless tasks are still due.
        if self._schedule or t < self._last_release or not self.submissions.accepted.empty():
            return True
        self.submissions.refuse_new("the mission is over")
        # A submission accepted just before the refusal must still be served.
        return not self.submissions.accepted.empty()

    def interrupted(self) -> str | None:
        with self._stop_lock:
            return self._stop_reason

    def tick_lateness_s(self) -> float:
        return self._lateness_s

    # -- the coordinator's side ---------------------------------------------------------------
    @property
    def plan_round(self) -> int:
        """The round of the last plan published (a coordinator journal records it)."""
        return self._plan_round

    def resume(self, policy: TsotanPolicy, plan_round: int) -> None:
        """Continue a mission restored from a journal (coordinator/journal.py): the schedule goes on
        after the tasks already released, the events so far are already on the bus, and agents
        ignore plans older than the ones they hold, so rounds go on above `plan_round`."""
        self._schedule = deque(r for r in self._schedule if r.id not in policy.tasks)
        self._events_sent = len(policy.events)
        self._plan_round = plan_round
        self._refused_numbers = itertools.count(len(policy.tasks))   # past every refused-task id in use
        # Robots failed before the crash rejoin like any failed robot: token up and a report since.
        for robot in policy.robots.values():
            if not robot.alive:
                self._known_alive.discard(robot.id)
                self._down_since[robot.id] = robot.failed_at

    def request_stop(self, reason: str) -> None:
        with self._stop_lock:
            self._stop_reason = self._stop_reason or reason

    def sync(self, policy: TsotanPolicy, t: int) -> None:
        """Publish what changed since the last call: plans, occupied cells, task events.

        Refused submissions are recorded first, so that the last call (at the
        mission's end) also puts the latest ones in the result."""
        self._record_refused(policy, t)
        if policy.occupied != self._occupied:
            self._occupied = policy.occupied
            self.bus.publish_occupied(t, self._occupied)
        for robot in policy.live_robots():
            plan = (robot.plan_t, tuple(robot.plan))
            if robot.plan and self._published.get(robot.id) != plan:
                self._plan_round += 1
                self.bus.publish_plan(Plan(robot.id, self._plan_round, robot.plan_t, tuple(robot.plan)))
                self._published[robot.id] = plan
        events = policy.events
        for event in events[self._events_sent:]:
            name = TASK_EVENTS.get(event.kind)
            # The submission service already announced the tasks it accepted and the ones it refused;
            # a task handed back to the pool (its robot failed) is announced when it is assigned again.
            if name is None or (name == "accepted" and event.detail["task"] not in self._scheduled_ids) or \
                    (name == "rejected" and event.detail["task"] in self._refused_ids) or \
                    (name == "assigned" and event.detail.get("robot") is None):
                continue
            task = policy.tasks[event.detail["task"]]
            self.bus.publish_event(TaskEvent(name, task.id, task.cell, event.t, robot=event.detail.get("robot"),
                                             reason=event.detail.get("reason"),
                                             errands=task.errands if task.chained and name == "accepted" else (),
                                             errand=event.detail.get("errand")))
        self._events_sent = len(events)

    def publish_status(self, policy: TsotanPolicy, t: int) -> dict:
        snapshot = progress_snapshot(policy, t)
        alive = len(policy.live_robots())
        notice = None
        if alive == 0:
            notice = f"{NO_ROBOT}: the mission ends in {self.grace_s:g} s unless one rejoins"
        self.bus.publish_status(MissionStatus(t, snapshot["done"], snapshot["pending"], snapshot["rejected"],
                                              snapshot["J"], snapshot["omega"], alive, notice))
        return snapshot

    def _admission(self) -> str | None:
        """Called by the submission service (under its lock) before it accepts a task."""
        if self._nobody_since is not None:
            return NO_ROBOT
        with self._admit_lock:
            load = self._open_tasks + self.submissions.accepted.qsize() + len(self._schedule)
        if load >= MAX_TASKS:
            return f"the mission is full: {load} tasks open or due, at most {MAX_TASKS} at once"
        return None

    def _record_refused(self, policy: TsotanPolicy, t: int) -> None:
        while True:
            try:
                reply = self._refused.get_nowait()
            except queue.Empty:
                return
            number = next(self._refused_numbers)
            task_id = f"{reply.task_id}.rejected{number}" if reply.task_id else f"rejected.{number}"
            errands = {"errands": reply.errands} if reply.errands else {}
            policy.record_rejected(task_id, reply.cell, max(t, 0), reply.reason or "rejected", **errands)
            self._refused_ids.add(task_id)

    def _wait_reports(self, t: int, robot_ids: set[str]):
        """Every live robot's report for timestep t; a robot whose token went away is not waited for."""
        deadline = time.monotonic() + self.step_timeout_s
        while True:
            waiting = robot_ids & self.presence.alive
            # Short waits: a token that goes away must end the wait at once, and only reports wake it.
            left = max(0.0, deadline - time.monotonic())
            reported = self.bus.wait_states(t, waiting, timeout=min(PRESENCE_POLL_S, left))
            if reported.keys() >= waiting:
                return reported
            if time.monotonic() >= deadline:
                log.warning("t=%d: no report from %s within %.1f s", t, sorted(waiting - reported.keys()),
                            self.step_timeout_s)
                return reported
