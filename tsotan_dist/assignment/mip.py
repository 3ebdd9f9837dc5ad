"""The paper's exact method, for the benchmark: a Kara–Bektaş-style MILP inside Algorithm 1's bisection.

Each probe at cap p solves, with SCIP or HiGHS through ``pywraplp``:
minimise the sum of costs over binary arcs x[i, j, k] (robot i from j to task
k) subject to: every task entered once; each robot leaves its start at most
once and leaves a task at most as often as it enters it; each robot's route
cost (or idle cost) <= p; and Kara–Bektaş's strengthened MTZ bounding
constraints on visit positions u_k in [1, M] against subtours,
u_k − u_l + M·X_kl + (M−2)·X_lk <= M − 1 and u_k <= M − (M−1)·X_0k, where X
sums the arcs over the robots. No arc is pruned (the paper's model); only
impossible (inf) arcs are left out. Not used by the policy: CP-SAT is faster.
"""

from __future__ import annotations

import math
import time

from ortools.linear_solver import pywraplp

from .bounds import omega_bound, reach_bound
from .greedy import greedy_assign, require_reachable
from .problem import AssignmentProblem, AssignmentResult, evaluate, is_integral, make_result


def _probe(problem: AssignmentProblem, cap: float, time_limit_s: float, backend: str):
    """("feasible" | "infeasible" | "unknown", routes or None)."""
    n, m = problem.n_robots, problem.n_tasks
    solver = pywraplp.Solver.CreateSolver(backend)
    if solver is None:
        raise RuntimeError(f"MIP backend {backend} is not available in this OR-Tools build")
    if math.isfinite(time_limit_s):     # math.inf: no wall-clock cap (a verdict that no load can change)
        solver.SetTimeLimit(max(10, int(1000 * time_limit_s)))
    x = {}
    for i, matrix in enumerate(problem.costs):
        for j in range(m + 1):
            for k in range(1, m + 1):
                if j != k and math.isfinite(matrix[j, k]):
                    x[i, j, k] = solver.BoolVar(f"x_{i}_{j}_{k}")
    u = {k: solver.NumVar(1, max(1, m), f"u_{k}") for k in range(1, m + 1)}
    for k in range(1, m + 1):
        solver.Add(sum(x[key] for key in x if key[2] == k) == 1)
    for i, matrix in enumerate(problem.costs):
        leave_start = [x[key] for key in x if key[0] == i and key[1] == 0]
        solver.Add(sum(leave_start) <= 1)
        for k in range(1, m + 1):
            solver.Add(sum(x[key] for key in x if key[0] == i and key[1] == k)
                       <= sum(x[key] for key in x if key[0] == i and key[2] == k))
        cost = sum(float(matrix[j, k]) * var for (r, j, k), var in x.items() if r == i)
        solver.Add(cost + problem.idle_cost[i] * (1 - sum(leave_start)) <= cap)

    def aggregate(j, k):
        return sum(x[i, j, k] for i in range(n) if (i, j, k) in x)

    for k in range(1, m + 1):
        solver.Add(u[k] <= m - (m - 1) * aggregate(0, k))
        for l in range(1, m + 1):
            if k != l:
                solver.Add(u[k] - u[l] + m * aggregate(k, l) + (m - 2) * aggregate(l, k) <= m - 1)
    solver.Minimize(sum(float(problem.costs[i][j, k]) * var for (i, j, k), var in x.items()))
    status = solver.Solve()
    if status in (pywraplp.Solver.OPTIMAL, pywraplp.Solver.FEASIBLE):
        routes = []
        for i in range(n):
            succ = {j: k for (r, j, k), var in x.items() if r == i and var.solution_value() > 0.5}
            route, here = [], 0
            while here in succ:
                here = succ[here]
                route.append(here)
            routes.append(tuple(route))
        return "feasible", tuple(routes)
    if status == pywraplp.Solver.INFEASIBLE:
        return "infeasible", None
    return "unknown", None


def mip_bisection(problem: AssignmentProblem, mu: float = 1.0, time_limit_s: float = 30.0,
                  backend: str = "SCIP") -> AssignmentResult:
    """Algorithm 1 with the MILP oracle; on timeout, the greedy or best probe solution with the bracket's bound.

    Integer costs only (the bracket moves in whole timesteps).
    """
    began = time.perf_counter()
    if not is_integral(problem):
        raise ValueError("the MILP bisection needs integer costs")
    require_reachable(problem)
    deadline = began + time_limit_s
    best = greedy_assign(problem).routes
    low = int(max(reach_bound(problem), omega_bound(problem)))
    high = int(evaluate(problem, best)[0])
    probes = []
    while (high > low if mu == 1.0 else high > mu * low) and time.perf_counter() < deadline:
        cap = (low + high) // 2
        outcome, routes = _probe(problem, cap, deadline - time.perf_counter(), backend)
        probes.append((cap, outcome))
        if outcome == "feasible":
            if evaluate(problem, routes) < evaluate(problem, best):
                best = routes
            high = int(evaluate(problem, best)[0])
        elif outcome == "infeasible":
            low = cap + 1
        else:
            break
    return make_result(problem, best, low, time.perf_counter() - began, f"mip-{backend.lower()}", probes=probes)
