"""A lower bound at fleet scale: the set-partitioning LP over *walks*, priced by a budgeted DP.

At cap p every robot's route in an assignment of makespan <= p is a walk
0 → k₁ → … → k_r over its own matrix costing <= p. Relax "route" to "walk"
(tasks may repeat; a column's entry for task k is how often it visits k) and
the assignment becomes a 0/1 point of

    Σ_walks a_kS x_S = 1 (every task k),  Σ_{walks S of i} x_S <= 1 (= 1 if i may not idle),  x >= 0.

If this LP is infeasible, J* > p (integer costs: J* >= p + 1). Infeasibility
is certified by a dual vector exactly as in set_partitioning.lp_refutes: for
the phase-1 LP (artificial s_k of cost 1 per task, t_i of cost w_i per robot,
w_i = 0 if i may idle), any π with π_k <= 1 and σ_i = min(w_i, −max_S π(S))
is dual feasible, so Σπ + Σσ > 0 proves infeasibility. Here max_S π(S), the
best walk of robot i, is not read off a list but computed exactly by a DP over
(budget left, task): g[r][k] = π_k + max(0, max_l g[r − c(k, l)][l]), then
max_k g[p − c(0, k)][k]. The DP needs every task-to-task arc to cost >= 1
(scaled), else a zero-cost cycle would make walks unbounded; with such arcs the
bound is skipped. Robots with the same task-to-task block share one DP.

The restricted LP's duals drive column generation (the best walks are added),
but the certificate is computed from the full DP whatever the restricted LP
is, so a refutation may come before the LP converges; "not refuted" is only
concluded when no walk prices out. ``route_lp_bound`` searches p between a
proven bound and a known makespan; only certificates raise it.
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.sparse import csc_matrix

from .problem import AssignmentProblem, scaled_integers, task_block_groups
from .set_partitioning import phase1_duals

_MARGIN = 1e-6
# The DP is pseudo-polynomial: (cap + 1) × M values per robot group. Beyond this many (e.g. costs scaled
# by 1000 for decimals) the bound is skipped rather than run out of time or memory.
MAX_DP_CELLS = 4_000_000
# Walks added per robot per round (from its best few first tasks), and the most kept per LP.
_WALKS_PER_ROBOT = 3


class WalkPricing:
    """Exact best walk of every robot under a budget, for given task prizes π."""

    def __init__(self, problem: AssignmentProblem, scale: int) -> None:
        n, m = problem.n_robots, problem.n_tasks
        self.n, self.m = n, m
        self.starts = np.empty((n, m), dtype=np.int64)
        self.idle = np.round(np.array(problem.idle_cost) * scale).astype(np.int64)
        self.groups: list[tuple[np.ndarray, list[int]]] = []
        self.group_of = [0] * n
        big = np.iinfo(np.int64).max // 4
        self.usable = True
        for g, robots in enumerate(task_block_groups(problem)):
            block = scaled_integers(problem.costs[robots[0]][1:, 1:], scale, big)
            np.fill_diagonal(block, big)                  # k -> k is not an arc
            self.usable = self.usable and (m < 2 or block.min() >= 1)
            self.groups.append((block, robots))
            for i in robots:
                self.starts[i] = scaled_integers(problem.costs[i][0, 1:], scale, big)
                self.group_of[i] = g

    def cost(self, robot: int, visits: list[int]) -> int:
        """Scaled cost of a walk (0-based tasks) of ``robot``."""
        block = self.groups[self.group_of[robot]][0]
        return int(self.starts[robot][visits[0]] + block[visits[:-1], visits[1:]].sum())

    def best_walks(self, prizes: np.ndarray, cap: int, per_robot: int = 1):
        """(best walk value per robot, [(robot, visits, cost), ...] for its best ``per_robot`` first tasks).

        Value −inf: no task within cap. Visits list tasks 0-based, repeats allowed.
        """
        values = np.full(self.n, -math.inf)
        walks = []
        for block, robots in self.groups:
            g, choice = self._dp(block, prizes, cap)
            for i in robots:
                start = self.starts[i]
                ok = start <= cap
                if not ok.any():
                    continue
                value = np.full(self.m, -math.inf)
                value[ok] = g[cap - start[ok], np.flatnonzero(ok)]
                values[i] = value.max()
                for k in np.argsort(-value, kind="stable")[:per_robot]:
                    if not math.isfinite(value[k]):
                        break
                    walks.append((i, *self._walk(block, choice, int(cap - start[k]), int(k), int(start[k]))))
        return values, walks

    @staticmethod
    def _dp(block: np.ndarray, prizes: np.ndarray, cap: int):
        m = len(prizes)
        g = np.full((cap + 1, m), -math.inf)
        choice = np.full((cap + 1, m), -1, dtype=np.int64)
        columns = np.arange(m)[None, :]
        for r in range(cap + 1):
            left = r - block                                   # budget left after k -> l
            ok = left >= 0
            onward = np.where(ok, g[np.where(ok, left, 0), columns], -math.inf)
            best = onward.argmax(axis=1)
            gain = onward[np.arange(m), best]
            go = gain > 0
            g[r] = prizes + np.where(go, gain, 0.0)
            choice[r] = np.where(go, best, -1)
        return g, choice

    @staticmethod
    def _walk(block, choice, left: int, k: int, cost: int):
        visits = [k]
        while choice[left, k] >= 0:
            nxt = int(choice[left, k])
            left -= int(block[k, nxt])
            cost += int(block[k, nxt])
            k = nxt
            visits.append(k)
        return visits, cost


class WalkLP:
    """Column pool and refutation test at a cap p (scaled units), shared across caps."""

    def __init__(self, problem: AssignmentProblem, scale: int) -> None:
        self.pricing = WalkPricing(problem, scale)
        self.n, self.m = problem.n_robots, problem.n_tasks
        self.owner: list[int] = []
        self.cost: list[int] = []
        self.visits: list[list[int]] = []
        self.seen: set[tuple[int, tuple[int, ...]]] = set()

    def add(self, robot: int, visits: list[int], cost: int) -> bool:
        key = (robot, tuple(visits))
        if key in self.seen:
            return False
        self.seen.add(key)
        self.owner.append(robot), self.visits.append(visits), self.cost.append(cost)
        return True

    def seed(self, routes) -> None:
        """Every prefix of the given routes (1-based tasks) as a column: good columns for the first LPs."""
        for i, route in enumerate(routes):
            visits = [t - 1 for t in route]
            for j in range(1, len(visits) + 1):
                self.add(i, visits[:j], self.pricing.cost(i, visits[:j]))

    def refutes(self, cap: int, deadline: float) -> bool | None:
        """True: certified J* > cap. False: the walk LP is feasible at cap. None: out of time."""
        may_idle = self.pricing.idle <= cap
        weights = np.where(may_idle, 0.0, 1.0)
        while time.perf_counter() < deadline:
            chosen = [j for j, c in enumerate(self.cost) if c <= cap]
            tasks = self._incidence(chosen)
            owner = np.array([self.owner[j] for j in chosen], dtype=np.int64)
            duals = phase1_duals(tasks, owner, self.n, may_idle, deadline)
            if duals is None:
                return None
            if duals is True:
                return False
            prizes, robot_duals = duals
            best, walks = self.pricing.best_walks(prizes, cap, _WALKS_PER_ROBOT)
            certificate = prizes.sum() + np.minimum(weights, -best).sum()
            if certificate > _MARGIN:
                return True
            added = 0
            for robot, visits, cost in walks:
                price = prizes[visits].sum() + robot_duals[robot]
                if price > _MARGIN and self.add(robot, visits, cost):
                    added += 1
            if not added:
                return False        # nothing prices out and no certificate: the LP is feasible (to the margin)
        return None

    def _incidence(self, chosen: list[int]) -> csc_matrix:
        rows = np.concatenate([np.array(self.visits[j], dtype=np.int64) for j in chosen]) if chosen else \
            np.zeros(0, dtype=np.int64)
        cols = np.repeat(np.arange(len(chosen)), [len(self.visits[j]) for j in chosen])
        return csc_matrix((np.ones(len(rows)), (rows, cols)), shape=(self.m, len(chosen)))


def route_lp_bound(problem: AssignmentProblem, scale: int, lower: float, upper: float, deadline: float,
                   enough: float | None = None, seed_routes=None) -> float:
    """The smallest integer cap (cost units) the walk LP does not refute, between ``lower`` and ``upper``.

    ``lower``: a proven bound; ``upper``: the makespan of a known assignment; costs × ``scale`` must be
    integers. Stops at the deadline or once the bound reaches ``enough``; returns a proven bound >= lower.
    """
    if not math.isfinite(upper):
        return lower
    lp = WalkLP(problem, scale)
    if not lp.pricing.usable:
        return lower
    if seed_routes is not None:
        lp.seed(seed_routes)
    low, high = int(math.ceil(lower * scale - 1e-9)), int(math.floor(upper * scale + 1e-9))
    if (high + 1) * problem.n_tasks > MAX_DP_CELLS:
        return lower
    target = math.inf if enough is None else enough * scale
    # Invariant: J* >= low (scaled); the LP is feasible at high (an assignment of that makespan exists).
    # Galloping up from low until a cap is not refuted, then bisection: caps near the bound refute in a
    # few rounds, so a search cut short by the deadline has still raised the bound (a bisection would
    # have spent its time converging at the middle).
    step, galloping = 1, True
    while low < high and low < target - 1e-9 and time.perf_counter() < deadline:
        cap = min(high - 1, low + step - 1) if galloping else (low + high) // 2
        refuted = lp.refutes(cap, deadline)
        if refuted:
            low = cap + 1
            step *= 2
        elif refuted is False:
            high, galloping = cap, False
        else:
            break
    return low / scale
