"""What the page shows of a live mission, kept up to date from the bus's messages (no Zenoh here).

A *frame* is the mission at one timestep, as plain JSON for the page: every
robot (cell, radius, state, its planned cells from now to the end of its
plan), every task (pending, assigned to a robot, done, rejected), the
occupied cells and the latest status. The chart's points (J and Ω over time)
travel apart from frames, as a history the page appends to.

Robot states, as the page draws them, are read off the bus alone:

* ``failed``: its liveliness token went away;
* ``deadlocked``: alive, but its cell is among the occupied cells (the
  coordinator parks a deadlocked robot as an obstacle and broadcasts it);
* ``parked``: alive with no open task assigned to it (it stands still);
* ``moving``: alive with a task to do.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from tsotan_dist.coords import Coord
from tsotan_dist.protocol import (ClockTick, Message, MissionInfo, MissionStatus, OccupiedCells, Plan, RobotHello,
                                  RobotState, Shutdown, TaskEvent)

ROBOT_STATES = ("moving", "parked", "deadlocked", "failed")
TASK_STATES = ("pending", "assigned", "done", "rejected")
DEFAULT_RADIUS = 0.3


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


def task_json(task_id: str, cell: Coord, state: str, robot: str | None, errands: tuple[Coord, ...] = (),
              reached: int = 0) -> dict:
    """A task as the page draws it; a task of several errands also has its ``errands`` and how many
    of them are ``reached``."""
    out = {"id": task_id, "cell": list(cell), "state": state, "robot": robot}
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


@dataclass
class _Task:
    cell: Coord
    state: str = "pending"
    robot: str | None = None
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
        self._robot(robot_id).alive = alive
        self.version += 1

    # -- per message type -----------------------------------------------------------------
    def _robot(self, robot_id: str) -> _Robot:
        robot = self.robots.get(robot_id)
        if robot is None:
            robot = self.robots[robot_id] = _Robot()
        return robot

    def _info(self, info: MissionInfo) -> None:
        self.info = info

    def _hello(self, hello: RobotHello) -> None:
        robot = self._robot(hello.robot_id)
        robot.radius = hello.radius
        robot.cell = hello.cell

    def _state(self, state: RobotState) -> None:
        self._robot(state.robot_id).cell = state.cell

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
            task = self.tasks[event.task_id] = _Task(event.cell)
        if task.state == "done":
            return   # events of one task may overtake each other; done is final
        task.errands = event.errands or task.errands
        task.state = {"accepted": "pending", "assigned": "assigned", "errand": "assigned", "completed": "done",
                      "reopened": "pending", "rejected": "rejected"}[event.event]
        task.robot = event.robot if event.event in ("assigned", "errand", "completed") else None
        # Progress along the errands: an errand event says how many are reached; a handed-back task restarts.
        task.reached = {"errand": event.errand or 0, "reopened": 0, "completed": len(task.errands)}.get(
            event.event, task.reached)

    def _status(self, status: MissionStatus) -> None:
        self.status = status
        self.t = max(self.t, status.t)
        point = history_point(status.t, status.assignment_makespan, status.omega)
        if self.history and self.history[-1]["t"] == status.t:
            self.history[-1] = point
        else:
            self.history.append(point)

    def _shutdown(self, shutdown: Shutdown) -> None:
        self.over = shutdown.reason

    _HANDLERS = {MissionInfo: _info, RobotHello: _hello, RobotState: _state, Plan: _plan, ClockTick: _clock,
                 OccupiedCells: _occupied, TaskEvent: _event, MissionStatus: _status, Shutdown: _shutdown}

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

    def frame(self) -> dict:
        busy = {task.robot for task in self.tasks.values() if task.state == "assigned" and task.robot}
        robots = [robot_json(robot_id, robot.cell, robot.radius, self.robot_state(robot_id, busy),
                             self.planned_cells(robot))
                  for robot_id, robot in sorted(self.robots.items(), key=lambda item: natural_key(item[0]))]
        tasks = [task_json(task_id, task.cell, task.state, task.robot, task.errands, task.reached)
                 for task_id, task in self.tasks.items()]
        status = None
        if self.status is not None:
            s = self.status
            status = {"t": s.t, "done": s.done, "pending": s.pending, "rejected": s.rejected,
                      "J": finite_or_none(s.assignment_makespan), "omega": finite_or_none(s.omega)}
        return {"t": self.t, "over": self.over, "robots": robots, "tasks": tasks,
                "occupied": [list(c) for c in sorted(self.occupied)], "status": status}
