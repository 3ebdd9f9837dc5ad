"""Brute force for tiny errand instances, independent of the package's fields, costs and solvers:
breadth-first distances of its own, every assignment, every order, errands walked leg by leg."""

from __future__ import annotations

import itertools
import math
from collections import deque
from functools import lru_cache


def bfs(graph, source) -> dict:
    """Moves from `source` to every cell reachable on `graph` (single moves of its connectivity)."""
    depth, frontier = {source: 0}, deque([source])
    while frontier:
        cell = frontier.popleft()
        for nxt in graph.neighbors(cell):
            if nxt not in depth:
                depth[nxt] = depth[cell] + 1
                frontier.append(nxt)
    return depth


class Walker:
    """Travel times on one robot's graph: each leg ceil(moves / speed), inf if unreachable."""

    def __init__(self, graph):
        self.graph, self._depth = graph, {}

    def leg(self, a, b) -> float:
        if a not in self._depth:
            self._depth[a] = bfs(self.graph, a) if self.graph.is_traversable(a) else {a: 0}
        moves = self._depth[a].get(b)
        return math.inf if moves is None else float(math.ceil(moves / self.graph.speed))

    def walk(self, start, cells) -> float:
        total, here = 0.0, start
        for cell in cells:
            total += self.leg(here, cell)
            here = cell
        return total


def errand_optimum(walkers, starts, tasks, fixed=None) -> float:
    """The least makespan: robot i starts at starts[i], first walks fixed.get(i, ()) (an opened task's
    remaining errands), then does its tasks (each a tuple of errands, in order) in the best order."""
    fixed = fixed or {}
    n, m = len(walkers), len(tasks)

    @lru_cache(maxsize=None)
    def best(i: int, mine: frozenset) -> float:
        prefix = tuple(fixed.get(i, ()))
        return min(walkers[i].walk(starts[i], prefix + tuple(c for k in order for c in tasks[k]))
                   for order in itertools.permutations(sorted(mine)))

    result = math.inf
    for owners in itertools.product(range(n), repeat=m):
        worst = max(best(i, frozenset(k for k in range(m) if owners[k] == i)) for i in range(n))
        result = min(result, worst)
    return result
