"""Who does which task: a proposed schedule (one task id or -1 per robot) each timestep.

`GreedyScheduler` is the Start-Kit default scheduler's rule: it remembers the free robots and the tasks no
robot has taken; each free robot, in robot order, takes the free task it would finish soonest (distance to
the first errand from its (cell, heading), plus the errand-to-errand distances of the task), and keeps it
to the end. Costs are `task_costs` over headings (the Start-Kit's own uses cell distances without turns).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from ..paths.heading import HeadingDistances
from .rules import LorrWorld, Task


class Scheduler(Protocol):
    def schedule(self, world: LorrWorld, new_free: list[int], new_tasks: list[int]) -> list[int]:
        """The proposed schedule for the coming timestep (must follow LoRR's schedule rules)."""


class TaskCosts:
    """Errand costs, cached per task: the inside length of a task and a robot's cost to finish it."""

    def __init__(self, distances: HeadingDistances) -> None:
        self.distances = distances
        self._inside: dict[int, int] = {}

    def inside(self, task: Task) -> int:
        """Actions from the task's first errand through its last (each leg from the best arrival heading)."""
        found = self._inside.get(task.task_id)
        if found is None:
            found = sum(self.distances.cell_distance(a, b) for a, b in zip(task.cells, task.cells[1:]))
            self._inside[task.task_id] = found
        return found

    def remaining(self, task: Task, cell: int, heading: int) -> int:
        """Actions for a robot at (cell, heading) to reach the task's remaining errands in order."""
        total = self.distances.distance(cell, heading, task.next_cell)
        rest = task.cells[task.done:]
        total += sum(self.distances.cell_distance(a, b) for a, b in zip(rest, rest[1:]))
        return total

    def to_finish(self, task: Task, cell: int, heading: int) -> int:
        """Actions for a robot at (cell, heading) to do the whole (unopened) task."""
        return self.distances.distance(cell, heading, task.cells[0]) + self.inside(task)

    def forget(self, finished: list[int]) -> None:
        for task_id in finished:
            self._inside.pop(task_id, None)


class GreedyScheduler:
    """Nearest task to each free robot, kept to the end (the Start-Kit default scheduler's rule)."""

    def __init__(self, costs: TaskCosts) -> None:
        self.costs = costs
        self.free_robots: dict[int, None] = {}      # insertion-ordered sets
        self.free_tasks: dict[int, None] = {}

    def schedule(self, world: LorrWorld, new_free: list[int], new_tasks: list[int]) -> list[int]:
        self.free_robots.update(dict.fromkeys(new_free))
        self.free_tasks.update(dict.fromkeys(new_tasks))
        proposed = list(world.schedule)
        for robot in sorted(self.free_robots):
            if not self.free_tasks:
                break
            cell, heading = world.cells[robot], world.headings[robot]
            best = min(self.free_tasks, key=lambda t: (self.costs.to_finish(world.pool[t], cell, heading), t))
            proposed[robot] = best
            del self.free_tasks[best]
            del self.free_robots[robot]
        return proposed


class MinSumScheduler:
    """Every timestep with news, all robots without an opened task and all unopened tasks matched at least
    total cost (approach + inside, `TaskCosts`), a robot's current task a little cheaper (``STICK``) so that
    ties do not make it turn back; opened tasks stay. Linear assignment (scipy's Hungarian method)."""

    STICK = 2

    def __init__(self, costs: TaskCosts) -> None:
        from scipy.optimize import linear_sum_assignment   # imported before the clock runs: it takes ~1 s

        self.costs = costs
        self.started = False
        self._match = linear_sum_assignment

    def schedule(self, world: LorrWorld, new_free: list[int], new_tasks: list[int]) -> list[int]:
        proposed = list(world.schedule)
        if self.started and not new_free and not new_tasks:
            return proposed
        self.started = True
        pool = world.pool
        robots = [r for r, t in enumerate(world.schedule) if t == -1 or pool[t].done == 0]
        tasks = [t for t, task in pool.items() if task.done == 0]
        if not robots or not tasks:
            return proposed
        tables = [self.costs.distances.table(pool[t].cells[0]) for t in tasks]
        inside = np.array([self.costs.inside(pool[t]) for t in tasks], dtype=float)
        states = np.array([world.cells[r] * 4 + world.headings[r] for r in robots])
        cost = np.stack([table[states] for table in tables], axis=1).astype(float) + inside[None, :]
        column = {t: j for j, t in enumerate(tasks)}
        for i, r in enumerate(robots):
            if world.schedule[r] != -1:
                cost[i, column[world.schedule[r]]] -= self.STICK
        rows, cols = self._match(np.minimum(cost, 1e9))
        for r in robots:
            proposed[r] = -1
        for i, j in zip(rows, cols):
            proposed[robots[i]] = tasks[j]
        return proposed
