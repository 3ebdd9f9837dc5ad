"""Algorithm 1 at fleet scale: each probe "least sum of costs, every route <= p" solved by PyVRP.

A probe is a multi-depot open VRP with a per-route distance limit, which PyVRP
(iterated local search in C++) models directly:

- locations: every robot's start, one shared end, then the tasks;
- one vehicle type per robot, starting at its own depot, ending at the shared
  end, ``max_distance = p``;
- one distance profile per distinct task-to-task block: robot i's row of its
  start holds row 0 of robot i's own matrix, so robots with different graphs,
  speeds or radii keep their own costs exactly, and robots whose task-to-task
  costs coincide (one map, one speed) share a profile instead of holding a
  copy each (100 robots × 401² entries would be 130 MB per copy set);
- arcs into the shared end cost 0 (open routes); arcs out of another robot's
  start, back into a start, or impossible (inf) cost ``_FORBIDDEN``.

The data are built once from numpy matrices; a probe only swaps the vehicle
types (``ProblemData.replace``). Each probe is warm-started from the best
routes so far (infeasible under the tighter cap; PyVRP's penalties repair them).

PyVRP cannot prove anything: a probe that finds no routes under p is not a
proof that J* > p. So the bisection keeps two lower ends, the proven bound
(from bounds.py, never raised here) and a heuristic one (the last cap that
failed), and bisects between the heuristic one and the best makespan; once
they meet, it keeps probing just below the best makespan with longer runs
until the deadline. The answer is anytime: the best feasible routes at any
moment, with the bound proven by the caller.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import numpy as np
import pyvrp
from pyvrp import Client, Depot, Location, ProblemData, Route, Solution, VehicleType

from .problem import AssignmentProblem, Routes, evaluate, scaled_integers, task_block_groups

# Stands for "no such arc": large enough that a route using it always exceeds any cap, small enough that
# PyVRP's sums over a few hundred arcs stay far from int64 overflow.
_FORBIDDEN = 10**9
# Seconds of a probe that may pass without a better feasible solution before it stops early (the
# probe's answer is the routes, not a proof, so a stalled search is better spent on the next cap).
_STALL_SHARE = 0.35
SEED = 1
_INFEASIBLE = np.iinfo(np.int64).max


@dataclass(frozen=True)
class VrpProbeStats:
    cap: float
    seconds: float
    found: bool
    makespan: float


class VrpModel:
    """The problem as PyVRP data with every route's distance limit left open; probes tighten it."""

    def __init__(self, problem: AssignmentProblem, scale: int) -> None:
        self.problem = problem
        self.scale = scale
        n, m = problem.n_robots, problem.n_tasks
        self.n, self.m = n, m
        size = n + 1 + m
        self.profile_of = [0] * n
        matrices: list[np.ndarray] = []
        for profile, robots in enumerate(task_block_groups(problem)):
            matrix = np.full((size, size), _FORBIDDEN, dtype=np.int64)
            matrix[n + 1:, n + 1:] = scaled_integers(problem.costs[robots[0]][1:, 1:], scale, _FORBIDDEN)
            matrix[:, n] = 0                          # into the shared end: open routes
            for i in robots:
                matrix[i, n + 1:] = scaled_integers(problem.costs[i][0, 1:], scale, _FORBIDDEN)
                self.profile_of[i] = profile
            matrices.append(matrix)
        for matrix in matrices:
            np.fill_diagonal(matrix, 0)
        locations = [Location(0, 0) for _ in range(size)]
        depots = [Depot(i) for i in range(n + 1)]
        clients = [Client(n + 1 + k) for k in range(m)]
        durations = [np.zeros((size, size), dtype=np.int64) for _ in matrices]
        self.data = ProblemData(locations, clients, depots, self._vehicle_types(None), matrices, durations)

    def _vehicle_types(self, cap: int | None) -> list[VehicleType]:
        limit = {} if cap is None else {"max_distance": int(cap)}
        return [VehicleType(1, start_depot=i, end_depot=self.n, profile=self.profile_of[i], **limit)
                for i in range(self.n)]

    def at(self, cap: int) -> ProblemData:
        """The data with every route's distance (scaled units) limited to ``cap``."""
        return self.data.replace(vehicle_types=self._vehicle_types(cap))

    def solution(self, data: ProblemData, routes: Routes) -> Solution:
        return Solution(data, [Route(data, [t - 1 for t in r], i) for i, r in enumerate(routes) if r])

    def routes(self, solution: Solution) -> Routes:
        out: list[tuple[int, ...]] = [()] * self.n
        for route in solution.routes():
            out[route.vehicle_type()] = tuple(a.idx + 1 for a in route if a.is_client())
        return tuple(out)

    def probe(self, cap: int, start: Routes, seconds: float, iterations: int | None = None) -> Routes | None:
        """Routes with every route <= cap (scaled) found within ``seconds`` (and ``iterations`` of
        PyVRP's search, if given: a budget no machine's load changes), least sum first; None if none."""
        data = self.at(cap)
        with warnings.catch_warnings():
            # Probes below J* have no feasible routes by design; PyVRP warns when its penalties max out.
            warnings.simplefilter("ignore", pyvrp.exceptions.PenaltyBoundWarning)
            result = pyvrp.solve(data, stop=_Stall(seconds, iterations), seed=SEED, collect_stats=False,
                                 initial_solution=self.solution(data, start))
        return self.routes(result.best) if result.best.is_feasible() else None


class _Stall:
    """PyVRP stopping criterion: ``seconds`` in all (or ``iterations``, PyVRP calling it once an
    iteration), or early once a feasible best has stalled a while."""

    def __init__(self, seconds: float, iterations: int | None = None) -> None:
        self.iterations_left = math.inf if iterations is None else iterations
        self.began = time.perf_counter()
        self.deadline = self.began + seconds
        self.patience = _STALL_SHARE * seconds
        self.best = math.inf
        self.since = self.began

    def __call__(self, best_cost: float) -> bool:
        now = time.perf_counter()
        self.iterations_left -= 1
        if best_cost < self.best:
            self.best, self.since = best_cost, now
        # PyVRP reports an infeasible best as the largest int64: only a feasible best can stall.
        stalled = self.best < _INFEASIBLE and now - self.since > self.patience
        return now >= self.deadline or stalled or self.iterations_left <= 0


def vrp_bisection(problem: AssignmentProblem, scale: int, proven: float, incumbent: Routes, mu: float,
                  deadline: float) -> tuple[Routes, list[VrpProbeStats]]:
    """Algorithm 1's bisection with PyVRP probes, until the deadline or high <= μ · proven.

    ``proven``: a proven lower bound (cost units); ``incumbent``: feasible routes.
    Returns the best routes found (by makespan, then sum) and one record per probe.
    """
    model = VrpModel(problem, scale)
    best = incumbent
    high = _scaled_makespan(problem, best, scale)
    low = int(math.ceil(proven * scale - 1e-9))
    floor = low                       # heuristic: caps below it failed (no proof)
    probes: list[VrpProbeStats] = []
    stuck = 0                         # failed probes just below the best makespan
    while True:
        left = deadline - time.perf_counter()
        if high <= (low if mu == 1.0 else mu * low) or left <= 0.02:
            break
        # With μ > 1 any makespan <= μ·low ends the search, so no probe goes below that target: a cap
        # under it is harder and proves nothing more. Otherwise μ > 1 probes exactly as μ = 1 does, so
        # it never ends worse (it only stops sooner, once proven within μ). It used to go straight to
        # the target when the target was the floor (μ·low < low + 1, as for μ = 1.05 and low < 20) and
        # spend the whole budget on that one cap, which lies below J* when the bound is not tight:
        # 100 × 400 ended at the greedy makespan, 2× μ = 1's (docs/assignment.md).
        target = math.floor(mu * low + 1e-9) if mu > 1.0 else -1
        if high - floor <= 1:
            cap = high - 1
            seconds = left if stuck else min(left, max(0.1, left / 3))
        else:
            cap = max((floor + high) // 2, target)
            seconds = min(left, max(0.05, left / (2 + math.log2(max(2, high - floor)))))
        began = time.perf_counter()
        found = model.probe(cap, best, seconds)
        spent = time.perf_counter() - began
        if found is not None and evaluate(problem, found) < evaluate(problem, best):
            best = found
        makespan = _scaled_makespan(problem, found, scale) if found is not None else math.inf
        probes.append(VrpProbeStats(cap / scale, round(spent, 3), found is not None, makespan / scale))
        if found is not None and makespan <= cap:
            high = min(high, makespan)
            stuck = 0
        else:
            floor = max(floor, cap)
            stuck += high - floor <= 1
    return best, probes


def _scaled_makespan(problem: AssignmentProblem, routes: Routes, scale: int) -> int:
    return int(round(evaluate(problem, routes)[0] * scale))
