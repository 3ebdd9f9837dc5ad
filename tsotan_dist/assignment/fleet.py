"""``solve`` at fleet scale (more tasks than set partitioning can enumerate): bounds, then PyVRP probes.

Steps, all inside the caller's wall-clock budget:
1. the reach bound (one reach pass per robot, shared with the reachability
   check), ω and the caller's ``lower``;
2. an incumbent: greedy, or the caller's ``hint`` if better;
3. Algorithm 1's bisection with PyVRP probes (vrp.py) for 40 % of the budget,
4. the walk-LP bound (route_lp.py; integer-scalable costs) for at most 25 %,
5. probes again for the rest, stopping early once makespan <= μ · bound.
Nothing here is slower than linear in the matrices outside PyVRP and the LP,
so the budget holds at 100 robots × 400 tasks (docs/assignment.md).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Sequence

import numpy as np

from .bounds import omega_bound, reach_bound
from .greedy import greedy_routes
from .oracle_cpsat import cost_scale
from .route_lp import route_lp_bound
from .routing import routing_routes
from .problem import AssignmentProblem, AssignmentResult, evaluate, is_proven, make_result
from .vrp import vrp_bisection

# Shares of the budget: probes until FIRST_PROBES_SHARE, then the route-LP bound for at most
# BOUND_SHARE, then probes again with the better bound (μ > 1 may stop them early).
FIRST_PROBES_SHARE = 0.4
BOUND_SHARE = 0.25
# Seconds kept back at the end for building the result (check_routes, evaluate).
_RESULT_RESERVE_S = 0.01


def fleet_solve(problem: AssignmentProblem, mu: float, time_limit_s: float, lower: float | None,
                hint: Sequence[Sequence[int]] | None, began: float, method: str) -> AssignmentResult:
    """See ``solve``; ``began`` is when the caller's budget started."""
    deadline = began + time_limit_s
    reach = problem.reach
    blocked = [k for k in range(1, problem.n_tasks + 1) if not np.isfinite(reach[:, k]).any()]
    if blocked:
        raise ValueError(f"task(s) {', '.join(map(str, blocked))} cannot be reached by any of the "
                         f"{problem.n_robots} robots")
    scale, exact = cost_scale(problem)
    reach_value = reach_bound(problem, reach)
    bound = max(reach_value, omega_bound(problem), float(lower) if lower is not None else 0.0)
    stats: dict = {"reach_bound": reach_value}
    routes = _incumbent(problem, hint, max(0.01, 0.2 * (deadline - time.perf_counter())))
    makespan = evaluate(problem, routes)[0]
    stats["greedy_makespan"] = makespan

    def within() -> bool:
        return is_proven(makespan, bound) or (mu > 1.0 and makespan <= mu * bound * (1 + 1e-12))

    probes: list = []
    if not within():
        # Probes first: the bound's bisection needs a good makespan to start from.
        routes, found = vrp_bisection(problem, scale, bound, routes, mu, began + FIRST_PROBES_SHARE * time_limit_s)
        probes += found
        makespan = evaluate(problem, routes)[0]
    if not within() and exact:
        lp = route_lp_bound(problem, scale, bound, makespan, min(deadline, time.perf_counter() +
                                                                  BOUND_SHARE * time_limit_s),
                            enough=makespan / mu, seed_routes=routes)
        stats["route_lp_bound"] = lp
        bound = max(bound, lp)
    if not within():
        routes, found = vrp_bisection(problem, scale, bound, routes, mu, deadline - _RESULT_RESERVE_S)
        probes += found
    stats["vrp_probes"] = [(p.cap, p.seconds, p.makespan) for p in probes]
    result = make_result(problem, routes, bound, time.perf_counter() - began, method, **stats)
    # No probe proves the least sum, which μ = 1 also promises: then the answer is not called optimal.
    return dataclasses.replace(result, optimal=result.optimal and mu > 1.0)


def _incumbent(problem: AssignmentProblem, hint: Sequence[Sequence[int]] | None, seconds: float):
    candidates = []
    try:
        candidates.append(tuple(tuple(r) for r in greedy_routes(problem)))
    except ValueError:
        pass     # impossible arcs can strand greedy appends although an assignment exists
    if hint is not None:
        candidates.append(problem.check_routes(hint))
    candidates = [r for r in candidates if math.isfinite(evaluate(problem, r)[0])]
    if not candidates:
        # Greedy stranded by impossible arcs: let routing look for any assignment.
        found = routing_routes(problem, seconds)
        if found is None or not math.isfinite(evaluate(problem, found)[0]):
            raise RuntimeError("no feasible assignment found within the time limit")
        candidates.append(found)
    return min(candidates, key=lambda r: evaluate(problem, r))
