"""Improving a complete solution where PIBT lost the most: robots pushed off goals they had reached.

With classic costs a robot that reached its last goal and is pushed off later pays
for all the time in between, and PIBT pushes finished robots whenever a passing
robot's best move is their cell. For such a robot d, in order of what it lost,
a small neighbourhood is rebuilt (large neighbourhood search over the whole
solution, as in MAPF-LNS): d keeps its path up to its first completed arrival and
then stays; every robot whose path collides with that is replanned from t = 0 with
the space-time A* (`plan_single`), avoiding the exact trajectories of all others
(`Reservations`, over the solution's whole length plus some slack). The change is
kept only when every replanned robot reaches its last goal within that horizon and
the neighbourhood's sum of costs went down, so the solution stays complete and
collision-free and never gets worse.
"""

from __future__ import annotations

import time
from typing import Sequence

from ..coords import Coord
from .agent import PlanningAgent
from .conflicts import ConflictFinder
from .lowlevel import plan_single
from .planner import reservations_for

# Extra timesteps a replanned robot may take beyond the solution's length.
SLACK = 10
# Neighbourhoods larger than this are not tried: replanning many robots rarely pays.
MAX_BLOCKERS = 3


def classic_cost(agent: PlanningAgent, path: Sequence[Coord]) -> tuple[int, int]:
    """(the timestep from which the robot stands on its last goal for good, its first completed
    arrival there); (0, 0) for a parked robot, which counts in no sum of costs."""
    if not agent.goals:
        return 0, 0
    pending, first = list(agent.goals), None
    for t, cell in enumerate(path):
        while pending and pending[0] == cell:
            pending.pop(0)
        if not pending:
            first = t
            break
    last = len(path) - 1
    while last > first and path[last - 1] == agent.goals[-1]:
        last -= 1
    return last, first


def refine(agents: Sequence[PlanningAgent], paths: Sequence[Sequence[Coord]], deadline: float) -> list[list[Coord]]:
    """A solution at most as costly as ``paths`` (complete: every path ends on its last target)."""
    horizon = max(len(path) for path in paths) - 1 + SLACK
    paths = [list(path) + [path[-1]] * (horizon + 1 - len(path)) for path in paths]
    finder = ConflictFinder(agents, horizon)
    costs = [classic_cost(agent, path) for agent, path in zip(agents, paths)]
    displaced = sorted((i for i, (last, first) in enumerate(costs) if last > first),
                       key=lambda i: (costs[i][1] - costs[i][0], i))
    for d in displaced:
        if time.perf_counter() > deadline:
            break
        last, first = classic_cost(agents[d], paths[d])
        if last == first:
            continue
        trial = list(paths)
        trial[d] = paths[d][:first + 1] + [paths[d][first]] * (horizon - first)
        blockers = sorted({c.b if c.a == d else c.a for c in finder.involving(trial, d, range(len(agents)))})
        if len(blockers) > MAX_BLOCKERS:
            continue
        before = sum(costs[i][0] for i in (d, *blockers))
        after = first
        for j in blockers:
            found = plan_single(agents[j], horizon,
                                reservations_for(agents, trial, j, [k for k in range(len(agents)) if k != j], horizon))
            if found is None or found.cost > horizon:
                after = None
                break
            trial[j] = found.cells[:horizon + 1]
            after += classic_cost(agents[j], trial[j])[0]
        if after is not None and after < before:
            paths = trial
            for i in (d, *blockers):
                costs[i] = classic_cost(agents[i], paths[i])
    return paths
