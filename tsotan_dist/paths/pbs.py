"""Priority-based search (Ma et al. 2019), RHCR's default high level for many agents.

Depth-first search over partial priority orders: at a conflict between a and b
it tries a above b and b above a; making an agent lower replans it and every
agent below it that now conflicts with someone above, each avoiding the
trajectories of all agents above it (continuous model, `Reservations`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Sequence


from ..coords import Coord
from .agent import PlanningAgent
from .conflicts import ConflictFinder
from .lowlevel import plan_single
from .planner import reservations_for


@dataclass
class _Node:
    paths: list[list[Coord]]
    costs: list[float]   # per agent: path cost, parked agents weighted (lowlevel.PARKED_WEIGHT)
    above: list[frozenset[int]]   # above[i]: every agent with priority over i (transitively closed)

    @property
    def cost(self) -> float:
        return sum(self.costs)


def priority_search(agents: Sequence[PlanningAgent], window: int, deadline: float,
                    node_limit: int) -> list[list[Coord]] | None:
    finder = ConflictFinder(agents, window)
    roots = [plan_single(agent, window) for agent in agents]
    if any(found is None for found in roots):
        return None
    stack = [_Node([r.cells for r in roots], [r.weight for r in roots], [frozenset()] * len(agents))]
    nodes = 0
    while stack:
        if time.perf_counter() > deadline or nodes >= node_limit:
            return None
        node = stack.pop()
        nodes += 1
        conflicts = finder.all(node.paths, first_only=True)
        if not conflicts:
            return node.paths
        conflict = conflicts[0]
        children = []
        for high, low in ((conflict.a, conflict.b), (conflict.b, conflict.a)):
            if low in node.above[high]:
                continue
            child = _prioritise(agents, window, finder, node, high, low)
            if child is not None:
                children.append(child)
        children.sort(key=lambda child: child.cost, reverse=True)
        stack.extend(children)
    return None


def _prioritise(agents, window, finder, node: _Node, high: int, low: int) -> _Node | None:
    above = list(node.above)
    lifted = node.above[high] | {high}
    below = [i for i in range(len(agents)) if i == low or low in above[i]]
    for i in below:
        above[i] = above[i] | lifted
    paths, costs = list(node.paths), list(node.costs)
    # Fewer agents above first is a topological order: x above y implies above[x] < above[y].
    for i in sorted(below, key=lambda i: (len(above[i]), i)):
        if i != low and not finder.against(paths, i, above[i]):
            continue
        found = plan_single(agents[i], window, reservations_for(agents, paths, i, sorted(above[i]), window))
        if found is None:
            return None
        paths[i], costs[i] = found.cells, found.weight
    return _Node(paths, costs, above)

