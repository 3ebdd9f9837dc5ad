"""Partial reassignment (the paper's section V-C): new tasks appended, earlier ones keep their robot.

The new tasks are assigned by ``solve`` on *modified* matrices: each robot's
route starts at its last previous task, row 0 carries the cost of its
previous route, and an idle robot finishes at that cost. Every robot that
received new tasks is then re-sequenced by an exact open-path TSP over all its
tasks from its current cell (never worse than the appended order); a robot
that received nothing keeps its order.

``lower_bound`` is proven for the *restricted* problem (previous tasks stay on
their robots, any order; new tasks go anywhere): the complete problem's reach
bound, and for each robot the cheapest open path through its previous tasks
over the chained costs. The bound of the modified (append-only) problem is in
``stats["append_lower_bound"]``; μ applies to that problem.
"""

from __future__ import annotations

import heapq
import time
from typing import Sequence

import numpy as np

from .bounds import reach_bound
from .greedy import unreachable
from .problem import AssignmentProblem, AssignmentResult, chain_costs, make_result, round_up_bound, route_cost
from .solve import solve
from .tsp import HELD_KARP_MAX, best_order


def check_previous(problem: AssignmentProblem, previous: Sequence[Sequence[int]]) -> tuple[tuple[int, ...], ...]:
    """Validate ``previous``: one list per robot, tasks in 1..M, none twice."""
    if len(previous) != problem.n_robots:
        raise ValueError(f"previous needs one list per robot ({problem.n_robots}), got {len(previous)}")
    seen: set[int] = set()
    for i, route in enumerate(previous):
        for task in route:
            if isinstance(task, bool) or not isinstance(task, (int, np.integer)) or not 1 <= task <= problem.n_tasks:
                raise ValueError(f"previous[{i}]: task {task!r} is not in 1..{problem.n_tasks}")
            if task in seen:
                raise ValueError(f"previous: task {task} is assigned twice")
            seen.add(int(task))
    return tuple(tuple(int(t) for t in r) for r in previous)


def modified_problem(problem: AssignmentProblem, previous: Sequence[Sequence[int]],
                     new_tasks: Sequence[int]) -> AssignmentProblem:
    """The modified matrices over ``new_tasks``: start at the last previous task, row 0 + remaining cost."""
    nodes_new = list(new_tasks)
    matrices, idle = [], []
    for i, (matrix, route) in enumerate(zip(problem.costs, previous)):
        start = route[-1] if route else 0
        remaining = route_cost(matrix, route) if route else problem.idle_cost[i]
        nodes = [start, *nodes_new]
        sub = np.array(matrix[np.ix_(nodes, nodes)], dtype=float)
        np.fill_diagonal(sub, 0.0)
        sub[:, 0] = 0.0    # open routes
        sub[0, 1:] += remaining if route else 0.0
        matrices.append(sub)
        idle.append(remaining)
    return AssignmentProblem(tuple(matrices), tuple(idle))


def partial_assign(problem: AssignmentProblem, previous: Sequence[Sequence[int]], mu: float = 1.0,
                   time_limit_s: float = 10.0) -> AssignmentResult:
    """Assign the tasks in no ``previous`` list; ``problem`` holds the complete matrices over all tasks.

    70 % of the budget goes to ``solve`` on the modified problem, the rest to
    re-sequencing. Raises ValueError for a malformed ``previous`` or a new
    task no robot can reach.
    """
    began = time.perf_counter()
    previous = check_previous(problem, previous)
    taken = {t for r in previous for t in r}
    new_tasks = [t for t in range(1, problem.n_tasks + 1) if t not in taken]
    blocked = unreachable(problem, new_tasks)
    if blocked:
        raise ValueError(f"task(s) {', '.join(map(str, blocked))} cannot be reached by any of the "
                         f"{problem.n_robots} robots")
    stats: dict = {"new_tasks": len(new_tasks)}
    routes = [list(r) for r in previous]
    if new_tasks:
        modified = modified_problem(problem, previous, new_tasks)
        appended = solve(modified, mu=mu, time_limit_s=0.7 * time_limit_s)
        stats.update(append_lower_bound=appended.lower_bound, append_makespan=appended.makespan,
                     append_optimal=appended.optimal)
        deadline = began + time_limit_s
        receivers = [i for i, r in enumerate(appended.routes) if r]
        for done, i in enumerate(receivers):
            appended_route = [*previous[i], *(new_tasks[t - 1] for t in appended.routes[i])]
            left = deadline - time.perf_counter()
            if left <= 0:
                # Out of budget: the appended order is feasible and keeps the makespan solve promised.
                routes[i] = appended_route
                continue
            order, _ = best_order(problem.costs[i], appended_route, left / (len(receivers) - done),
                                  fallback=appended_route)
            routes[i] = list(order)
    bound = _restricted_bound(problem, previous)
    return make_result(problem, routes, bound, time.perf_counter() - began, "partial", **stats)


def _restricted_bound(problem: AssignmentProblem, previous: Sequence[Sequence[int]]) -> float:
    """Proven lower bound for the restricted problem (see the module docstring)."""
    bound = reach_bound(problem)
    # Each robot still has to reach each of its own previous tasks: vectorised, and it lets more robots
    # skip the chained Held–Karp below.
    for i, route in enumerate(previous):
        if route:
            bound = max(bound, float(problem.reach[i, list(route)].max()))
    # A robot's chained path over its tasks costs at most its best direct order, which costs at most its
    # current order (chains are never dearer than direct entries). So robots are taken best-first by the
    # tightest of these upper bounds known, each refined only when it is the largest left and above the
    # bound: current order -> best direct order (Held–Karp) -> chained optimum (a relaxation over every
    # task, then Held–Karp), and the search stops once no upper bound is above the bound. At 50 robots ×
    # 300 tasks on metric costs this is a few direct runs and one chained run, instead of a chained run
    # for every robot whose order is above the bound.
    heap = [(-route_cost(matrix, route), i, False) for i, (matrix, route) in enumerate(zip(problem.costs, previous))
            if 0 < len(route) <= HELD_KARP_MAX]
    heapq.heapify(heap)
    while heap and -heap[0][0] > bound:
        _, i, direct = heapq.heappop(heap)
        matrix, route = problem.costs[i], previous[i]
        if not direct:
            heapq.heappush(heap, (-route_cost(matrix, best_order(matrix, route)[0]), i, True))
            continue
        chained = _chained(matrix, route)
        order, _ = best_order(chained, range(1, len(route) + 1))
        bound = max(bound, route_cost(chained, order))
    return round_up_bound(problem, bound)


def _chained(matrix: np.ndarray, route: Sequence[int]) -> np.ndarray:
    """Cheapest chains of matrix entries (through any task) between the start and ``route``'s tasks.

    Local indices: 0 the start, j the route's j-th task. Column 0 is not an arc (routes never return
    to their start), so no chain passes through it. One Bellman–Ford pass from these sources, not a
    Floyd–Warshall over all M tasks (2.5 s at 50 robots × 300 tasks).
    """
    nodes = [0, *route]
    return chain_costs(matrix, nodes)[:, nodes]
