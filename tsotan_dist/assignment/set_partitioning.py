"""Set partitioning over enumerated routes: an exact probe and a strong LP bound when routes are short.

An assignment of makespan <= p gives every robot one task set whose cheapest
open route from its start costs <= p, or no task at all if its idle cost is
<= p. Near J* a robot has few such sets (50×50 random 20 %, 6 robots, M = 30:
10^2–10^4 per robot at p = J*), and all of them come out of a Held–Karp DP over
(tasks visited, last task) that keeps only prefixes costing <= p: every
prefix of a route costing <= p costs <= p itself (costs are >= 0), and of the
prefixes with the same tasks and the same last task only the cheapest can
end a cheapest route. With every set in hand:

- Algorithm 1's probe, "least sum of costs with every route <= p", is a set
  partitioning problem: one column per (robot, set) costing the set's cheapest
  route, every task in exactly one chosen column, every robot one column or
  idle. CP-SAT solves it exactly; INFEASIBLE proves J* > p.
- Its LP relaxation proves J* > p whenever it is infeasible, and is far
  tighter than the arc-flow LP (bounds.py): a fractional solution may only mix
  whole routes that each fit under p. Infeasibility is not taken from the LP
  solver's status but certified here by a dual vector. The phase-1 LP is
  "min Σ_k s_k + Σ_i t_i s.t. Σ_{S∋k} x_S + s_k = 1 per task and
  Σ_{S of i} x_S + t_i = 1 per robot", where t_i costs 0 (it is the idle
  route) if robot i may idle and 1 otherwise. For any π with π_k <= 1,
  σ_i = min(cost of t_i, −max_{S of i} π(S)) is dual feasible, so Σ π + Σ σ is
  at most the LP's minimum (weak duality); above zero, not even a fractional
  assignment exists.

Costs are the oracle's scaled integers (oracle_cpsat.ScaledCosts, exact
scalings only). When a cap leaves too many prefixes (a cap far above J*,
or long routes: few robots, many tasks), ``RoutePool.at`` returns None and the
caller falls back to the circuit model.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import Bounds, LinearConstraint, linprog, milp
from scipy.sparse import csc_matrix, hstack, identity, vstack

from .minmax import OracleOutcome
from .oracle_cpsat import ScaledCosts
from .problem import AssignmentProblem, Routes, evaluate

# Bit masks are int64: tasks 1..62.
MAX_TASKS = 62
# DP states for all robots together, and columns in one probe: beyond these, listing and solving cost
# more than the circuit model gains (measured on M = 30..40, docs/assignment.md).
MAX_PREFIXES = 300_000
MAX_COLUMNS = 100_000
# Probes with more columns first try price and branch on the columns of least reduced cost.
RESTRICT_ABOVE = 10_000
RESTRICTED_COLUMNS = 3_000
_CERTIFICATE_MARGIN = 1e-6
_CHUNK = 50_000
_CANDIDATE_FACTOR = 4
# Column generation: columns per robot in the first restricted LP, and added per robot per round.
_FIRST_COLUMNS = 50
_COLUMNS_PER_ROUND = 30


@dataclass(frozen=True)
class RouteSets:
    """Every task set one robot can serve with an open route costing <= ``cap``, cheapest first.

    ``masks[j]``: bit t-1 set for task t; ``costs[j]``: the set's cheapest route.
    ``end[j]`` indexes the DP state that ends that route; ``last`` and ``parent``
    are the DP states' last task and predecessor state (-1 at the start).
    """

    cap: float
    masks: np.ndarray
    costs: np.ndarray
    end: np.ndarray
    last: np.ndarray
    parent: np.ndarray

    def count(self, cap: float) -> int:
        """How many sets have a route costing <= cap (<= self.cap)."""
        return int(np.searchsorted(self.costs, cap, side="right"))

    def route(self, j: int) -> tuple[int, ...]:
        tasks, state = [], int(self.end[j])
        while state >= 0:
            tasks.append(int(self.last[state]) + 1)
            state = int(self.parent[state])
        return tuple(reversed(tasks))


def enumerate_route_sets(matrix: np.ndarray, cap: float, max_prefixes: int,
                         deadline: float = math.inf) -> RouteSets | None:
    """All sets of ``matrix``'s robot with a route costing <= cap; None beyond ``max_prefixes`` DP states.

    Also None once ``deadline`` (perf_counter) passes: a level at M = 40 can take 0.1 s.
    """
    m = matrix.shape[0] - 1
    bits = np.left_shift(np.int64(1), np.arange(m, dtype=np.int64))
    start = np.flatnonzero(matrix[0, 1:] <= cap)
    masks, last, cost = [bits[start]], [start], [matrix[0, start + 1].astype(float)]
    parent = [np.full(len(start), -1, dtype=np.int64)]
    offset, total = 0, len(start)
    frontier = (masks[0], last[0], cost[0])
    while len(frontier[0]):
        if total > max_prefixes or time.perf_counter() > deadline:
            return None
        grown, candidates = [], 0
        for i in range(0, len(frontier[0]), _CHUNK):
            grown.append(_extend(matrix, bits, cap, *(a[i:i + _CHUNK] for a in frontier), offset + i))
            candidates += len(grown[-1][0])
            # Before the (set, last) merge a level can be many times its final size: stop early.
            if total + candidates > _CANDIDATE_FACTOR * max_prefixes:
                return None
        new_mask, new_last, new_cost, new_parent = (np.concatenate(parts) for parts in zip(*grown))
        # Per (set, last task) only the cheapest prefix can start a cheapest route; ties: lowest parent.
        order = np.lexsort((new_parent, new_cost, new_last, new_mask))
        new_mask, new_last, new_cost, new_parent = (a[order] for a in (new_mask, new_last, new_cost, new_parent))
        keep = np.ones(len(order), dtype=bool)
        keep[1:] = (new_mask[1:] != new_mask[:-1]) | (new_last[1:] != new_last[:-1])
        offset += len(frontier[0])
        frontier = (new_mask[keep], new_last[keep], new_cost[keep])
        masks.append(frontier[0]), last.append(frontier[1]), cost.append(frontier[2])
        parent.append(new_parent[keep])
        total += len(frontier[0])
    all_mask, all_last, all_cost, all_parent = (np.concatenate(a) for a in (masks, last, cost, parent))
    # One column per set, its cheapest state; columns sorted by cost (then mask) so a cap is a prefix.
    order = np.lexsort((all_last, all_cost, all_mask))
    first = np.ones(len(order), dtype=bool)
    first[1:] = all_mask[order][1:] != all_mask[order][:-1]
    end = order[first]
    by_cost = np.lexsort((all_mask[end], all_cost[end]))
    end = end[by_cost]
    return RouteSets(float(cap), all_mask[end], all_cost[end], end, all_last, all_parent)


def _extend(matrix, bits, cap, masks, last, cost, first_index):
    step = cost[:, None] + matrix[last + 1, 1:]
    ok = (step <= cap) & ((masks[:, None] & bits[None, :]) == 0)
    rows, tasks = np.nonzero(ok)
    return masks[rows] | bits[tasks], tasks, step[rows, tasks], rows + first_index


class RoutePool:
    """Every robot's route sets, enumerated once at the highest cap asked for so far."""

    def __init__(self, scaled: ScaledCosts, max_prefixes: int | None = None) -> None:
        self.matrices = [np.array([[math.inf if v is None else v for v in row] for row in m], dtype=float)
                         for m in scaled.matrices]
        self.idle = scaled.idle
        self.n_tasks = self.matrices[0].shape[0] - 1
        self.max_prefixes = MAX_PREFIXES if max_prefixes is None else max_prefixes
        self.sets: list[RouteSets] | None = None
        self.too_many_above = math.inf

    def at(self, cap: int, deadline: float = math.inf) -> list[RouteSets] | None:
        """The route sets of every robot enumerated at >= cap; None if that is more than the limit allows
        (remembered) or the deadline passes first (not remembered: a later call may have the time)."""
        if cap >= self.too_many_above:
            return None
        if self.sets is not None and self.sets[0].cap >= cap:
            return self.sets
        sets, budget = [], self.max_prefixes
        for matrix in self.matrices:
            found = enumerate_route_sets(matrix, cap, budget, deadline)
            if found is None:
                if time.perf_counter() <= deadline:
                    self.too_many_above = cap
                return None
            budget -= len(found.last)
            sets.append(found)
        self.sets = sets
        return sets

    def may_idle(self, cap: int) -> np.ndarray:
        """Which robots may take no task under cap: their idle cost (earlier work) fits."""
        return np.array([v <= cap for v in self.idle])

    def stranded(self, cap: int, counts: list[int]) -> bool:
        """Some robot can neither idle nor take any route under cap: then J* > cap."""
        return any(c == 0 and not idle for c, idle in zip(counts, self.may_idle(cap)))

    def columns(self, cap: int, deadline: float = math.inf) -> list[int] | None:
        """Per robot, how many of its sets fit under cap; None when they cannot all be listed (in time)."""
        sets = self.at(cap, deadline)
        return None if sets is None else [s.count(cap) for s in sets]

    def incidence(self, cap: int) -> tuple[csc_matrix, np.ndarray, list[int]]:
        """Tasks × columns 0/1 matrix of the sets under cap, each column's robot, and per-robot counts."""
        counts = self.columns(cap)
        masks = np.concatenate([s.masks[:c] for s, c in zip(self.sets, counts)])
        owner = np.repeat(np.arange(len(counts)), counts)
        cols, tasks = np.nonzero((masks[:, None] >> np.arange(self.n_tasks, dtype=np.int64)) & 1)
        matrix = csc_matrix((np.ones(len(cols)), (tasks, cols)), shape=(self.n_tasks, len(masks)))
        return matrix, owner, counts


def lp_refutes(pool: RoutePool, cap: int, deadline: float = math.inf) -> bool | None:
    """True: certified that no assignment, not even a fractional one, has every route <= cap.

    False: the LP is feasible. None: too many routes to list, or out of time.
    Column generation: the restricted LP starts from each robot's cheapest
    columns; every round prices all listed columns at once (one sparse
    product) against its duals and either certifies infeasibility, finds the
    restricted LP feasible (so the whole LP is), or adds the columns that
    violate its duals.
    """
    counts = pool.columns(cap, deadline)
    if counts is None:
        return None
    if pool.stranded(cap, counts):
        return True
    may_idle = pool.may_idle(cap)
    tasks, owner, counts = pool.incidence(cap)
    n = len(counts)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    has_columns = np.array(counts) > 0
    active = np.zeros(tasks.shape[1], dtype=bool)
    for first, count in zip(starts, counts):
        active[first:first + min(count, _FIRST_COLUMNS)] = True
    while time.perf_counter() < deadline:
        chosen = np.flatnonzero(active)
        duals = phase1_duals(tasks[:, chosen], owner[chosen], n, may_idle, deadline)
        if duals is None:
            return None
        if duals is True:
            return False
        prizes, robot_duals = duals
        column_prize = tasks.T @ prizes
        best = np.full(n, -math.inf)
        best[has_columns] = np.maximum.reduceat(column_prize, starts[has_columns])
        certificate = prizes.sum() + np.minimum(np.where(may_idle, 0.0, 1.0), -best).sum()
        if certificate > _CERTIFICATE_MARGIN:
            return True
        violation = column_prize + robot_duals[owner]
        violation[active] = -math.inf
        added = 0
        for first, count in zip(starts, counts):
            segment = violation[first:first + count]
            worst = np.argsort(-segment, kind="stable")[:_COLUMNS_PER_ROUND]
            worst = worst[segment[worst] > _CERTIFICATE_MARGIN]
            active[first + worst] = True
            added += len(worst)
        if not added:
            # Every column prices out within the margin, yet no certificate above it: too close to call.
            return False
    return None


def _robot_rows(owner: np.ndarray, n: int) -> csc_matrix:
    """Robots × columns 0/1 matrix: which robot each column belongs to."""
    return csc_matrix((np.ones(len(owner)), (owner, np.arange(len(owner)))), shape=(n, len(owner)))


def phase1_duals(tasks: csc_matrix, owner: np.ndarray, n: int, may_idle: np.ndarray, deadline: float):
    """Phase-1 LP over some columns: True if feasible, else (task duals, robot duals); None on time.

    Every row has an artificial variable of cost 1 (a robot that may idle has
    its idle variable instead, cost 0), so the LP is always feasible and its
    duals are at most 1 (at most 0 for idle-able robots).
    """
    m, k = tasks.shape
    robots = _robot_rows(owner, n)
    a_eq = hstack([vstack([tasks, robots]), identity(m + n, format="csc")], format="csc")
    objective = np.concatenate([np.zeros(k), np.ones(m), np.where(may_idle, 0.0, 1.0)])
    options = _time_limit(deadline - time.perf_counter())
    lp = linprog(objective, A_eq=a_eq, b_eq=np.ones(m + n), bounds=(0, None), method="highs", options=options)
    if lp.status != 0:
        return None
    if lp.fun <= _CERTIFICATE_MARGIN:
        return True
    return np.minimum(lp.eqlin.marginals[:m], 1.0), lp.eqlin.marginals[m:]


def probe(pool: RoutePool, cap: int, deadline: float, sum_gap: float = 0.0) -> tuple[str, Routes | None]:
    """The least-sum assignment with every route <= cap, as (status, routes or None).

    ``sum_gap``: stop once the sum is proven within this relative gap of the least.

    Status: OPTIMAL (least sum proven, within ``sum_gap``), FEASIBLE (time ran out), INFEASIBLE
    (J* > cap), UNKNOWN (time ran out with nothing), TOO_MANY_ROUTES. Solved by
    HiGHS's branch and bound: the LP relaxation is tight, and on four M = 30
    instances HiGHS (presolve off) proved these probes in 0.04–0.3 s where
    CP-SAT on the same model took 1.4 s to more than 20 s (linearization
    level 2; at its default level it settled one of five M = 30 solves in 10 s).
    """
    counts = pool.columns(cap, deadline)
    if counts is None and time.perf_counter() > deadline:
        return "UNKNOWN", None
    if counts is None or sum(counts) > MAX_COLUMNS:
        return "TOO_MANY_ROUTES", None
    tasks, owner, counts = pool.incidence(cap)
    n, m, k = len(counts), pool.n_tasks, tasks.shape[1]
    may_idle = pool.may_idle(cap)
    robots = _robot_rows(owner, n)
    costs = np.concatenate([s.costs[:c] for s, c in zip(pool.sets, counts)])
    # A robot with an idle cost <= cap may choose no column: its row is then "at most one".
    rows = vstack([tasks, robots], format="csc")
    lower = np.concatenate([np.ones(m), np.where(may_idle, 0.0, 1.0)])
    if np.any(np.asarray(tasks.sum(axis=1)).ravel() == 0) or pool.stranded(cap, counts):
        return "INFEASIBLE", None
    constraints = LinearConstraint(rows, lower, np.ones(m + n))
    if time.perf_counter() >= deadline:
        return "UNKNOWN", None
    guess = None
    if k > RESTRICT_ABOVE:
        guess, least = _restricted_guess(costs, tasks, robots, may_idle, constraints, deadline)
        if guess is not None and costs @ guess <= (1.0 + sum_gap) * least + 1e-9:
            return "OPTIMAL", _routes_of(pool, owner, guess)
    found = _milp(costs, constraints, deadline, sum_gap)
    if found.status == 2:
        return "INFEASIBLE", None
    if found.status == 0:
        return "OPTIMAL", _routes_of(pool, owner, found.x)
    candidates = [x for x in (found.x, guess) if x is not None]
    if not candidates:
        return "UNKNOWN", None
    return "FEASIBLE", _routes_of(pool, owner, min(candidates, key=lambda x: costs @ x))


def _milp(costs: np.ndarray, constraints: LinearConstraint, deadline: float, sum_gap: float = 0.0):
    # HiGHS's presolve finds nothing to remove here, took 2-3x as long as the solve without it (M = 30), and
    # ran 42 s past a 3 s limit on 80,000 columns (M = 40).
    options = {"mip_rel_gap": sum_gap, "presolve": False} | _time_limit(deadline - time.perf_counter())
    return milp(costs, constraints=constraints, integrality=np.ones(len(costs)), bounds=Bounds(0, 1),
                options=options)


def _restricted_guess(costs, tasks, robots, may_idle, constraints, deadline):
    """(a 0/1 solution or None, a lower bound on the least sum): price and branch for probes with many columns.

    The least-sum LP over every column gives the bound and reduced costs; the
    branch and bound then runs on only the columns of smallest reduced cost.
    Measured at M = 40 (80,000 columns): a solution in 0.15 s where the full
    branch and bound found none in 7 s.
    """
    busy = ~may_idle
    a_ub = vstack([robots, -robots[np.flatnonzero(busy)]], format="csc")
    b_ub = np.concatenate([np.ones(robots.shape[0]), -np.ones(int(busy.sum()))])
    remaining = deadline - time.perf_counter()
    options = _time_limit(remaining / 4)
    lp = linprog(costs, A_ub=a_ub, b_ub=b_ub, A_eq=tasks, b_eq=np.ones(tasks.shape[0]), bounds=(0, None),
                 method="highs", options=options)
    if lp.status != 0:
        return None, -math.inf
    reduced = costs - tasks.T @ lp.eqlin.marginals - a_ub.T @ lp.ineqlin.marginals
    keep = np.sort(np.argsort(reduced, kind="stable")[:RESTRICTED_COLUMNS])
    restricted = LinearConstraint(constraints.A[:, keep], constraints.lb, constraints.ub)
    remaining = deadline - time.perf_counter()
    found = _milp(costs[keep], restricted, time.perf_counter() + remaining / 3 if math.isfinite(remaining)
                  else math.inf)
    # Column costs are integers (exact scalings only), so the least sum is at least the LP's, rounded up.
    least = math.ceil(lp.fun - 1e-6 * max(1.0, abs(lp.fun)))
    if found.x is None:
        return None, least
    guess = np.zeros(len(costs))
    guess[keep] = np.round(found.x)
    return guess, least


def _time_limit(seconds: float) -> dict:
    """HiGHS's time-limit option: none when unlimited, else at least 10 ms.

    The floor keeps the option usable when a deadline has just passed.
    """
    return {"time_limit": max(0.01, seconds)} if math.isfinite(seconds) else {}


def _routes_of(pool: RoutePool, owner: np.ndarray, x: np.ndarray) -> Routes:
    routes = [()] * len(pool.sets)
    for j in np.flatnonzero(x > 0.5):
        robot = int(owner[j])
        routes[robot] = pool.sets[robot].route(int(j - np.searchsorted(owner, robot)))
    return tuple(routes)


def set_partitioning(problem: AssignmentProblem, scaled: ScaledCosts, lower: float, incumbent: Routes, cap: float,
                     mu: float, deadline: float, lp_deadline: float | None = None) -> OracleOutcome | None:
    """Algorithm 1 on the set-partitioning model, after raising ``lower`` with its LP; None if it does not apply.

    ``cap``: the caller knows an assignment of this makespan exists. The LP
    search stops at ``lp_deadline`` (default ``deadline``). In the outcome's
    stats, ``settled`` says whether the bracket closed (μ met, and for μ = 1
    the least sum proven) and ``sp_lp_complete`` whether the LP search ran to
    its end; if not settled (time, or too many routes under a probe's cap),
    the bound and routes are still valid starting points for the circuit model.
    """
    if not scaled.exact or not 0 < problem.n_tasks <= MAX_TASKS or incumbent is None:
        return None
    began = time.perf_counter()
    lp_deadline = deadline if lp_deadline is None else min(lp_deadline, deadline)
    pool = RoutePool(scaled)
    best = incumbent
    high = scaled.cap(evaluate(problem, best)[0])
    low = int(math.ceil(lower * scaled.scale - 1e-9))
    # The smallest cap whose LP is not refuted, by bisection (refuted at p means refuted below p too).
    # A cap with too many routes to list is skipped by searching below it. For μ > 1 the first LP is
    # the largest cap whose refutation already meets the guarantee, and the search ends once it is met.
    search_high, complete = min(high, scaled.cap(cap)), True
    first = int(math.ceil(high / mu - 1e-9)) - 1 if mu > 1.0 else None
    while low < search_high and not (mu > 1.0 and high <= mu * low):
        middle = first if first is not None and low <= first < search_high else (low + search_high) // 2
        first = None
        refuted = lp_refutes(pool, middle, lp_deadline)
        complete = complete and refuted is not None
        if refuted:
            low = middle + 1
        else:
            search_high = middle
        if time.perf_counter() >= lp_deadline:
            complete = complete and low >= search_high
            break
    stats: dict = {"sp_lp_bound": scaled.lower_to_cost(low), "sp_lp_complete": complete,
                   "sp_lp_s": round(time.perf_counter() - began, 4)}

    def done() -> bool:
        return high <= low if mu == 1.0 else high <= mu * low

    def next_cap() -> int:
        if done():
            return high     # μ = 1 and the least sum not yet proven
        if mu > 1.0:
            # Either the guarantee is met at once or low rises by a factor μ.
            return min(high, int(math.floor(mu * low + 1e-9)))
        # With integer costs the LP bound measured 0–2 below J*: probe upwards from it one unit at a time.
        return low if scaled.scale == 1 else (low + high) // 2

    min_sum, probes = False, []
    while time.perf_counter() < deadline and not (done() and (mu > 1.0 or min_sum)):
        probe_cap = next_cap()
        # μ > 1 promises nothing about the sum: the probe's sum need only be within μ of its least.
        status, found = probe(pool, probe_cap, deadline, sum_gap=0.0 if mu == 1.0 else mu - 1.0)
        probes.append((scaled.to_cost(probe_cap), status))
        if found is not None:
            if evaluate(problem, found) < evaluate(problem, best):
                best = found
            high = min(high, scaled.cap(evaluate(problem, best)[0]))
            # The probe's least sum covers every assignment with routes <= probe_cap, and probe_cap >= high.
            min_sum = status == "OPTIMAL" and high == scaled.cap(evaluate(problem, found)[0])
        elif status == "INFEASIBLE":
            low = probe_cap + 1
            min_sum = False
        else:
            break
    stats.update(sp_probes=probes, settled=done() and (mu > 1.0 or min_sum),
                 sp_s=round(time.perf_counter() - began, 4))
    bound = scaled.lower_to_cost(low)
    return OracleOutcome(best, min(bound, evaluate(problem, best)[0]), min_sum, stats)
