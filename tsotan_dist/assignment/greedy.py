"""The paper's greedy baseline: tasks one at a time, each appended to one robot's route."""

from __future__ import annotations

import math
import time
from typing import Sequence

import numpy as np

from ..shared_block import SharedBlockMatrix
from .bounds import reach_bound
from .problem import AssignmentProblem, AssignmentResult, make_result


def unreachable(problem: AssignmentProblem, tasks: Sequence[int] | None = None) -> list[int]:
    """Tasks that no robot can get to at all (not even via other tasks)."""
    tasks = np.arange(1, problem.n_tasks + 1) if tasks is None else np.asarray(tasks, dtype=np.int64)
    return [int(t) for t in tasks[np.isinf(problem.reach[:, tasks]).all(axis=0)]] if len(tasks) else []


def require_reachable(problem: AssignmentProblem) -> None:
    blocked = unreachable(problem)
    if blocked:
        raise ValueError(f"task(s) {', '.join(map(str, blocked))} cannot be reached by any of the "
                         f"{problem.n_robots} robots")


def greedy_assign(problem: AssignmentProblem, previous: Sequence[Sequence[int]] | None = None) -> AssignmentResult:
    """Tasks not in ``previous``, in index order, each appended to the robot whose own finishing
    time after the append is smallest (ties: lowest robot index).

    A robot's finishing time is its route cost, or its ``idle_cost`` while it
    has no task. Raises ValueError if a task cannot be appended anywhere.
    """
    began = time.perf_counter()
    routes = greedy_routes(problem, previous)
    return make_result(problem, routes, reach_bound(problem), time.perf_counter() - began, "greedy")


def greedy_routes(problem: AssignmentProblem, previous: Sequence[Sequence[int]] | None = None) -> list[list[int]]:
    """The routes of ``greedy_assign`` without its result (no bound computed)."""
    previous = [list(r) for r in previous] if previous is not None else [[] for _ in problem.costs]
    if len(previous) != problem.n_robots:
        raise ValueError(f"previous needs one route per robot ({problem.n_robots}), got {len(previous)}")
    routes = [list(r) for r in previous]
    cost = np.array([problem.finishing_time(i, r) if r else 0.0 for i, r in enumerate(routes)])
    last = [r[-1] if r else 0 for r in routes]
    taken = {t for r in routes for t in r}
    entries = _entries(problem)
    for task in range(1, problem.n_tasks + 1):
        if task in taken:
            continue
        # Vectorised over robots: at 100 robots × 400 tasks the per-robot Python loop took 2 s.
        finish = cost + entries(last, task)
        best = int(np.argmin(finish))      # the first minimum: ties go to the lowest robot index
        if not math.isfinite(finish[best]):
            raise ValueError(f"task {task} cannot be appended to any robot's route (unreachable)")
        routes[best].append(task)
        cost[best], last[best] = finish[best], task
    return routes


def _entries(problem: AssignmentProblem):
    """``entries(last, task)``: every robot's cost from its task ``last[i]`` to ``task``. Shared matrices
    (tsotan_dist/shared_block.py) of one block are read in one gather per call; others entry by entry."""
    costs = problem.costs
    if not all(isinstance(m, SharedBlockMatrix) and m.rows is costs[0].rows for m in costs):
        return lambda last, task: np.array([m[j, task] for m, j in zip(costs, last)])
    starts, rows = np.vstack([m.row0 for m in costs]), costs[0].rows

    def entries(last, task):
        at = np.asarray(last, dtype=np.intp)
        return np.where(at == 0, starts[:, task], rows[np.maximum(at - 1, 0), task])
    return entries
