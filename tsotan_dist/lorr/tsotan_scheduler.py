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

from ..assignment.bounds import load_bound, omega_bound, reach_bound
from ..assignment.problem import AssignmentProblem, read_only
from ..assignment.solve import solve
from .problem import LorrProblem
from .rules import LorrWorld, Task
from .schedulers import TaskCosts

SOLVE_SHARE = 0.3           # of the step budget, for the assignment solve
SOLVE_CAP_S = 0.3


def errand_problem(costs: TaskCosts, cells: list[int], headings: list[int], tasks: list[Task],
                   opened: list[Task | None]) -> AssignmentProblem:
    """The paper's assignment problem over ``tasks`` (unopened) for robots at (cells, headings), a robot
    with an opened task (``opened[r]``) through its modified matrix (see the module's docstring)."""
    inside = np.array([costs.inside(task) for task in tasks], dtype=float)
    firsts = [task.cells[0] for task in tasks]
    lasts = np.array([task.cells[-1] for task in tasks])
    tables = [costs.distances.table(c) for c in firsts]
    to_first = np.stack([table.reshape(-1, 4).min(axis=1) for table in tables])    # (M, cells)
    m = len(tasks)
    between = np.zeros((m + 1, m + 1))
    between[1:, 1:] = to_first[:, lasts].T + inside[None, :]
    between[between >= 1e9] = 1e9
    matrices, idle = [], []
    for robot, (cell, heading) in enumerate(zip(cells, headings)):
        matrix = between.copy()
        current = opened[robot]
        if current is not None:
            remaining = costs.remaining(current, cell, heading)
            matrix[0, 1:] = remaining + to_first[:, current.cells[-1]] + inside
            idle.append(float(remaining))
        else:
            state = cell * 4 + heading
            matrix[0, 1:] = np.array([table[state] for table in tables], dtype=float) + inside
            idle.append(0.0)
        matrix[matrix >= 1e9] = 1e9
        matrices.append(read_only(matrix))
    return AssignmentProblem(tuple(matrices), tuple(idle))


def omega_zero(costs: TaskCosts, problem: LorrProblem) -> float:
    """TSOTAN's proven lower bound Omega_0 on the makespan of ``problem``'s tasks (makespan mode), from the
    robots' starts at t = 0 as if every task were known: max of the reach, omega and load bounds
    (`assignment.bounds`). Valid for MAPF_T: every matrix entry is a fewest-actions count that ignores
    the other robots, so no collision-free plan does any route faster."""
    count = problem.task_limit if problem.task_limit is not None else problem.pool_size
    tasks = [Task(k, problem.task_line(k), 0) for k in range(count)]
    start = errand_problem(costs, list(problem.starts), [0] * problem.team_size, tasks,
                           [None] * problem.team_size)
    return max(reach_bound(start), omega_bound(start), load_bound(start))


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
        opened = [pool[t] if t != -1 and pool[t].done > 0 else None for t in world.schedule]
        problem = errand_problem(self.costs, world.cells, world.headings, [pool[t] for t in tasks], opened)
        m = len(tasks)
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
