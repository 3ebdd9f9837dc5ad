"""A min-max local search: a cheap upper bound and warm start for the exact oracles.

Moves (first improvement, on the lexicographic key (makespan, sum of costs)):
relocate one task to any position of any route (its own included), and swap
two tasks between routes. Costs are evaluated by O(1) deltas on plain lists.
Deterministic: the moves are scanned in a fixed order.
"""

from __future__ import annotations

import math
import time
from typing import Sequence

from .problem import AssignmentProblem


def _route_cost(c: list[list[float]], route: list[int]) -> float:
    total, here = 0.0, 0
    for t in route:
        total += c[here][t]
        here = t
    return total


class _State:
    def __init__(self, problem: AssignmentProblem, routes: Sequence[Sequence[int]],
                 fixed: Sequence[int] = ()) -> None:
        self.c = [m.tolist() for m in problem.costs]
        self.idle = list(problem.idle_cost)
        self.routes = [list(r) for r in routes]
        # The first fixed[i] tasks of robot i are not to be moved (partial assignment).
        self.fixed = list(fixed) if fixed else [0] * len(self.routes)
        self.travel = [_route_cost(self.c[i], r) for i, r in enumerate(self.routes)]
        self._refresh()

    def _refresh(self) -> None:
        # The three largest finishing times: a move changes at most two robots, so the makespan of the
        # others is the first of these not changed (O(1) per candidate move instead of O(N)).
        times = [self.time(i, t, not r) for i, (t, r) in enumerate(zip(self.travel, self.routes))]
        self.top = sorted(((v, i) for i, v in enumerate(times)), reverse=True)[:3]
        self.total = sum(self.travel)

    def time(self, i: int, travel: float, empty: bool) -> float:
        return self.idle[i] if empty else travel

    def key(self) -> tuple[float, float]:
        return self.top[0][0] if self.top else 0.0, self.total

    def key_with(self, changed: dict[int, tuple[float, bool]]) -> tuple[float, float]:
        makespan = next((v for v, i in self.top if i not in changed), 0.0)
        total = self.total
        for i, (travel, empty) in changed.items():
            makespan = max(makespan, self.time(i, travel, empty))
            total += travel - self.travel[i]
        return makespan, total

    def update(self, changed: Sequence[int]) -> tuple[float, float]:
        """After routes[i] changed for i in ``changed``: recompute their costs and the key."""
        for i in changed:
            self.travel[i] = _route_cost(self.c[i], self.routes[i])
        self._refresh()
        return self.key()


def improve(problem: AssignmentProblem, routes: Sequence[Sequence[int]], time_limit_s: float = 0.2,
            fixed: Sequence[int] = ()) -> tuple[tuple[int, ...], ...]:
    """Routes at least as good as ``routes`` by (makespan, sum of costs), within the time limit."""
    state = _State(problem, routes, fixed)
    deadline = time.perf_counter() + time_limit_s
    best = state.key()
    improved = True
    while improved and time.perf_counter() < deadline:
        improved = False
        for move in (_relocate, _swap):
            found = move(state, best, deadline)
            if found is not None:
                best = found
                improved = True
                break
    return tuple(tuple(r) for r in state.routes)


def _thresholds(best: tuple[float, float]) -> tuple[float, float, float]:
    """(below, within, sum below): a key (m, s) beats ``best`` when m < below, or m <= within and s < sum below.

    That is ``key < best`` by more than float noise: with fractional costs a move's O(1) delta and the
    recomputed route cost differ in the last bits, so a move and its reverse could both look better and the
    search cycled until its deadline. Integer costs differ by at least 1, so for them it is plain ``key < best``.
    """
    makespan, total = best
    if not (math.isfinite(makespan) and math.isfinite(total)):
        return makespan, makespan, total
    slack = 1e-9 * max(1.0, abs(makespan))
    return makespan - slack, makespan + slack, total - 1e-9 * max(1.0, abs(total))


def _relocate(state: _State, best: tuple[float, float], deadline: float):
    c, routes = state.c, state.routes
    below, within, sum_below = _thresholds(best)
    for a, route_a in enumerate(routes):
        for pos in range(state.fixed[a], len(route_a)):
            if time.perf_counter() > deadline:
                return None
            task = route_a[pos]
            rest = route_a[:pos] + route_a[pos + 1:]
            rest_cost = _route_cost(c[a], rest)
            # key_with's key, with what does not depend on b or on the position q taken out of the loops
            # (the same float operations in the same order, so the same key).
            top = [(v, i) for v, i in state.top if i != a]
            time_a = state.time(a, rest_cost, not rest)
            moved_total = state.total + (rest_cost - state.travel[a])
            for b, route_b in enumerate(routes):
                base = rest if b == a else route_b
                base_cost = rest_cost if b == a else state.travel[b]
                ca = c[b]
                if b == a:
                    others, total = (top[0][0] if top else 0.0), state.total
                else:
                    # The largest finishing time of the robots other than a and b.
                    if top and top[0][1] != b:
                        others = top[0][0]
                    else:
                        others = top[1][0] if len(top) > 1 else 0.0
                    others, total = max(others, time_a), moved_total
                travel_b = state.travel[b]
                for q in range(state.fixed[b], len(base) + 1):
                    prev = base[q - 1] if q else 0
                    if q < len(base):
                        nxt = base[q]
                        delta = ca[prev][task] + ca[task][nxt] - ca[prev][nxt]
                    else:
                        delta = ca[prev][task]
                    if not math.isfinite(delta):
                        continue
                    new_b = base_cost + delta
                    makespan = max(others, new_b)
                    if makespan < below or (makespan <= within and total + (new_b - travel_b) < sum_below):
                        new_route = base[:q] + [task] + base[q:]
                        if b == a:
                            routes[a] = new_route
                        else:
                            routes[a], routes[b] = rest, new_route
                        return state.update((a, b))
    return None


def _swap(state: _State, best: tuple[float, float], deadline: float):
    c, routes = state.c, state.routes
    below, within, sum_below = _thresholds(best)
    for a in range(len(routes)):
        for b in range(a + 1, len(routes)):
            ra, rb = routes[a], routes[b]
            for p in range(state.fixed[a], len(ra)):
                if time.perf_counter() > deadline:
                    return None
                for q in range(state.fixed[b], len(rb)):
                    new_a = ra[:p] + [rb[q]] + ra[p + 1:]
                    new_b = rb[:q] + [ra[p]] + rb[q + 1:]
                    cost_a, cost_b = _route_cost(c[a], new_a), _route_cost(c[b], new_b)
                    if not (math.isfinite(cost_a) and math.isfinite(cost_b)):
                        continue
                    makespan, total = state.key_with({a: (cost_a, False), b: (cost_b, False)})
                    if makespan < below or (makespan <= within and total < sum_below):
                        routes[a], routes[b] = new_a, new_b
                        return state.update((a, b))
    return None
