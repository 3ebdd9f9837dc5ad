"""``solve``: μ-bounded complete task assignment (the paper's Algorithm 1, or the direct min-max oracle).

Order of work, each step only when the previous ones leave the gap open:
1. bounds: reach, ω and the caller's ``lower``; an upper bound from greedy plus
   min-max local search (and the caller's ``hint``);
2. stop if makespan <= μ · bound already;
3. (oracle ``set-partitioning``, the default) enumerate every robot's short
   routes, raise the bound with the set-partitioning LP and run Algorithm 1
   on the set-partitioning model (set_partitioning.py); this settles most
   solves up to M ≈ 30. What it leaves open (too many routes, time) goes on
   with its bound and routes:
4. the pruned arc-flow LP bound with connectivity cuts (bounds.lp_bound),
   unless the set-partitioning LP, which implies it, ran to the end; before
   routing for μ > 1 (a loose μ is often settled by it), after for μ = 1;
5. OR-Tools routing (M > 15; a better cap prunes more, and may close the gap);
6. the exact oracle on the CP-SAT circuit model pruned at the best makespan.
The best feasible assignment is kept throughout, so a timeout still returns
it with the bound proven so far.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Sequence

import numpy as np

from ..shared_block import select
from .bisection import bisection
from .bounds import lp_bound, omega_bound, reach_bound
from .fleet import fleet_solve
from .greedy import greedy_assign, require_reachable
from .local_search import improve
from .minmax import minmax
from .oracle_cpsat import scale_costs
from .problem import AssignmentProblem, AssignmentResult, Routes, evaluate, is_proven, make_result
from .routing import routing_routes
from .set_partitioning import set_partitioning

ORACLES = {"minmax": minmax, "bisection": bisection}
SET_PARTITIONING = "set-partitioning"
FLEET = "pyvrp"
# Above this many tasks ``auto`` uses the fleet-scale engine (fleet.py: PyVRP probes): set partitioning
# proved optima up to M = 30 and most at M = 40 (6 robots), but its enumeration and the circuit model
# stop scaling past that (docs/assignment.md, "Choosing the engine").
FLEET_ABOVE_TASKS = 40
# Picked by scripts/bench_assignment.py (docs/assignment.md): set partitioning proved every M = 20 and
# M = 30 instance there; where it cannot settle a solve it hands over to the circuit-model bisection,
# which was faster than minmax at M = 20, with the same guarantee.
AUTO_ORACLE = SET_PARTITIONING
CIRCUIT_FALLBACK = "bisection"
# Share of the budget the set-partitioning stage may use before the circuit model takes over, and of
# it, the LP search's.
SET_PARTITIONING_SHARE = 0.7
SET_PARTITIONING_LP_SHARE = 0.3
# Up to this many tasks CP-SAT is done in milliseconds and routing would only cost time.
ROUTING_MIN_TASKS = 15
LP_FULL_TASKS = 25


def _within(makespan: float, lower: float, mu: float) -> bool:
    return is_proven(makespan, lower) or (mu > 1.0 and makespan <= mu * lower * (1 + 1e-12))


def upper_bound_routes(problem: AssignmentProblem, time_limit_s: float, hint: Sequence[Sequence[int]] | None = None,
                       rng: np.random.Generator | None = None) -> Routes:
    """The best of greedy, the caller's hint and a random-order start, each polished by local search.

    Routing (routing.py) is tried later, only when these leave the gap open.
    """
    starts = []
    try:
        starts.append(greedy_assign(problem).routes)
    except ValueError:
        pass    # with impossible arcs, appending can get stuck although an assignment exists
    if hint is not None:
        starts.append(problem.check_routes(hint))
    if rng is not None:
        order = rng.permutation(np.arange(1, problem.n_tasks + 1))
        reordered = AssignmentProblem(tuple(select(problem.costs, [0, *order])),
                                      problem.idle_cost)
        try:
            starts.append(tuple(tuple(int(order[t - 1]) for t in r) for r in greedy_assign(reordered).routes))
        except ValueError:
            pass
    share = time_limit_s / max(1, len(starts))
    polished = [improve(problem, r, share) for r in starts if math.isfinite(evaluate(problem, r)[0])]
    return min(polished, key=lambda r: evaluate(problem, r)) if polished else None


def solve(problem: AssignmentProblem, mu: float = 1.0, time_limit_s: float = 10.0, lower: float | None = None,
          upper: float | None = None, oracle: str = "auto", rng: np.random.Generator | None = None,
          hint: Sequence[Sequence[int]] | None = None) -> AssignmentResult:
    """An assignment with makespan <= μ · J* if it returns within ``time_limit_s`` with ``optimal`` or gap <= μ-1.

    ``lower``: a proven lower bound the caller knows (e.g. the policy's Ω).
    ``upper``: the makespan of an assignment the caller knows exists (e.g. O);
    the model is pruned at it. ``hint``: routes to warm-start from. ``rng``:
    one extra, seeded random-order start for the upper bound. On timeout the
    best assignment found is returned with ``optimal=False`` and the bound
    proven so far (makespan <= lower_bound · (1 + gap)). Costs must be
    integers for exact CP-SAT bounds; other costs are scaled (oracle_cpsat).
    Raises ValueError if some task is unreachable by every robot.
    """
    began = time.perf_counter()
    if not (isinstance(mu, (int, float)) and math.isfinite(mu) and mu >= 1.0):
        raise ValueError(f"mu must be a number >= 1, got {mu!r}")
    if not (time_limit_s >= 0):
        raise ValueError(f"time limit must be >= 0, got {time_limit_s!r}")
    name = AUTO_ORACLE if oracle == "auto" else oracle
    if name not in (SET_PARTITIONING, FLEET, *ORACLES):
        raise ValueError(f"unknown oracle {oracle!r}: choose auto, {SET_PARTITIONING}, {FLEET}, "
                         f"{', '.join(ORACLES)}")
    if problem.n_tasks and (name == FLEET or (oracle == "auto" and problem.n_tasks > FLEET_ABOVE_TASKS)):
        return fleet_solve(problem, mu, time_limit_s, lower, hint, began, FLEET)
    circuit = CIRCUIT_FALLBACK if name in (SET_PARTITIONING, FLEET) else name
    require_reachable(problem)
    deadline = began + time_limit_s
    stats: dict = {}
    bound = max(reach_bound(problem), omega_bound(problem), float(lower) if lower is not None else 0.0)
    stats["reach_bound"] = reach_bound(problem)
    if problem.n_tasks == 0:
        routes = tuple(() for _ in problem.costs)
        return make_result(problem, routes, evaluate(problem, routes)[0], time.perf_counter() - began, name, **stats)
    if problem.n_tasks == 1:
        return _one_task(problem, began, name, stats)
    routes = upper_bound_routes(problem, min(0.2, 0.05 * time_limit_s), hint, rng)
    if routes is None:
        return _without_incumbent(problem, bound, mu, deadline, circuit, began, stats)
    makespan = evaluate(problem, routes)[0]
    stats["local_search_makespan"] = makespan

    def finish(best: Routes, proven: float, min_sum: bool = True) -> AssignmentResult:
        result = make_result(problem, best, proven, time.perf_counter() - began, name, **stats)
        # μ = 1 promises the least sum among makespan-optimal assignments; only the exact oracle proves it.
        optimal = result.optimal and (mu > 1.0 or min_sum)
        return AssignmentResult(result.routes, result.makespan, result.sum_of_costs, result.lower_bound,
                                optimal, result.runtime_s, result.method, result.stats)

    def within() -> bool:
        return mu > 1.0 and _within(makespan, bound, mu)

    def raise_lp_bound() -> float:
        # For μ > 1 the LP need only reach makespan / μ. Measured: below ~25 tasks CP-SAT's own bound
        # closes the gap, so the LP gets only a glance there.
        lp_s = min(1.5, 0.15 * time_limit_s) if problem.n_tasks >= LP_FULL_TASKS else min(0.3, 0.05 * time_limit_s)
        lp_s = min(lp_s, max(0.0, deadline - time.perf_counter()))
        return lp_bound(problem, bound, makespan, time_limit_s=lp_s, enough=makespan / mu if mu > 1.0 else None)

    if within():
        return finish(routes, bound)
    cap = makespan if upper is None else min(makespan, float(upper))
    scaled = scale_costs(problem)
    strong_lp = False
    if name == SET_PARTITIONING:
        outcome = set_partitioning(problem, scaled, bound, routes, cap, mu,
                                   began + SET_PARTITIONING_SHARE * time_limit_s,
                                   lp_deadline=began + SET_PARTITIONING_LP_SHARE * time_limit_s)
        if outcome is not None:
            stats.update(outcome.stats)
            routes, bound = outcome.routes, max(bound, outcome.lower_bound)
            makespan = evaluate(problem, routes)[0]
            if outcome.stats["settled"]:
                return finish(routes, bound, outcome.min_sum)
            # The set-partitioning LP implies the arc-flow LP (a mix of routes is an arc flow).
            strong_lp = outcome.stats["sp_lp_complete"]
    # Two guided-local-search runs, from our routes and from scratch: they often end far apart.
    # CP-SAT rarely improves routes from M ≈ 30 on, so routing gets more time as M grows.
    # Below LP_FULL_TASKS the bisection probes find good routes themselves (measured), so routing gets less.
    per_task = 0.05 if problem.n_tasks >= LP_FULL_TASKS else 0.015
    routing_wanted = min(0.3 * time_limit_s, per_task * problem.n_tasks) if problem.n_tasks > ROUTING_MIN_TASKS else 0.0
    lp_first = False
    if mu > 1.0 and not strong_lp:
        # A loose μ is often settled by the LP alone, before paying for routing; but only when what is
        # left leaves routing its share after the LP. Otherwise the LP comes after routing, as for μ = 1:
        # at 6 × 30 with 1 s the LP first left routing nothing (44 where μ = 1 found 36).
        lp_wanted = min(1.5, 0.15 * time_limit_s) if problem.n_tasks >= LP_FULL_TASKS else min(0.3, 0.05 * time_limit_s)
        lp_first = deadline - time.perf_counter() >= lp_wanted + routing_wanted
    if lp_first:
        bound = stats["lp_bound"] = raise_lp_bound()
        if within():
            return finish(routes, bound)
    if problem.n_tasks > ROUTING_MIN_TASKS and not is_proven(makespan, bound) and time.perf_counter() < deadline:
        routing_s = min(routing_wanted, deadline - time.perf_counter())
        for start, share in ((routes, routing_s / 3), (None, 2 * routing_s / 3)):
            improved = routing_routes(problem, share, start=start)
            if improved is not None and evaluate(problem, improved) < evaluate(problem, routes):
                routes = improved
        makespan = evaluate(problem, routes)[0]
        stats["routing_makespan"] = makespan
        if within():
            return finish(routes, bound)
    if not lp_first and not strong_lp and not is_proven(makespan, bound) and time.perf_counter() < deadline:
        bound = stats["lp_bound"] = raise_lp_bound()
        if within():
            return finish(routes, bound)
    if time.perf_counter() >= deadline:
        return finish(routes, bound, min_sum=False)
    cap = min(cap, makespan)
    outcome = ORACLES[circuit](problem, scaled, bound, routes, cap, mu, deadline)
    stats.update(outcome.stats)
    return finish(outcome.routes, max(bound, outcome.lower_bound), outcome.min_sum)


def _one_task(problem: AssignmentProblem, began: float, name: str, stats: dict) -> AssignmentResult:
    """One task (a partial reassignment's usual window): every assignment tried, the best by (makespan,
    sum, robot) is optimal and has the least sum, proven by the enumeration itself."""
    idle = np.array(problem.idle_cost)
    reach = np.array([m[0, 1] for m in problem.costs])
    # Robot i takes the task: it finishes at reach[i], every other robot at its idle cost.
    top = np.sort(idle)[::-1]
    others = np.where(idle == top[0], top[1] if len(top) > 1 else 0.0, top[0])
    makespan = np.maximum(reach, others)
    best = min((i for i in range(problem.n_robots) if np.isfinite(reach[i])), key=lambda i: (makespan[i], reach[i], i))
    routes = tuple((1,) if i == best else () for i in range(problem.n_robots))
    result = make_result(problem, routes, evaluate(problem, routes)[0], time.perf_counter() - began, name, **stats)
    return dataclasses.replace(result, optimal=True)


def _without_incumbent(problem, bound, mu, deadline, name, began, stats) -> AssignmentResult:
    """No heuristic found a feasible assignment (impossible arcs): let the exact oracle search for one."""
    routes = routing_routes(problem, max(0.01, min(1.0, 0.1 * (deadline - time.perf_counter()))))
    if routes is not None and not math.isfinite(evaluate(problem, routes)[0]):
        routes = None
    outcome = ORACLES[name](problem, scale_costs(problem), bound, routes, math.inf, mu, deadline)
    if outcome.routes is None:
        if outcome.stats.get("infeasible"):
            raise ValueError("no assignment serves every task: some tasks cannot be chained on any robot's route")
        raise RuntimeError("no feasible assignment found within the time limit")
    stats.update(outcome.stats)
    result = make_result(problem, outcome.routes, max(bound, outcome.lower_bound), time.perf_counter() - began,
                         name, **stats)
    optimal = result.optimal and (mu > 1.0 or outcome.min_sum)
    return AssignmentResult(result.routes, result.makespan, result.sum_of_costs, result.lower_bound, optimal,
                            result.runtime_s, result.method, result.stats)
