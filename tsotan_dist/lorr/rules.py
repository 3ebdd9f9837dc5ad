"""LoRR's rules engine (Start-Kit v2.1.2): robots, the task pool and the order of one timestep.

A timestep with actions: the actions are validated as a whole (a forward move into an obstacle or off the
grid, a vertex conflict, an edge conflict: the first fault is logged and every robot waits instead); the
robots move; then, at the new time t, the proposed schedule is validated as a whole (every assigned task is
revealed and not finished, no task on two robots, a robot whose task is opened keeps it) and applied if
valid (else the previous schedule stays and the fault is logged); then every robot standing on its task's
next errand advances it, one errand per timestep, and is free when the last errand is reached; then the pool
is refilled to ``int(numTasksReveal * teamSize)`` tasks (task k = line k mod m of the task file).
A timed-out step (the decision came later than the budget) makes every robot wait with ``T`` and updates no
task, as the Start-Kit's simulate loop does.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..paths.heading import HeadingGrid
from .output import RunLog
from .problem import LorrProblem


@dataclass
class Task:
    task_id: int
    cells: tuple[int, ...]
    revealed: int
    done: int = 0                 # errands reached; the task is "opened" once done > 0
    robot: int = -1

    @property
    def next_cell(self) -> int:
        return self.cells[self.done]


class LorrWorld:
    """The state of one LoRR run and its log; `step` and `timeout` advance it one timestep."""

    def __init__(self, problem: LorrProblem) -> None:
        self.problem = problem
        self.grid = HeadingGrid(problem.map.free, problem.map.rows, problem.map.cols)
        self.cells = list(problem.starts)
        self.headings = [0] * problem.team_size          # the Start-Kit starts every robot facing east
        self.t = 0
        self.pool: dict[int, Task] = {}
        self.schedule = [-1] * problem.team_size          # the current (valid) schedule
        self.next_id = 0
        self.log = RunLog(problem.team_size)
        self.new_free: list[int] = list(range(problem.team_size))   # robots freed since the last decision
        self.new_tasks: list[int] = []
        self.finished_at: list[int] = []                  # time of each finished task
        self._reveal()

    # -- one timestep -------------------------------------------------------------------------------

    def step(self, actions: list[str], proposed: list[int], planner_time: float) -> bool:
        """Apply one decision; returns whether its actions were valid."""
        self._charge()
        fault = self.first_fault(actions)
        executed = actions if fault is None else ["W"] * len(self.cells)
        if fault is not None:
            self.log.errors.append(fault)
        self._move(actions, executed)
        self.log.planner_times.append(planner_time)
        self._schedule(proposed)
        self._errands()
        self._reveal()
        return fault is None

    def timeout(self) -> None:
        """One timestep lost to a late decision: everyone waits (``T``), no task is updated."""
        self._charge()
        self._move(["T"] * len(self.cells), ["T"] * len(self.cells))
        self.log.timeouts += 1

    # -- the parts, in LoRR's order --------------------------------------------------------------------

    def first_fault(self, actions: list[str]) -> tuple[int, int, int, str] | None:
        """The Start-Kit's first fault of a set of actions (robot1, robot2, timestep, what), or None."""
        t = self.t + 1
        if len(actions) != len(self.cells):
            return (-1, -1, t, "incorrect vector size")
        nxt = []
        for robot, action in enumerate(actions):
            state = self.grid.step(self.cells[robot], self.headings[robot], action) if len(action) == 1 and action in "FRCWT" else None
            if state is None:
                return (robot, -1, t, "unallowed move")
            nxt.append(state[0])
        occupied: dict[int, int] = {}
        arcs: dict[tuple[int, int], int] = {}
        for robot, cell in enumerate(nxt):
            if cell in occupied:
                return (robot, occupied[cell], t, "vertex conflict")
            here = self.cells[robot]
            if (here, cell) in arcs:
                return (robot, arcs[(here, cell)], t, "edge conflict")
            occupied[cell] = robot
            arcs[(cell, here)] = robot
        return None

    def _charge(self) -> None:
        for robot, task in enumerate(self.schedule):
            if task != -1:
                self.log.costs[robot] += 1

    def _move(self, planned: list[str], executed: list[str]) -> None:
        for robot, action in enumerate(executed):
            self.cells[robot], self.headings[robot] = self.grid.step(self.cells[robot], self.headings[robot], action)
            self.log.actual[robot].append(action)
            self.log.planned[robot].append(planned[robot] if robot < len(planned) else "T")
        self.t += 1

    def schedule_fault(self, proposed: list[int]) -> tuple[int, int, int, int, str] | None:
        """The Start-Kit's first fault of a proposed schedule (task, robot1, robot2, t, what), or None."""
        t = self.t
        if len(proposed) != len(self.schedule):
            return (-1, -1, -1, t, "Invalid schedule size")
        holder: dict[int, int] = {}
        for robot, task in enumerate(proposed):
            if task != -1 and task not in self.pool:
                return (task, robot, -1, t, "task already finished")
            if task != -1 and task in holder:
                return (task, robot, holder[task], t, "task is already assigned by the second agent at the same time")
            now = self.schedule[robot]
            if now != -1 and self.pool[now].done > 0 and task != now:
                return (task, robot, self.pool[now].robot, t, "task is already opened by the second agent")
            if task != -1:
                holder[task] = robot
        return None

    def _schedule(self, proposed: list[int]) -> None:
        for robot, task in enumerate(proposed):
            changes = self.log.planner_schedule[robot]
            if not changes or changes[-1][1] != task:
                changes.append((self.t, task))
        fault = self.schedule_fault(proposed)
        if fault is not None:
            self.log.schedule_errors.append(fault)
            return
        for task in self.schedule:
            if task != -1:
                self.pool[task].robot = -1
        self.schedule = list(proposed)
        for robot, task in enumerate(self.schedule):
            if task != -1:
                self.pool[task].robot = robot
            changes = self.log.actual_schedule[robot]
            if not changes or changes[-1][1] != task:
                changes.append((self.t, task))

    def _errands(self) -> None:
        for robot, task_id in enumerate(self.schedule):
            if task_id == -1:
                continue
            task = self.pool[task_id]
            if self.cells[robot] != task.next_cell:
                continue
            task.done += 1
            if task.done == len(task.cells):
                del self.pool[task_id]
                self.schedule[robot] = -1
                self.log.finished += 1
                self.finished_at.append(self.t)
                self.new_free.append(robot)
            self.log.events.append((self.t, robot, task_id, task.done))

    def _reveal(self) -> None:
        while len(self.pool) < self.problem.pool_size and self.problem.may_reveal(self.next_id):
            task = Task(self.next_id, self.problem.task_line(self.next_id), self.t)
            self.pool[task.task_id] = task
            self.log.tasks.append((task.task_id, task.revealed, task.cells))
            self.new_tasks.append(task.task_id)
            self.next_id += 1

    def take_news(self) -> tuple[list[int], list[int]]:
        """Robots freed and tasks revealed since the last call (what the Start-Kit's env passes on)."""
        news = (self.new_free, self.new_tasks)
        self.new_free, self.new_tasks = [], []
        return news
