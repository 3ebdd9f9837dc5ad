"""What the page shows of a live mission, kept up to date from the bus's messages (no Zenoh here).

A *frame* is the mission at one timestep, as plain JSON for the page: every
robot (cell, radius, state, its planned cells from now to the end of its
plan), every task (pending, assigned to a robot, done, rejected), the
occupied cells and the latest status. The chart's points (J and Ω over time)
travel apart from frames, as a history the page appends to.

A view that joins mid-mission applies the coordinator's `MissionSnapshot`
first (every robot with its state, every task with its state, the occupied
cells, the J/Ω history, as the coordinator held them after one timestep),
then the stream; an item the stream already brought newer than the snapshot
(a task event, a robot report, a plan of a later timestep) is kept.

Robot states, as the page draws them, are read off the bus alone:

* ``failed``: its liveliness token went away (or the snapshot says so); it
  counts as back, as the coordinator decides, once its token is up again *and*
  it reported a timestep after its failure;
* ``deadlocked``: alive, but its cell is among the occupied cells (the
  coordinator parks a deadlocked robot as an obstacle and broadcasts it);
* ``parked``: alive with no open task assigned to it (it stands still);
* ``moving``: alive with a task to do.
"""

from __future__ import annotations

import math
import re
from collections import deque
from dataclasses import dataclass, field

from tsotan_dist.coords import Coord
from tsotan_dist.protocol import (ClockTick, Message, MissionEvent, MissionInfo, MissionSnapshot, MissionStatus,
                                  OccupiedCells, Plan, RobotHello, RobotState, Shutdown, TaskEvent)

ROBOT_STATES = ("moving", "parked", "deadlocked", "failed")
TASK_STATES = ("pending", "assigned", "done", "rejected", "cancelled")
EVENT_STATES = {"accepted": "pending", "assigned": "assigned", "errand": "assigned", "completed": "done",
                "reopened": "pending", "rejected": "rejected", "cancelled": "cancelled"}
FINAL_STATES = ("done", "cancelled")   # events of one task may overtake each other; these never change
DEFAULT_RADIUS = 0.3
EVENTS_KEPT = 1000   # the events panel and the API's event stream keep the last ones


def natural_key(text: str) -> list:
    """``r2`` before ``r10``: robots are listed (and coloured) in this order."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", text)]


def finite_or_none(value: float | None) -> float | None:
    """JSON has no infinity: an unbounded J is drawn as a gap."""
    return None if value is None or not math.isfinite(value) else round(float(value), 3)


def info_json(info: MissionInfo, mode: str) -> dict:
    return {"mode": mode, "mission": info.mission, "width": len(info.rows[0]), "height": len(info.rows),
            "rows": list(info.rows), "gamma": info.gamma, "method": info.method,
            "planning_window": info.planning_window, "execution_horizon": info.execution_horizon,
            "tick_s": info.tick_s}


def robot_json(robot_id: str, cell: Coord | None, radius: float, state: str, plan: list[Coord]) -> dict:
    return {"id": robot_id, "cell": list(cell) if cell is not None else None, "radius": radius, "state": state,
            "plan": [list(c) for c in plan]}


def task_json(task_id: str, cell: Coord | None, state: str, robot: str | None, errands: tuple[Coord, ...] = (),
              reached: int = 0, **more) -> dict:
    """A task as the page draws it and the API lists it; a task of several errands also has its
    ``errands`` and how many of them are ``reached``."""
    out = {"id": task_id, "cell": list(cell) if cell is not None else None, "state": state, "robot": robot, **more}
    if len(errands) > 1:
        out.update(errands=[list(c) for c in errands], reached=reached)
    return out


def history_point(t: int, assignment_makespan: float | None, omega: float | None) -> dict:
    return {"t": t, "J": finite_or_none(assignment_makespan), "omega": finite_or_none(omega)}


@dataclass
class _Robot:
    radius: float = DEFAULT_RADIUS
    cell: Coord | None = None
    alive: bool = True
    plan: Plan | None = None
    reported_t: int = -1              # the timestep of its last report
    failed_at: int | None = None      # while failed: since when
    token: bool = True                # its liveliness token is up
    speed: int = 1                    # cells per timestep (its hello)
    connectivity: int = 4             # 4 or 8 neighbours (its hello)
    rejoined_at: int | None = None    # when it last came back after a failure


@dataclass
class _Task:
    cell: Coord | None
    state: str = "pending"
    robot: str | None = None
    event_t: int = -1                 # the timestep of the last event applied
    released_at: int | None = None
    ended_at: int | None = None       # done or cancelled at
    reason: str | None = None
    errands: tuple[Coord, ...] = ()
    reached: int = 0


@dataclass
class MissionView:
    """The live mission as the page shows it; `apply` each message from the bus as it arrives."""

    mission: str
    info: MissionInfo | None = None
    t: int = 0
    over: str | None = None
    status: MissionStatus | None = None
    occupied: frozenset[Coord] = frozenset()
    robots: dict[str, _Robot] = field(default_factory=dict)
    tasks: dict[str, _Task] = field(default_factory=dict)
    history: list[dict] = field(default_factory=list)
    version: int = 0   # goes up with every change: a server sends a frame only when it moved
    joined_at: int | None = None   # the timestep of the snapshot applied, if any
    events: deque = field(default_factory=lambda: deque(maxlen=EVENTS_KEPT))   # what the events panel lists
    event_seq: int = 0
    task_versions: dict[str, int] = field(default_factory=dict)   # task id -> the version that last changed it
    _order: list[str] | None = field(default=None, init=False, repr=False)   # robot ids, natural order (kept)

    def _log(self, kind: str, **detail) -> None:
        self.event_seq += 1
        self.events.append({"seq": self.event_seq, "t": detail.pop("t", self.t), "type": kind, **detail})

    def apply(self, message: Message) -> None:
        handler = self._HANDLERS.get(type(message))
        if handler is not None:
            handler(self, message)
            self.version += 1

    def set_alive(self, robot_id: str, alive: bool) -> None:
        """Its liveliness token appeared (True) or went away (False).

        After the shutdown every agent exits: a token that goes then is not a failure."""
        if self.over is not None and not alive:
            return
        robot = self._robot(robot_id)
        robot.token = alive
        if not alive and robot.alive:
            robot.alive, robot.failed_at = False, self.t
            self._log("robot_failed", robot=robot_id)
        elif alive and not robot.alive and (robot.failed_at is None or robot.reported_t > robot.failed_at):
            robot.alive, robot.failed_at, robot.rejoined_at = True, None, self.t
            self._log("robot_rejoined", robot=robot_id)
        self.version += 1

    # -- per message type -----------------------------------------------------------------
    def _robot(self, robot_id: str) -> _Robot:
        robot = self.robots.get(robot_id)
        if robot is None:
            robot = self.robots[robot_id] = _Robot()
            self._order = None
        return robot

    def _sorted_robots(self) -> list[tuple[str, _Robot]]:
        """The robots in natural order (the sort is kept: frames are made many times a second)."""
        if self._order is None:
            self._order = sorted(self.robots, key=natural_key)
        return [(robot_id, self.robots[robot_id]) for robot_id in self._order]

    def _info(self, info: MissionInfo) -> None:
        self.info = info

    def _hello(self, hello: RobotHello) -> None:
        robot = self._robot(hello.robot_id)
        robot.radius = hello.radius
        robot.cell = hello.cell
        robot.speed, robot.connectivity = hello.speed, hello.connectivity

    def _state(self, state: RobotState) -> None:
        robot = self._robot(state.robot_id)
        if state.t < robot.reported_t:
            return
        robot.cell, robot.reported_t = state.cell, state.t
        if not robot.alive and robot.token and robot.failed_at is not None and state.t > robot.failed_at:
            robot.alive, robot.failed_at, robot.rejoined_at = True, None, state.t   # back: token up, reported since
            self._log("robot_rejoined", robot=state.robot_id, t=state.t)

    def _plan(self, plan: Plan) -> None:
        robot = self._robot(plan.robot_id)
        if robot.plan is None or plan.round >= robot.plan.round:
            robot.plan = plan

    def _clock(self, tick: ClockTick) -> None:
        self.t = max(self.t, tick.t)

    def _occupied(self, occupied: OccupiedCells) -> None:
        self.occupied = frozenset(occupied.cells)

    def _event(self, event: TaskEvent) -> None:
        task = self.tasks.get(event.task_id)
        if task is None:
            task = self.tasks[event.task_id] = _Task(event.cell, released_at=event.t)
        if task.state in FINAL_STATES:
            return
        self.task_versions[event.task_id] = self.version + 1   # the version this message makes
        task.errands = event.errands or task.errands
        task.state = EVENT_STATES[event.event]
        task.robot = event.robot if event.event in ("assigned", "errand", "completed") else None
        task.event_t = max(task.event_t, event.t)
        # Progress along the errands: an errand event says how many are reached; a handed-back task restarts.
        task.reached = {"errand": event.errand or 0, "reopened": 0, "completed": len(task.errands)}.get(
            event.event, task.reached)
        if task.state in FINAL_STATES:
            task.ended_at = event.t
        if event.event == "rejected":
            task.reason = event.reason
        if event.event not in ("assigned", "errand"):
            self._log(f"task_{event.event}", task=event.task_id, cell=list(event.cell), robot=event.robot,
                      reason=event.reason, t=event.t)

    def _status(self, status: MissionStatus) -> None:
        if status.notice and (self.status is None or self.status.notice != status.notice):
            self._log("notice", text=status.notice, t=status.t)
        self.status = status
        self.t = max(self.t, status.t)
        point = history_point(status.t, status.assignment_makespan, status.omega)
        if self.history and self.history[-1]["t"] == status.t:
            self.history[-1] = point
        else:
            self.history.append(point)

    def _shutdown(self, shutdown: Shutdown) -> None:
        self.over = shutdown.reason
        self._log("mission_over", reason=shutdown.reason)

    def _mission_event(self, event: MissionEvent) -> None:
        """The coordinator's word on a robot (failed, back) is final; every kind goes to the panel."""
        if event.kind in ("robot_failed", "robot_rejoined"):
            robot = self._robot(event.robot)
            failing = event.kind == "robot_failed"
            if robot.alive == failing:      # a change the view had not seen
                robot.alive, robot.failed_at = (False, event.t) if failing else (True, None)
                if not failing:
                    robot.rejoined_at = event.t
            elif any(e["type"] == event.kind and e.get("robot") == event.robot for e in list(self.events)[-20:]):
                return   # the view saw it already (its token went, or came back with a report)
        self._log(event.kind, robot=event.robot, text=event.text, t=event.t)

    def _snapshot(self, snapshot: MissionSnapshot) -> None:
        """The coordinator's whole mission after timestep T = snapshot.t; what the stream brought
        newer than T stays."""
        at = snapshot.t
        self.t = max(self.t, at)
        for entry in snapshot.robots:
            robot = self._robot(entry.robot_id)
            if robot.reported_t <= at:
                robot.cell, robot.reported_t = entry.cell, at
            robot.alive = entry.state != "failed"
            robot.failed_at = entry.failed_at if not robot.alive else None
            if entry.plan and (robot.plan is None or robot.plan.start_t < entry.plan_t):
                robot.plan = Plan(entry.robot_id, 0, entry.plan_t, entry.plan)
            if not robot.alive:
                robot.plan = None
        for entry in snapshot.tasks:
            task = self.tasks.get(entry.task_id)
            if task is not None and (task.event_t > at or task.state in FINAL_STATES):
                continue
            self.tasks[entry.task_id] = _Task(entry.cell, entry.state, entry.robot, at, entry.released_at,
                                              entry.ended_at, entry.reason)
            self.task_versions[entry.task_id] = self.version + 1
        self.occupied = frozenset(snapshot.occupied)
        if self.status is None or self.status.t <= at:
            self.status = snapshot.status
        known = {point["t"] for point in self.history}
        earlier = [history_point(t, j, omega) for t, j, omega in snapshot.history if t not in known]
        self.history = sorted(earlier + self.history, key=lambda point: point["t"])
        self.joined_at = at
        self._log("joined", t=at, robots=len(snapshot.robots), tasks=len(snapshot.tasks))

    _HANDLERS = {MissionInfo: _info, RobotHello: _hello, RobotState: _state, Plan: _plan, ClockTick: _clock,
                 OccupiedCells: _occupied, TaskEvent: _event, MissionStatus: _status, Shutdown: _shutdown,
                 MissionSnapshot: _snapshot, MissionEvent: _mission_event}

    # -- the page's view --------------------------------------------------------------------
    def robot_state(self, robot_id: str, busy: set[str]) -> str:
        robot = self.robots[robot_id]
        if not robot.alive:
            return "failed"
        if robot.cell in self.occupied:
            return "deadlocked"
        return "moving" if robot_id in busy else "parked"

    def planned_cells(self, robot: _Robot) -> list[Coord]:
        """The robot's plan from the current timestep to its end (empty once it ran out)."""
        plan = robot.plan
        if plan is None or robot.alive is False:
            return []
        return list(plan.cells[max(0, self.t - plan.start_t):])

    def task_rows(self, since: int | None = None) -> list[dict]:
        """Every task, as the task table and ``GET /api/tasks`` list it; with `since`, only those changed
        after that version."""
        return [task_json(task_id, task.cell, task.state, task.robot, task.errands, task.reached,
                          released_at=task.released_at, ended_at=task.ended_at, reason=task.reason)
                for task_id, task in self.tasks.items()
                if since is None or self.task_versions.get(task_id, self.version) > since]

    def estimated_finish(self, task: _Task) -> tuple[int | None, str | None]:
        """When an assigned task's robot will be done with it, read off its route, and how that was read.

        ``plan``: its plan in force passes the task's remaining errands, in order; the timestep it stands
        on the last one. ``at_least``: the plan ends first; from the plan's last cell the remaining errands
        take at least their grid distance (4-neighbour: Manhattan, 8-neighbour: Chebyshev) at the robot's
        speed, ignoring obstacles, waits and any task the robot does before it (the view does not see the
        route's order beyond the plan). ``(None, None)``: not assigned, or no plan known."""
        robot = self.robots.get(task.robot) if task.state == "assigned" and task.robot else None
        if robot is None or robot.plan is None or not robot.alive or task.cell is None:
            return None, None
        plan = robot.plan
        todo = list(task.errands[task.reached:]) if task.errands else [task.cell]
        offset = max(0, self.t - plan.start_t)
        at = offset
        for k, cell in enumerate(todo):
            try:
                at = plan.cells.index(cell, at)
            except ValueError:
                break
        else:
            return plan.start_t + at, "plan"
        # `todo[k]` is not on the rest of the plan: walk from the plan's end.
        here, t = plan.cells[-1] if plan.cells else robot.cell, plan.start_t + max(len(plan.cells) - 1, offset)
        if here is None:
            return None, None
        for cell in todo[k:]:
            dx, dy = abs(cell[0] - here[0]), abs(cell[1] - here[1])
            t += -(-(max(dx, dy) if robot.connectivity == 8 else dx + dy) // max(1, robot.speed))
            here = cell
        return t, "at_least"

    def task_list(self) -> list[dict]:
        """`task_rows` with each assigned task's estimated finish (``GET /api/tasks``)."""
        rows = self.task_rows()
        for row, task in zip(rows, self.tasks.values()):
            row["estimated_finish"], row["estimate"] = self.estimated_finish(task)
        return rows

    def robot_list(self) -> list[dict]:
        """`robot_rows` with each robot's route as the view reads it (``GET /api/robots``): its assigned
        tasks in the order of their estimated finish (`estimated_finish`), the first one its
        ``current_task``, and when it last came back after a failure."""
        finish: dict[str, list[tuple[float, list, str]]] = {}
        for task_id, task in self.tasks.items():
            if task.state == "assigned" and task.robot:
                t, _how = self.estimated_finish(task)
                finish.setdefault(task.robot, []).append((math.inf if t is None else t, natural_key(task_id), task_id))
        rows = self.robot_rows()
        for row in rows:
            route = [task_id for *_key, task_id in sorted(finish.get(row["id"], []))]
            row.update(route=route, current_task=route[0] if route else None,
                       rejoined_at=self.robots[row["id"]].rejoined_at)
        return rows

    def robot_rows(self) -> list[dict]:
        """Every robot, as the robot table and ``GET /api/robots`` list it."""
        busy = {task.robot for task in self.tasks.values() if task.state == "assigned" and task.robot}
        tasks: dict[str, list[str]] = {}
        for task_id, task in self.tasks.items():
            if task.state == "assigned" and task.robot:
                tasks.setdefault(task.robot, []).append(task_id)
        return [{"id": robot_id, "state": self.robot_state(robot_id, busy),
                 "cell": list(robot.cell) if robot.cell is not None else None,
                 "tasks": tasks.get(robot_id, []), "plan": [list(c) for c in self.planned_cells(robot)],
                 "last_report_t": robot.reported_t if robot.reported_t >= 0 else None, "failed_at": robot.failed_at}
                for robot_id, robot in self._sorted_robots()]

    def frame(self, tasks_since: int | None = None) -> dict:
        """The mission now; with `tasks_since` (a version a page was sent), only the tasks changed since
        (``tasks_partial``: the page merges them into those it has; tasks never go away)."""
        busy = {task.robot for task in self.tasks.values() if task.state == "assigned" and task.robot}
        robots = [robot_json(robot_id, robot.cell, robot.radius, self.robot_state(robot_id, busy),
                             self.planned_cells(robot))
                  for robot_id, robot in self._sorted_robots()]
        tasks = [row for row in self.task_rows(tasks_since) if row["cell"] is not None]
        status = None
        if self.status is not None:
            s = self.status
            status = {"t": s.t, "done": s.done, "pending": s.pending, "rejected": s.rejected,
                      "J": finite_or_none(s.assignment_makespan), "omega": finite_or_none(s.omega)}
        out = {"t": self.t, "over": self.over, "robots": robots, "tasks": tasks,
               "occupied": [list(c) for c in sorted(self.occupied)], "status": status}
        if tasks_since is not None:
            out["tasks_partial"] = True
        return out
