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
  the cell it reports is where it really stands -- if that cell is within one
  timestep's moves (its speed) of the cell it failed at: a failed robot gets
  no plan and no tick moves it (its executed path stands there until the
  rejoin), so a rejoin elsewhere is a report that cannot be true and the robot
  stays out, with the reason logged and in the result's ``alerts``;
* a robot two streams report for (two reports of one timestep with different
  cells, coordinator/reports.py: its credential is in other hands too) is
  taken out for the rest of the mission: it fails at its last believed cell
  (an obstacle for the others, its tasks back in the pool), its agent is told
  to hold that cell, the wait for reports no longer waits for it, and an alert
  goes to the status notice, the log and the result (``alerts``, and an
  ``alert`` event).

When every robot has failed, the world says so at once (the mission status
names no robot alive), refuses every new submission with the reason
``no robot alive``, slows the clock down to at most `NO_ROBOT_TICKS_PER_S`
(it still ticks, so that a robot coming back can report and rejoin), and ends
the mission once ``mission.no_robot_grace_s`` passed without one coming back.

A cost request carries at most `MAX_TASKS` tasks, so the world admits a
submission only while the open tasks, the accepted ones not yet taken in and
the scheduled ones still to come stay below that; beyond, submissions are
refused ("the mission is full") rather than letting the next gather fail.

Cancellations asked on ``tasks/cancel`` (`CancelService`) are taken in at the
next timestep, after that timestep's releases; one for a submission accepted
but not taken in yet waits one step more. Each is answered after the policy
decided it (`cancel_outcome`), at the next `sync`.

Every submission the `SubmissionService` rejects becomes a rejected task of
the mission (under an id of its own, ``<id>.rejected<n>`` or
``rejected.<n>``, which no submission can take), so the result lists it.

Every submission the `SubmissionService` rejects is counted, and the last
`RejectedLog.keep` of them are kept (coordinator/rejected.py) as rejected
tasks of the result (under an id of their own, ``<id>.rejected<n>`` or
``rejected.<n>``, which no submission can take) and in the journal; a flood of
refused submissions costs bounded memory, journal and result.

A tick is *late* when it goes out more than `LATE_TICK_TOLERANCE` of
``tick_s`` (at least `LATE_TICK_MIN_S`) behind its schedule, whatever the
cause (a slow decision, a flood of queries, a starved machine): `late_ticks`
counts them.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque

from tsotan_dist.coords import Coord
from tsotan_dist.mission import MissionSetup, TaskRelease
from tsotan_dist.policy import TsotanPolicy
from tsotan_dist.protocol import MAX_TASKS, MissionEvent, MissionStatus, Plan, TaskCancelReply, TaskEvent, TaskReply
from tsotan_dist.runner import progress_snapshot
from tsotan_dist.transport import CancelService, CoordinatorBus, Presence, SnapshotService, SubmissionService

from .rejected import RejectedLog
from .reports import moves_needed
from .snapshot import mission_snapshot

log = logging.getLogger("coordinator")

PRESENCE_POLL_S = 0.01   # how often the wait for reports looks at who is still alive
NO_ROBOT_TICKS_PER_S = 20   # the clock of a mission without a live robot (not racing to max_timesteps)
NO_ROBOT = "no robot alive"
LATE_TICK_TOLERANCE = 0.1   # of tick_s: a tick later than this behind its schedule is a late tick
LATE_TICK_MIN_S = 0.005

# Policy event types that are task events on the bus, with their names there.
TASK_EVENTS = {"task_accepted": "accepted", "assigned": "assigned", "task_completed": "completed",
               "task_rejected": "rejected", "task_cancelled": "cancelled",
               "errand_reached": "errand", "task_reopened": "reopened"}


LATE_TICK_EVENTS_S = 1.0   # at most one late-tick event a second on the bus (each is counted all the same)


def mission_event(event) -> MissionEvent | None:
    """The displays' event for a policy event, or None for those they do not list."""
    kind, detail = event.kind, event.detail
    if kind in ("robot_failed", "robot_rejoined"):
        return MissionEvent(event.t, kind, detail["robot"], detail.get("reason"))
    if kind == "deadlock":
        return MissionEvent(event.t, kind, detail["robot"], f"hands back {len(detail.get('tasks', []))} tasks")
    if kind == "assignment" and detail.get("decision") == "complete":
        return MissionEvent(event.t, "complete_reassignment", None, detail.get("reason"))
    if kind == "invariant_violated":
        return MissionEvent(event.t, kind, None, detail.get("reason"))
    return None


def cancel_outcome(policy: TsotanPolicy, task_id: str, over: bool = False) -> TaskCancelReply:
    """What the mission says to a cancellation of `task_id` once the policy has taken it in (or, with
    `over`, once the mission ended)."""
    task = policy.tasks.get(task_id)
    if task is None:
        return TaskCancelReply("unknown", task_id, f"no task {task_id} in the mission")
    if task.status == "cancelled":
        return TaskCancelReply("cancelled", task_id, f"cancelled at t={task.cancelled_at}", task.cancelled_at)
    if task.status == "completed":
        return TaskCancelReply("done", task_id, f"completed at t={task.completed_at} by {task.completed_by}",
                               task.completed_at)
    if task.status == "rejected":
        return TaskCancelReply("unknown", task_id, f"task {task_id} was rejected: {task.reason}")
    reason = "the mission is over" if over else "not cancelled"
    return TaskCancelReply("unknown", task_id, reason)


class ZenohWorld:
    def __init__(self, setup: MissionSetup, bus: CoordinatorBus, presence: Presence,
                 submissions: SubmissionService, *, tick_s: float = 0.0, step_timeout_s: float = 5.0,
                 cancels: CancelService | None = None, snapshots: SnapshotService | None = None,
                 rejected: RejectedLog | None = None) -> None:
        self.setup = setup
        self.cancels = cancels
        self.snapshots = snapshots
        self.history: list[tuple[int, float, float]] = []   # (t, J, Ω) of every status published
        self._policy: TsotanPolicy | None = None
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
        self._late_said = -LATE_TICK_EVENTS_S       # when a late tick was last announced
        self._down_since: dict[str, int] = {}       # failed robot -> the timestep it was declared failed
        self._silent: set[str] = set()              # token up but no report within a step timeout
        self.rejected = rejected if rejected is not None else RejectedLog()
        self.save_rejected = None                   # journal hook: save_rejected(count, [(n, entry), ...])
        self._late_ticks = 0
        self._synced_t = -1                         # the timestep of the last `sync` (what refusals follow)
        submissions.on_reject = self._on_refused
        self._open_tasks = 0                        # as of the last step, plus those taken in since
        self._admit_lock = threading.Lock()
        submissions.admission = self._admission
        self.grace_s = setup.mission.no_robot_grace_s
        self._nobody_since: float | None = None    # wall time at which the last robot was counted failed
        self._specs = {robot.id: robot for robot in setup.robots}
        self._cells: dict[str, Coord] = {robot.id: robot.start for robot in setup.robots}   # as last stepped
        self._failed_at_cell: dict[str, Coord] = {}  # failed robot -> the cell its executed path stands at
        self._out: dict[str, str] = {}              # robots out for good (two streams report for them) -> why
        self._held: set[str] = set()                # robots out whose agent was told to hold its cell
        self._refused_rejoins: dict[str, str] = {}  # failed robots whose rejoin is not believed -> why
        self.alerts: list[dict] = []                # what the operator must know: {t, robot, alert, reason}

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

    def _conflicts(self) -> dict[str, tuple[int, str]]:
        """Robots two streams report for (the bus's report check sees them; a bus without one: none)."""
        check = getattr(self.bus, "check", None)
        return getattr(check, "conflicts", None) or {}

    def _alert(self, t: int, robot_id: str, alert: str, reason: str) -> None:
        self.alerts.append({"t": t, "robot": robot_id, "alert": alert, "reason": reason})
        log.error("t=%d: robot %s %s: %s", t, robot_id, alert, reason)

    def failures(self, t: int) -> list[str]:
        alive = self.presence.alive
        conflicts = self._conflicts()
        for robot_id in sorted(set(conflicts) - set(self._out)):
            self._out[robot_id] = conflicts[robot_id][1]
            self._alert(t, robot_id, "taken out", conflicts[robot_id][1])
        lost = sorted((self._known_alive - alive) | (self._known_alive & self._silent) |
                      (self._known_alive & set(self._out)))
        for robot_id in lost:
            self._known_alive.discard(robot_id)
            self._down_since[robot_id] = t
            self._failed_at_cell[robot_id] = self._cells[robot_id]
            log.warning("robot %s %s at t=%d", robot_id, "is taken out" if robot_id in self._out else
                        "stopped reporting" if robot_id in alive else "lost its liveliness", t)
        self._silent -= set(lost)
        if lost and not self._known_alive:
            self._nobody_since = time.monotonic()
            log.warning("t=%d: %s; the mission ends in %g s unless one rejoins", t, NO_ROBOT, self.grace_s)
        return lost

    def rejoins(self, t: int) -> dict[str, Coord]:
        candidates = sorted((self.presence.alive & {r.id for r in self.setup.robots}) - self._known_alive -
                            set(self._out))
        states = self.bus.states
        cells = {}
        for robot_id in candidates:
            state = states.get(robot_id)
            if state is None or state.t <= self._down_since.get(robot_id, -1):
                continue   # its token is back, but it has not answered a tick since it failed
            spec, failed_cell = self._specs[robot_id], self._failed_at_cell.get(robot_id, self._cells[robot_id])
            if moves_needed(failed_cell, state.cell, spec.connectivity) > spec.speed:
                reason = (f"reports {list(state.cell)} at t={state.t}, but it failed at {list(failed_cell)} and "
                          f"no tick moved it since: not believed, it stays out")
                if robot_id not in self._refused_rejoins:
                    self._refused_rejoins[robot_id] = reason
                    self._alert(t, robot_id, "rejoin refused", reason)
                continue
            self._refused_rejoins.pop(robot_id, None)
            self._known_alive.add(robot_id)
            del self._down_since[robot_id]
            cells[robot_id] = state.cell
            self._cells[robot_id] = state.cell
            log.warning("robot %s is back at %s (t=%d)", robot_id, list(state.cell), t)
        if cells:
            self._nobody_since = None
        return cells

    def cancellations(self, t: int) -> list[str]:
        if self.cancels is None:
            return []
        policy = self._policy
        # A task the submission service accepted is taken in with the next releases: wait for it.
        return self.cancels.take(lambda task_id: policy is not None and task_id not in policy.tasks
                                 and self.submissions.knows(task_id))

    def stalled(self, t: int) -> dict[str, int]:
        # What each robot's last report said its driver cannot do from the tick after it on.
        found = {}
        for robot_id, state in self.bus.states.items():
            left = state.stalled - (t - 1 - state.t)
            if left > 0 and robot_id in self._known_alive:
                found[robot_id] = left
        return found

    def step(self, t: int, planned: dict[str, Coord], policy: TsotanPolicy) -> dict[str, Coord]:
        self._policy = policy
        self.sync(policy, t - 1)
        # Robots whose cell for t is not the one the plan they were sent gives (behind it, or held back by
        # the dependencies: tsotan_dist/execution.py) are told it with the tick.
        moves = {robot_id: cell for robot_id, cell in planned.items()
                 if cell != self._sent_cell(robot_id, t, policy.robots[robot_id].cell)}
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
            late = time.monotonic() - due
            self._lateness_s = max(self._lateness_s, late)
            if late > max(LATE_TICK_MIN_S, LATE_TICK_TOLERANCE * self.tick_s):
                self._late_ticks += 1
            if late > self.tick_s / 2 and time.monotonic() - self._late_said >= LATE_TICK_EVENTS_S:
                self._late_said = time.monotonic()
                self.bus.publish_mission_event(MissionEvent(t, "late_tick", None, f"{1000 * late:.0f} ms late"))
        self.bus.tick(t, moves)
        out = set(self._conflicts())
        reported = self._wait_reports(t, set(planned) - out)
        alive = self.presence.alive
        cells = {}
        for robot_id, target in planned.items():
            state = reported.get(robot_id)
            if robot_id in out:
                # Two streams speak for it: neither is believed from now on; it is taken out where it was.
                cells[robot_id] = policy.robots[robot_id].cell
                continue
            if state is None:
                # No report: it did not move (a dead or hung robot stops where it last was).
                cells[robot_id] = policy.robots[robot_id].cell
                if robot_id in alive:
                    self._silent.add(robot_id)
                continue
            if state.cell != target:
                log.warning("robot %s reports %s at t=%d, planned %s", robot_id, list(state.cell), t, list(target))
            cells[robot_id] = state.cell
        self._cells.update(cells)
        return cells

    def _sent_cell(self, robot_id: str, t: int, standing: Coord) -> Coord:
        """Where the last plan sent to `robot_id` puts it at t (where it stands, without one)."""
        sent = self._published.get(robot_id)
        if sent is None or t < sent[0] or not sent[1]:
            return standing
        return sent[1][min(t - sent[0], len(sent[1]) - 1)]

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

    def late_ticks(self) -> int:
        return self._late_ticks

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
        # Robots failed before the crash rejoin like any failed robot: token up and a report since.
        for robot in policy.robots.values():
            self._cells[robot.id] = robot.cell
            if not robot.alive:
                self._known_alive.discard(robot.id)
                self._down_since[robot.id] = robot.failed_at
                self._failed_at_cell[robot.id] = robot.cell

    def request_stop(self, reason: str) -> None:
        with self._stop_lock:
            self._stop_reason = self._stop_reason or reason

    def sync(self, policy: TsotanPolicy, t: int) -> None:
        """Publish what changed since the last call: plans, occupied cells, task events.

        Refused submissions are recorded first, so that the last call (at the
        mission's end) also puts the latest ones in the result."""
        # From now on a refusal belongs to timestep t + 1: what this call answers (a snapshot of t) holds
        # every refusal of t and none after it.
        self._synced_t = max(self._synced_t, t)
        self._record_refused(policy, t)
        if policy.occupied != self._occupied:
            self._occupied = policy.occupied
            self.bus.publish_occupied(t, self._occupied)
        for robot_id in sorted(set(self._out) - self._held):
            robot = policy.robots[robot_id]
            if not robot.alive:
                # Its agent (whoever else holds its credential) is told to hold the cell it was taken out at.
                self._plan_round += 1
                self.bus.publish_plan(Plan(robot_id, self._plan_round, t + 1, (robot.cell,)))
                self._held.add(robot_id)
        for robot in policy.live_robots():
            plan = (robot.plan_t, tuple(robot.plan))
            if robot.plan and self._published.get(robot.id) != plan:
                self._plan_round += 1
                self.bus.publish_plan(Plan(robot.id, self._plan_round, robot.plan_t, tuple(robot.plan)))
                self._published[robot.id] = plan
        events = policy.events
        for event in events[self._events_sent:]:
            shown = mission_event(event)
            if shown is not None:
                self.bus.publish_mission_event(shown)
            name = TASK_EVENTS.get(event.kind)
            # The submission service already announced the tasks it accepted and the ones it refused;
            # a task handed back to the pool (its robot failed) is announced when it is assigned again.
            if name is None or (name == "accepted" and event.detail["task"] not in self._scheduled_ids) or \
                    (name == "assigned" and event.detail.get("robot") is None):
                continue
            task = policy.tasks[event.detail["task"]]
            self.bus.publish_event(TaskEvent(name, task.id, task.cell, event.t, robot=event.detail.get("robot"),
                                             reason=event.detail.get("reason"),
                                             errands=task.errands if task.chained and name == "accepted" else (),
                                             errand=event.detail.get("errand")))
        self._events_sent = len(events)
        if self.cancels is not None:
            self.cancels.answer(lambda task_id: cancel_outcome(policy, task_id))
        if self.snapshots is not None:
            self.snapshots.answer(lambda: self.snapshot(policy, t))

    def snapshot(self, policy: TsotanPolicy, t: int):
        """The mission after timestep t, for a display joining now (coordinator/snapshot.py)."""
        return mission_snapshot(policy, max(t, 0), self.history, self._notice(policy),
                                (self.rejected.count, self.rejected.entries))

    def _notice(self, policy: TsotanPolicy) -> str | None:
        if not policy.live_robots():
            return f"{NO_ROBOT}: the mission ends in {self.grace_s:g} s unless one rejoins"
        if self.alerts:
            latest = self.alerts[-1]
            return f"robot {latest['robot']} {latest['alert']} at t={latest['t']}: {latest['reason']}"[:256]
        return None

    def publish_status(self, policy: TsotanPolicy, t: int) -> dict:
        snapshot = progress_snapshot(policy, t)
        alive = len(policy.live_robots())
        status = MissionStatus(t, snapshot["done"], snapshot["pending"], snapshot["rejected"] + self.rejected.count,
                               snapshot["J"], snapshot["omega"], alive, self._notice(policy))
        self.bus.publish_status(status)
        point = (status.t, status.assignment_makespan, status.omega)
        if self.history and self.history[-1][0] == point[0]:
            self.history[-1] = point     # a display keeps one point per timestep too
        else:
            self.history.append(point)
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

    def _on_refused(self, reply: TaskReply) -> None:
        """A refused submission (on a Zenoh thread): counted; the last ones kept. It belongs to the next
        timestep after the last `sync`, as an accepted submission is taken in at the next one (so a
        display's snapshot of timestep t and the result agree on what was refused by t)."""
        # (The submissions' clock covers a resumed mission before its first sync.)
        t = max(self._synced_t, self.submissions.clock(), -1) + 1

        def entry(number: int) -> dict:
            task_id = f"{reply.task_id}.rejected{number}" if reply.task_id else f"rejected.{number}"
            entry = {"id": task_id, "cell": list(reply.cell) if reply.cell is not None else None,
                     "released_at": t, "status": "rejected", "reason": reply.reason or "rejected"}
            if reply.errands:
                entry["errands"] = [{"cell": list(cell), "reached_at": None} for cell in reply.errands]
            return entry

        self.rejected.add(entry)

    def _record_refused(self, policy: TsotanPolicy, t: int) -> None:
        """Journal the refused submissions kept since the last step (one batch per step, not one each)."""
        self.rejected.flush(self.save_rejected)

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
