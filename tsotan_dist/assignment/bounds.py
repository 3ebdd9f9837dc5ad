"""Proven lower bounds on the optimal makespan J*.

Every bound here is valid for any non-negative cost matrices, with or without
the triangle inequality: wherever a bound reasons about "the cost of reaching
task k", it uses ``reach_costs`` (the shortest chain of matrix entries from the
route's start to k), which no route can beat. docs/assignment.md has the proofs.

- ``reach_bound``: some robot must get to every task, and every robot either
  idles (``idle_cost``) or travels at least to its nearest task.
- ``omega_bound``: the paper's ω, the M-th cheapest entering cost.
- ``load_bound``: every task is entered by one arc of some route, so the
  routes' costs sum to at least the tasks' cheapest entering arcs, and the
  longest of N routes is at least 1/N of that sum (strong for tasks of
  several errands, whose entering arcs carry their own chains).
- ``lp_bound``: the smallest integer J for which the arc-flow LP relaxation,
  with every arc pruned that no route of cost <= J can use, is feasible
  (bisection over J; each probe is one small HiGHS LP).
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.optimize import linprog
from scipy.sparse import coo_matrix

from ..shared_block import SharedBlockMatrix
from .problem import AssignmentProblem, is_integral, round_up_bound

_TOL = 1e-7


def reach_bound(problem: AssignmentProblem, reach: np.ndarray | None = None) -> float:
    """max over tasks of min over robots of the cost to reach it; and every robot's least finishing time.

    ``reach``: the robots' ``reach_costs`` stacked, when the caller has them already.
    """
    reach = problem.reach if reach is None else reach
    bound = 0.0
    if problem.n_tasks:
        bound = float(np.max(np.min(reach[:, 1:], axis=0)))
        least_travel = np.min(reach[:, 1:], axis=1)
    else:
        least_travel = np.full(problem.n_robots, np.inf)
    # A robot's time is idle_cost if it gets nothing, else at least its cheapest reach.
    for idle, travel in zip(problem.idle_cost, least_travel):
        bound = max(bound, min(idle, float(travel)))
    return round_up_bound(problem, bound)


def load_bound(problem: AssignmentProblem) -> float:
    """(sum over tasks of the cheapest arc entering it, over every robot) / N.

    Valid for any non-negative matrices: task k is entered by exactly one arc (from its route's start
    or from another task) of the route serving it, that arc costs at least e_k, route costs are
    non-negative and a robot finishes no earlier than its route's cost, so N·J >= sum of the N routes'
    costs >= sum_k e_k."""
    if not problem.n_tasks:
        return 0.0
    entering = np.full(problem.n_tasks, np.inf)
    blocks: dict[int, np.ndarray] = {}     # a shared block's cheapest entering arcs, once per block
    for matrix in problem.costs:
        if isinstance(matrix, SharedBlockMatrix):
            if id(matrix.rows) not in blocks:
                blocks[id(matrix.rows)] = _without_loops(matrix.rows).min(axis=0)
            entering = np.minimum(entering, np.minimum(matrix.row0[1:], blocks[id(matrix.rows)]))
            continue
        arcs = np.array(matrix[:, 1:], dtype=float)
        np.fill_diagonal(arcs[1:], np.inf)            # j -> j is no arc
        entering = np.minimum(entering, arcs.min(axis=0))
    total = float(np.sum(entering[np.isfinite(entering)]))
    return round_up_bound(problem, total / problem.n_robots)


def omega_bound(problem: AssignmentProblem) -> float:
    """The paper's ω: the M-th cheapest cost of entering a task.

    Each task is entered by exactly one arc, and the M entering arcs are M
    distinct matrix entries, so the dearest of them is at least the M-th
    cheapest entry, and the route holding it costs at least that much. Zeros
    count (two tasks on one cell): the paper's "nonzero" would be invalid then.
    """
    m = problem.n_tasks
    if m == 0:
        return 0.0
    cheapest = []
    blocks: dict[int, np.ndarray] = {}
    for matrix in problem.costs:
        if isinstance(matrix, SharedBlockMatrix):
            # A robot's m cheapest entries are the m cheapest of its row 0 and of its block's m cheapest
            # (found once per shared block): the same values as from its dense matrix.
            if id(matrix.rows) not in blocks:
                blocks[id(matrix.rows)] = _cheapest(_without_loops(matrix.rows).ravel(), m)
            cheapest.append(_cheapest(np.concatenate([matrix.row0[1:], blocks[id(matrix.rows)]]), m))
            continue
        block = np.array(matrix[:, 1:], dtype=float)
        block[np.arange(1, m + 1), np.arange(m)] = np.inf  # j -> j is not an arc
        finite = block[np.isfinite(block)]
        # Only each robot's m cheapest entries can be among the m cheapest overall (a full sort of
        # 100 robots' 401² entries took a second).
        cheapest.append(np.partition(finite, m - 1)[:m] if len(finite) > m else finite)
    values = np.concatenate(cheapest)
    return float(np.partition(values, m - 1)[m - 1]) if len(values) >= m else math.inf


def _without_loops(rows: np.ndarray) -> np.ndarray:
    """A shared matrix's task rows without column 0, ``inf`` where j -> j (no arc): a copy."""
    arcs = np.array(rows[:, 1:], dtype=float)
    np.fill_diagonal(arcs, np.inf)
    return arcs


def _cheapest(values: np.ndarray, m: int) -> np.ndarray:
    """The m cheapest finite values (all of them when there are no more than m)."""
    finite = values[np.isfinite(values)]
    return np.partition(finite, m - 1)[:m] if len(finite) > m else finite


class ArcFlowLP:
    """The arc-flow LP relaxation of the assignment, pruned at a makespan J, with connectivity cuts.

    Variables x[i, j, k] (robot i goes from j to task k). Constraints: every
    task entered once in total; each robot leaves its start at most once;
    a robot leaves a task at most as often as it enters it; each robot's
    route cost plus idle cost when unused is at most J. An arc j -> k is kept
    only if reach[i, j] + c[i, j, k] <= J: a route of cost <= J cannot use it
    otherwise. Connectivity cuts (robot i, task set S, task k in S):
    in_i(k) <= x_i(arcs entering S from outside) — a route that visits k
    starts outside S, so it enters S at least once — are separated by max-flow
    and kept in a pool shared by all J. Infeasible ⇒ J* > J.
    """

    def __init__(self, problem: AssignmentProblem, max_rounds: int = 6) -> None:
        self.problem = problem
        self.reach = list(problem.reach)
        self.cuts: list[tuple[int, frozenset[int], int]] = []
        self.max_rounds = max_rounds

    def _arcs(self, makespan: float):
        m = self.problem.n_tasks
        arcs = []
        for i, (matrix, reach) in enumerate(zip(self.problem.costs, self.reach)):
            for j in range(m + 1):
                if reach[j] > makespan + _TOL:
                    continue
                for k in range(1, m + 1):
                    if k != j and reach[j] + matrix[j, k] <= makespan + _TOL:
                        arcs.append((i, j, k, float(matrix[j, k])))
        return arcs

    def feasible(self, makespan: float, deadline: float = math.inf) -> bool:
        problem, n, m = self.problem, self.problem.n_robots, self.problem.n_tasks
        if any(min(idle, float(np.min(r[1:])) if m else math.inf) > makespan + _TOL
               for idle, r in zip(problem.idle_cost, self.reach)):
            return False
        arcs = self._arcs(makespan)
        if not arcs:
            return m == 0
        robot, src, dst, cost = (np.array(v) for v in zip(*arcs))
        if len(set(dst.tolist())) < m:
            return False
        var = np.arange(len(arcs))
        idle = np.array(problem.idle_cost)
        start = src == 0
        leave = ~start
        # Inequality blocks: start used at most once (n rows), out <= in per (robot, task) (n*m rows),
        # budget per robot (n rows), then the cuts.
        flow_base, budget_base = n, n + n * m
        rows = [robot[start], flow_base + robot[leave] * m + (src[leave] - 1), flow_base + robot * m + (dst - 1),
                budget_base + robot]
        cols = [var[start], var[leave], var, var]
        vals = [np.ones(start.sum()), np.ones(leave.sum()), -np.ones(len(var)),
                cost - np.where(start, idle[robot], 0.0)]
        base_rows = budget_base + n
        b_base = np.concatenate([np.ones(n), np.zeros(n * m), makespan - idle])
        a_eq = coo_matrix((np.ones(len(var)), (dst - 1, var)), shape=(m, len(arcs))).tocsr()
        for _ in range(self.max_rounds):
            cut_rows, cut_cols, cut_vals = [], [], []
            for r, (i, group, k) in enumerate(self.cuts):
                members = np.zeros(m + 1, dtype=bool)
                members[list(group)] = True
                mine = robot == i
                # +1 for arcs into k, -1 for arcs entering the group from outside (k's own entering arcs net 0).
                coef = (mine & (dst == k)).astype(float) - (mine & members[dst] & ~members[src])
                nonzero = np.flatnonzero(coef)
                cut_rows.append(np.full(len(nonzero), base_rows + r)); cut_cols.append(nonzero)
                cut_vals.append(coef[nonzero])
            a_ub = coo_matrix((np.concatenate(vals + cut_vals),
                               (np.concatenate(rows + cut_rows), np.concatenate(cols + cut_cols))),
                              shape=(base_rows + len(self.cuts), len(arcs))).tocsr()
            b_ub = np.concatenate([b_base, np.zeros(len(self.cuts))])
            # Least total cost: a natural point to separate cuts at (any objective keeps the feasibility test exact).
            answer = linprog(cost, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=np.ones(m), bounds=(0, 1),
                             method="highs")
            if answer.status == 2:   # infeasible
                return False
            if answer.status != 0 or time.perf_counter() > deadline:
                return True          # undecided counts as feasible: only proofs raise the bound
            new_cuts = self._separate(answer.x, robot, src, dst)
            if not new_cuts:
                return True
            self.cuts.extend(new_cuts)
        return True

    def _separate(self, x: np.ndarray, robot, src, dst) -> list[tuple[int, frozenset[int], int]]:
        n, m = self.problem.n_robots, self.problem.n_tasks
        found = []
        for i in range(n):
            mine = (robot == i) & (x > 1e-9)
            if not mine.any():
                continue
            capacity = np.zeros((m + 1, m + 1))
            np.add.at(capacity, (src[mine], dst[mine]), x[mine])
            entering = capacity.sum(axis=0)
            for k in range(1, m + 1):
                if entering[k] < 1e-6:
                    continue
                value, sink_side = _min_cut(capacity, k)
                if value < entering[k] - 1e-6:
                    found.append((entering[k] - value, i, sink_side, k))
        # Stay bounded: the most violated few per round are enough.
        found.sort(key=lambda cut: -cut[0])
        return [(i, group, k) for _, i, group, k in found[: 4 * n]]


def _min_cut(capacity: np.ndarray, sink: int) -> tuple[float, frozenset[int]]:
    """Max-flow value from node 0 to ``sink`` and the sink side of a minimum cut (Edmonds–Karp on a tiny graph)."""
    size = capacity.shape[0]
    residual = capacity.copy()
    total = 0.0
    while True:
        parent = np.full(size, -1)
        parent[0] = 0
        queue = [0]
        while queue and parent[sink] < 0:
            here = queue.pop(0)
            for nxt in np.flatnonzero((residual[here] > 1e-9) & (parent < 0)):
                parent[nxt] = here
                queue.append(int(nxt))
        if parent[sink] < 0:
            return total, frozenset(int(v) for v in np.flatnonzero(parent < 0))
        push, node = math.inf, sink
        while node != 0:
            push = min(push, residual[parent[node], node])
            node = parent[node]
        node = sink
        while node != 0:
            residual[parent[node], node] -= push
            residual[node, parent[node]] += push
            node = parent[node]
        total += push


def lp_bound(problem: AssignmentProblem, lower: float = 0.0, upper: float = math.inf,
             time_limit_s: float = 2.0, enough: float | None = None) -> float:
    """Smallest J in [lower, upper] whose pruned arc-flow LP is feasible (integer costs: integer J).

    ``lower`` must itself be a proven bound (J* >= lower) and ``upper`` the
    makespan of a feasible assignment; returns a proven bound >= ``lower``.
    Stops once the bound reaches ``enough`` (for μ > 1: makespan / μ), or at
    the time limit, with the best proven value so far. Integer costs only
    (else returns ``lower``).
    """
    if not (math.isfinite(upper) and is_integral(problem)) or problem.n_tasks == 0:
        return lower
    deadline = time.perf_counter() + time_limit_s
    lp = ArcFlowLP(problem)
    low, high = int(math.ceil(lower - 1e-9)), int(round(upper))
    # Invariant: J* >= low; LP feasible at high (a feasible assignment of makespan `upper` exists).
    while low < high and time.perf_counter() < deadline and (enough is None or low < enough - 1e-9):
        probe = (low + high) // 2
        if lp.feasible(probe, deadline):
            high = probe
        else:
            low = probe + 1
    return float(low)
