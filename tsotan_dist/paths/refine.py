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

import math
import time
from typing import Sequence

from ..coords import Coord
from .agent import PlanningAgent
from .conflicts import ConflictFinder
from .geometry import step_conflict
from .lowlevel import plan_single
from .motion import chain_between, move_table

# Extra timesteps a replanned robot may take beyond the solution's length.
SLACK = 10
# Robots in a displaced robot's way replanned at most, pass by pass: the cheap neighbourhoods first.
BLOCKER_LIMITS = (3, 6)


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


class _Trajectories:
    """Every robot's chains per timestep, indexed by cell, kept up to date as paths change; `for_robot`
    gives the `lowlevel.Restrictions` of one robot: all the others' exact trajectories."""

    def __init__(self, agents: Sequence[PlanningAgent], paths: Sequence[Sequence[Coord]], horizon: int) -> None:
        self.agents = agents
        self.tables = [move_table(agent.graph) for agent in agents]
        self.width = agents[0].graph.grid.width
        self.horizon = horizon
        self._by_time: list[dict[int, list[tuple[int, tuple[Coord, ...]]]]] = [{} for _ in range(horizon)]
        self.widest = max(agent.radius for agent in agents)
        for i, path in enumerate(paths):
            self.add(i, path)

    def _entries(self, i: int, path: Sequence[Coord]):
        last = len(path) - 1
        for t in range(self.horizon):
            chain = chain_between(self.tables[i], path[min(t, last)], path[min(t + 1, last)])
            for cell in chain:
                yield t, cell[1] * self.width + cell[0], (i, chain)

    def add(self, i: int, path: Sequence[Coord]) -> None:
        for t, cell, entry in self._entries(i, path):
            self._by_time[t].setdefault(cell, []).append(entry)

    def remove(self, i: int, path: Sequence[Coord]) -> None:
        for t, cell, entry in self._entries(i, path):
            self._by_time[t][cell].remove(entry)

    def for_robot(self, i: int) -> _Others:
        return _Others(self, i)


class _Others:
    """What robot ``me`` may not touch: every other robot's trajectory (as `lowlevel.Reservations`)."""

    def __init__(self, trajectories: _Trajectories, me: int) -> None:
        self.trajectories = trajectories
        self.me = me
        self.horizon = trajectories.horizon
        self.radius = trajectories.agents[me].radius
        width = trajectories.width
        reach = math.ceil(self.radius + trajectories.widest + 1) - 1
        self._offsets = [dy * width + dx for dy in range(-reach, reach + 1) for dx in range(-reach, reach + 1)]

    def allows(self, t, source, target, chain, chain_cells) -> bool:
        if t >= self.horizon:
            return True
        slot = self.trajectories._by_time[t]
        agents = self.trajectories.agents
        for cell in chain_cells:
            for offset in self._offsets:
                for other, other_chain in slot.get(cell + offset, ()):
                    if other != self.me and step_conflict(chain, self.radius, other_chain, agents[other].radius):
                        return False
        return True


def refine(agents: Sequence[PlanningAgent], paths: Sequence[Sequence[Coord]], deadline: float) -> list[list[Coord]]:
    """A solution at most as costly as ``paths`` (complete: every path ends on its last target)."""
    horizon = max(len(path) for path in paths) - 1 + SLACK
    paths = [list(path) + [path[-1]] * (horizon + 1 - len(path)) for path in paths]
    finder = ConflictFinder(agents, horizon)
    trajectories = _Trajectories(agents, paths, horizon)
    costs = [classic_cost(agent, path) for agent, path in zip(agents, paths)]
    for limit in BLOCKER_LIMITS:
        improved = True
        # Passes over the displaced robots, most costly first, until one changes nothing (or time is up).
        while improved and time.perf_counter() <= deadline:
            improved = False
            displaced = sorted((i for i, (last, first) in enumerate(costs) if last > first),
                               key=lambda i: (costs[i][1] - costs[i][0], i))
            for d in displaced:
                if time.perf_counter() > deadline:
                    break
                if costs[d][0] == costs[d][1]:
                    continue   # home for good since an earlier change in this pass
                trial = _relieved(agents, paths, d, horizon, finder, trajectories, costs, limit)
                if trial is not None:
                    paths = trial
                    improved = True
    return paths


def _relieved(agents, paths, d: int, horizon: int, finder: ConflictFinder, trajectories: _Trajectories,
              costs: list[tuple[int, int]], limit: int) -> list[list[Coord]] | None:
    """``paths`` with robot d staying on its last goal from its first completed arrival and the robots
    in its way replanned, if that is complete and cheaper (``costs`` and ``trajectories`` updated);
    None (nothing changed) otherwise."""
    last, first = costs[d]
    trial = list(paths)
    trial[d] = paths[d][:first + 1] + [paths[d][first]] * (horizon - first)
    blockers = sorted({c.b if c.a == d else c.a for c in finder.involving(trial, d, range(len(agents)))})
    if len(blockers) > limit:
        return None
    before = sum(costs[i][0] for i in (d, *blockers))
    after = first
    changed = [d]
    trajectories.remove(d, paths[d])
    trajectories.add(d, trial[d])
    for j in blockers:
        trajectories.remove(j, paths[j])
        found = plan_single(agents[j], horizon, trajectories.for_robot(j))
        if found is None or found.cost > horizon:
            trajectories.add(j, paths[j])
            after = None
            break
        trial[j] = found.cells[:horizon + 1]
        trajectories.add(j, trial[j])
        changed.append(j)
        after += classic_cost(agents[j], trial[j])[0]
    if after is not None and after < before:
        for i in changed:
            costs[i] = classic_cost(agents[i], trial[i])
        return trial
    for i in changed:   # put the neighbourhood back as it was
        trajectories.remove(i, trial[i])
        trajectories.add(i, paths[i])
    return None
