"""The TSOTAN schedule for LoRR: the project's assignment solve on an errand cost matrix, each timestep.

Whenever a robot was freed or a task revealed, it builds the paper's assignment problem over the pool's
unopened tasks (revealed, no errand reached yet; assigned or not) and every robot:
- a robot without an opened task starts its route where it stands: cost to do task j =
  dist((cell, heading) -> first errand of j) + inside(j), the errand-to-errand distances of j;
- a robot with an opened task first finishes it: its row 0 carries the remaining cost of that task
  (`TaskCosts.remaining`), from the task's last errand, and its idle cost is that remaining cost
  (the paper's modified matrices: the route is what comes after the commitment);
- after task a, task j costs dist(last errand of a -> first errand of j) + inside(j), distances from the
  best arrival heading (a lower bound on the turns).
`assignment.solve` answers min-makespan open routes (Algorithm 1 at fleet scale: PyVRP probes within a
budget, a share of the step budget); each free-to-change robot is scheduled the first task of its route
(or none), robots with an opened task keep it (a LoRR rule), and the later tasks of every route are left
in the pool, to be re-planned at the next solve. The previous answer is the warm start (``hint``).
"""

from __future__ import annotations


import numpy as np

from ..assignment.problem import AssignmentProblem, read_only
from ..assignment.solve import solve
from .problem import LorrProblem
from .rules import LorrWorld
from .schedulers import TaskCosts

SOLVE_SHARE = 0.3           # of the step budget, for the assignment solve
SOLVE_CAP_S = 0.3


class TsotanScheduler:
    def __init__(self, costs: TaskCosts, problem: LorrProblem, budget_ms: float) -> None:
        self.costs = costs
        self.limit_s = min(SOLVE_CAP_S, SOLVE_SHARE * budget_ms / 1000.0)
        self.hint_tasks: list[list[int]] | None = None     # last answer, as task ids per robot
        self.solves = 0

    def _cell_min(self, goal: int) -> np.ndarray:
        return self.costs.distances.table(goal).reshape(-1, 4).min(axis=1)

    def schedule(self, world: LorrWorld, new_free: list[int], new_tasks: list[int]) -> list[int]:
        proposed = list(world.schedule)
        if not new_free and not new_tasks and self.hint_tasks is not None:
            return proposed
        pool = world.pool
        tasks = [t for t, task in pool.items() if task.done == 0]
        if not tasks:
            return proposed
        inside = np.array([self.costs.inside(pool[t]) for t in tasks], dtype=float)
        firsts = [pool[t].cells[0] for t in tasks]
        lasts = np.array([pool[t].cells[-1] for t in tasks])
        tables = [self.costs.distances.table(c) for c in firsts]
        to_first = np.stack([table.reshape(-1, 4).min(axis=1) for table in tables])    # (M, cells)
        m = len(tasks)
        between = np.zeros((m + 1, m + 1))
        between[1:, 1:] = to_first[:, lasts].T + inside[None, :]
        between[np.isinf(between)] = 1e9
        matrices, idle = [], []
        for robot in range(world.problem.team_size):
            cell, heading = world.cells[robot], world.headings[robot]
            matrix = between.copy()
            current = world.schedule[robot]
            if current != -1 and pool[current].done > 0:
                remaining = self.costs.remaining(pool[current], cell, heading)
                end = pool[current].cells[-1]
                matrix[0, 1:] = remaining + to_first[:, end] + inside
                idle.append(float(remaining))
            else:
                state = cell * 4 + heading
                matrix[0, 1:] = np.array([table[state] for table in tables], dtype=float) + inside
                idle.append(0.0)
            matrix[matrix >= 1e9] = 1e9
            matrices.append(read_only(matrix))
        problem = AssignmentProblem(tuple(matrices), tuple(idle))
        index = {t: j + 1 for j, t in enumerate(tasks)}
        hint = None
        if self.hint_tasks is not None:
            hint = [[index[t] for t in route if t in index] for route in self.hint_tasks]
            placed = {j for route in hint for j in route}
            missing = [j for j in range(1, m + 1) if j not in placed]
            for j in missing:                                          # new tasks: to the shortest route
                shortest = min(range(len(hint)), key=lambda r: len(hint[r]))
                hint[shortest].append(j)
        result = solve(problem, mu=1.0, time_limit_s=self.limit_s, hint=hint)
        self.solves += 1
        self.hint_tasks = [[tasks[j - 1] for j in route] for route in result.routes]
        for robot, route in enumerate(result.routes):
            current = world.schedule[robot]
            if current != -1 and pool[current].done > 0:
                continue                                               # an opened task stays with its robot
            proposed[robot] = tasks[route[0] - 1] if route else -1
        return proposed
