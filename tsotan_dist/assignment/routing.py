"""An upper bound from OR-Tools routing: open routes from each robot's start, global span cost.

The makespan is the span of a "time" dimension (minimised through a large
global span coefficient); the arc costs (sum of costs) break ties. Used only
as a warm start and pruning cap for the exact oracles, so it only needs to be
good, not optimal.
"""

from __future__ import annotations

import math

import numpy as np
from typing import Sequence

from ortools.constraint_solver import pywrapcp, routing_enums_pb2

from .problem import AssignmentProblem, Routes

_SPAN_WEIGHT = 100


def routing_routes(problem: AssignmentProblem, time_limit_s: float,
                   start: Sequence[Sequence[int]] | None = None, solution_limit: int | None = 3000,
                   first_solution: str = "PATH_CHEAPEST_ARC") -> Routes | None:
    """Routes from a guided-local-search run (None if routing finds nothing).

    ``solution_limit=None`` lets only the clock end the search; ``first_solution`` names an OR-Tools
    FirstSolutionStrategy (scripts/bench_assignment.py's baseline uses PARALLEL_CHEAPEST_INSERTION).
    """
    n, m = problem.n_robots, problem.n_tasks
    if m == 0:
        return tuple(() for _ in range(n))
    finite = [v for c in problem.costs for v in c[:, 1:].ravel() if math.isfinite(v)]
    big = int(sum(sorted(finite)[-m:]) + max(problem.idle_cost) + 1)
    scale = 1 if all(float(v).is_integer() for v in finite) else 1000
    # Nodes: 0..m-1 tasks, m..m+n-1 starts, m+n..m+2n-1 ends.
    manager = pywrapcp.RoutingIndexManager(m + 2 * n, n, [m + i for i in range(n)], [m + n + i for i in range(n)])
    routing = pywrapcp.RoutingModel(manager)

    def transit_for(robot: int):
        # A node matrix rather than a Python callback: the solver reads it without calling back into
        # Python (same values, about 90,000 callbacks fewer per run at M = 20).
        matrix = problem.costs[robot]
        nodes = np.full((m + 2 * n, m + 2 * n), big, dtype=np.int64)
        entries = np.vstack([matrix[1:, 1:], matrix[0, 1:]])   # from tasks 0..m-1, then from this robot's start
        finite = np.isfinite(entries)
        values = np.where(finite, np.round(np.where(finite, entries, 0) * scale), big).astype(np.int64)
        nodes[:m, :m] = values[:m]
        nodes[m + robot, :m] = values[m]
        nodes[:, m:] = 0                                     # into an end (or a start): open route, free
        return routing.RegisterTransitMatrix(nodes.tolist())

    callbacks = [transit_for(i) for i in range(n)]
    for i, callback in enumerate(callbacks):
        routing.SetArcCostEvaluatorOfVehicle(callback, i)
    routing.AddDimensionWithVehicleTransits(callbacks, 0, big * (m + 1), True, "time")
    routing.GetDimensionOrDie("time").SetGlobalSpanCostCoefficient(_SPAN_WEIGHT)
    for task in range(m):
        allowed = [i for i in range(n) if any(math.isfinite(v) for v in problem.costs[i][:, task + 1])]
        if len(allowed) < n:
            routing.VehicleVar(manager.NodeToIndex(task)).SetValues([-1, *allowed])
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = getattr(routing_enums_pb2.FirstSolutionStrategy, first_solution)
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.time_limit.FromMilliseconds(max(1, int(1000 * time_limit_s)))
    # A solution count, not the clock, normally ends the search: same input, same routes.
    if solution_limit is not None:
        params.solution_limit = solution_limit
    if start is not None:
        routing.CloseModelWithParameters(params)
        initial = routing.ReadAssignmentFromRoutes([[t - 1 for t in r] for r in start], True)
        solution = routing.SolveFromAssignmentWithParameters(initial, params) if initial else \
            routing.SolveWithParameters(params)
    else:
        solution = routing.SolveWithParameters(params)
    if solution is None:
        return None
    routes = []
    for i in range(n):
        index, route = routing.Start(i), []
        index = solution.Value(routing.NextVar(index))
        while not routing.IsEnd(index):
            route.append(manager.IndexToNode(index) + 1)
            index = solution.Value(routing.NextVar(index))
        routes.append(tuple(route))
    return tuple(routes)
