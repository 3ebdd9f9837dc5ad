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
collision-free and never gets worse. A robot delayed on its way (arriving later
than its shortest path alone, never pushed off) is relieved the same way with
that shortest path in place of the kept prefix (MAPF-LNS's agent-based
neighbourhood): displaced robots first, as their neighbourhoods are smaller.
"""

from __future__ import annotations

import math
import time
from collections import defaultdict
from typing import Sequence

from ..coords import Coord
from .agent import PlanningAgent
from .conflicts import ConflictFinder
from .geometry import step_conflict
from .lowlevel import lower_bound, plan_single
from .motion import chain_between, move_table

# Extra timesteps a replanned robot may take beyond the solution's length.
SLACK = 10
# Stages of passes, the cheap neighbourhoods first: (robots in a displaced robot's way replanned at
# most, A* expansions per replanned robot in multiples of the horizon). A replanning that fails
# explores all of space-time up to the horizon (~100 times a typical success), so small searches go
# first: most of the gain is found by them, and the big ones only get the time that is left.
# The third field says whether robots delayed on their way are relieved too (see `_losers`): their
# neighbourhoods are larger and fail more often, so the second stage, which finds the next most for
# displaced robots, leaves them out.
STAGES = ((3, 8, True), (6, 8, False), (3, 80, True), (6, 80, True), (6, 2_000, True))
# Delayed robots are relieved only while the sum of costs exceeds the sum of the robots' lone
# shortest paths by more than this factor: below it (ost003d at K = 100 after the displaced robots:
# 1.007) their many small neighbourhoods would take all of the budget for a few timesteps.
DETOURS_ABOVE = 1.01
# The fewest failed neighbourhoods in a row after which a budgeted refinement gives up.
FUTILE_TRIALS = 20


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
    """Every robot's chains per timestep, kept up to date as paths change; `for_robot` gives the
    `lowlevel.Restrictions` of one robot: all the others' exact trajectories.

    A chain is listed under its own cells; a query looks at the cells within the widest reach of its
    chain (a cached tuple per chain), and the exact checks are remembered (robots standing still
    are met at every timestep)."""

    def __init__(self, agents: Sequence[PlanningAgent], paths: Sequence[Sequence[Coord]], horizon: int) -> None:
        self.agents = agents
        self.radii = [float(agent.radius) for agent in agents]
        self.tables = [move_table(agent.graph) for agent in agents]
        self.width = agents[0].graph.grid.width
        self.horizon = horizon
        self._by_time: list[defaultdict[int, list[tuple]]] = [defaultdict(list) for _ in range(horizon)]
        # Two chains come within r + r' only if some of their cells are within Chebyshev distance
        # < r + r' + 1 (every point of a chain is within 1/2 of one of its cells).
        reach = math.ceil(2 * max(self.radii) + 1) - 1
        self._offsets = tuple(dy * self.width + dx for dy in range(-reach, reach + 1) for dx in range(-reach, reach + 1))
        self._near: dict[tuple[int, ...], tuple[int, ...]] = {}
        self._chains: dict[tuple, tuple[tuple[Coord, ...], tuple[int, ...]]] = {}   # (table, a, b) -> chain, cells
        self._conflicts: dict[tuple, bool] = {}
        for i, path in enumerate(paths):
            self.add(i, path)

    def _entries(self, i: int, path: Sequence[Coord]):
        last = len(path) - 1
        table = self.tables[i]
        chains = self._chains
        for t in range(self.horizon):
            a, b = path[min(t, last)], path[min(t + 1, last)]
            found = chains.get((table, a, b))
            if found is None:
                chain = chain_between(table, a, b)
                found = chains[(table, a, b)] = (chain, tuple(c[1] * self.width + c[0] for c in chain))
            yield t, found[1], (i, *found)

    def near(self, cells: tuple[int, ...]) -> tuple[int, ...]:
        """The cells within which another robot's chain could touch a chain over ``cells``."""
        found = self._near.get(cells)
        if found is None:
            found = self._near[cells] = tuple({c + o for c in cells for o in self._offsets})
        return found

    def add(self, i: int, path: Sequence[Coord]) -> None:
        for t, cells, entry in self._entries(i, path):
            slot = self._by_time[t]
            for cell in cells:
                slot[cell].append(entry)

    def remove(self, i: int, path: Sequence[Coord]) -> None:
        for t, cells, entry in self._entries(i, path):
            slot = self._by_time[t]
            for cell in cells:
                slot[cell].remove(entry)

    def replace(self, i: int, old: Sequence[Coord], new: Sequence[Coord]) -> None:
        """Robot i's path changes from ``old`` to ``new``: only the timesteps that differ are touched."""
        for (t, old_cells, old_entry), (_, new_cells, new_entry) in zip(self._entries(i, old), self._entries(i, new)):
            if old_entry is new_entry or old_entry == new_entry:
                continue
            slot = self._by_time[t]
            for cell in old_cells:
                slot[cell].remove(old_entry)
            for cell in new_cells:
                slot[cell].append(new_entry)

    def for_robot(self, i: int) -> _Others:
        return _Others(self, i)


class _Others:
    """What robot ``me`` may not touch: every other robot's trajectory (as `lowlevel.Reservations`)."""

    def __init__(self, trajectories: _Trajectories, me: int) -> None:
        self.trajectories = trajectories
        self.me = me
        self.horizon = trajectories.horizon
        self.radius = trajectories.radii[me]

    def allows(self, t, source, target, chain, chain_cells) -> bool:
        if t >= self.horizon:
            return True
        slot = self.trajectories._by_time[t]
        known = self.trajectories._conflicts
        radii = self.trajectories.radii
        radius, me = self.radius, self.me
        for cell in self.trajectories.near(chain_cells):
            for other, other_chain, other_cells in slot.get(cell, ()):
                if other == me:
                    continue
                key = (chain_cells, radius, other_cells, radii[other])
                hit = known.get(key)
                if hit is None:
                    hit = known[key] = step_conflict(chain, radius, other_chain, radii[other])
                if hit:
                    return False
        return True


def refine(agents: Sequence[PlanningAgent], paths: Sequence[Sequence[Coord]], deadline: float = math.inf,
           trials: int | None = None) -> list[list[Coord]]:
    """A solution at most as costly as ``paths`` (complete: every path ends on its last target).

    The work budget ``trials`` counts neighbourhoods tried (None: no limit), so that a given
    solution is always refined to the same one; ``deadline`` (wall clock) is only an outer cap.
    With a budget, refining also stops after a quarter of it (at least `FUTILE_TRIALS`) failed in a
    row: in a dense crowd almost every neighbourhood fails, and the rest of the budget would buy
    nothing."""
    left = math.inf if trials is None else trials
    futile_limit = math.inf if trials is None else max(FUTILE_TRIALS, trials // 4)
    futile = 0
    horizon = max(len(path) for path in paths) - 1 + SLACK
    paths = [list(path) + [path[-1]] * (horizon + 1 - len(path)) for path in paths]
    finder = ConflictFinder(agents, horizon)
    positions = finder.positions(paths)   # kept up to date with `paths`, for the conflict queries
    trajectories = _Trajectories(agents, paths, horizon)
    costs = [classic_cost(agent, path) for agent, path in zip(agents, paths)]
    bounds = [lower_bound(agent) for agent in agents]
    worth_detours = DETOURS_ABOVE * sum(bounds)
    shortest: dict[int, list[Coord]] = {}   # robot -> its shortest path alone (computed when first needed)
    for limit, expansions, detours in STAGES:
        improved = True
        failed = set()   # tried in this stage without success: the next stage's larger budget retries them
        # Passes over the robots that lost time, most costly first, until one changes nothing (or time is up).
        while improved and left > 0 and time.perf_counter() <= deadline:
            improved = False
            for d in _losers(costs, bounds, failed, detours):
                if left <= 0 or time.perf_counter() > deadline:
                    break
                last, first = costs[d]
                if last > first:
                    # Pushed off a goal it had reached: it stays there from its first arrival.
                    relief = paths[d][:first + 1] + [paths[d][first]] * (horizon - first)
                elif detours and last > bounds[d] and sum(cost[0] for cost in costs) > worth_detours:
                    # Delayed on its way (possibly since an earlier change in this pass): it takes its
                    # shortest path alone, and the robots in that path's way are replanned around it.
                    if d not in shortest:
                        alone = plan_single(agents[d], horizon).cells[:horizon + 1]
                        shortest[d] = alone + [alone[-1]] * (horizon + 1 - len(alone))
                    relief = shortest[d]
                else:
                    continue   # on its shortest path since an earlier change in this pass
                left -= 1
                trial = _relieved(agents, paths, d, relief, finder, positions, trajectories, costs, limit,
                                  expansions * horizon)
                if trial is None:
                    failed.add(d)
                    futile += 1
                    if futile >= futile_limit:
                        left = 0
                else:
                    paths = trial
                    improved = True
                    futile = 0
    return paths


def _losers(costs: list[tuple[int, int]], bounds: list[int], failed: set[int], detours: bool) -> list[int]:
    """The robots to relieve, cheapest neighbourhoods and largest losses first: those pushed off a goal
    they had reached (the loss since their first arrival), then those delayed on their way (the loss
    against their shortest path alone)."""
    displaced = [(0, first - last, i) for i, (last, first) in enumerate(costs) if last > first and i not in failed]
    delayed = [(1, bounds[i] - last, i) for i, (last, first) in enumerate(costs)
               if detours and last == first and last > bounds[i] and i not in failed]
    return [i for _, _, i in sorted(displaced + delayed)]


def _relieved(agents, paths, d: int, relief: list[Coord], finder: ConflictFinder, positions,
              trajectories: _Trajectories, costs: list[tuple[int, int]], limit: int,
              expansions: int) -> list[list[Coord]] | None:
    """``paths`` with robot d on the cheaper path ``relief`` and the robots in its way replanned, if
    that is complete and cheaper (``costs``, ``positions`` and ``trajectories`` updated); None (nothing
    changed) otherwise."""
    horizon = len(relief) - 1
    trial = list(paths)
    trial[d] = relief
    kept = positions[d].copy()
    positions[d] = finder.positions([trial[d]])[0]
    blockers = sorted({c.b if c.a == d else c.a
                       for c in finder.involving(trial, d, range(len(agents)), positions=positions)})
    positions[d] = kept
    if len(blockers) > limit:
        return None
    before = sum(costs[i][0] for i in (d, *blockers))
    after = classic_cost(agents[d], relief)[0]
    changed = [d]
    trajectories.replace(d, paths[d], trial[d])
    # What the blockers not yet replanned will cost at least (each its own shortest goal sequence).
    still = sum(lower_bound(agents[j]) for j in blockers)
    for j in blockers:
        still -= lower_bound(agents[j])
        trajectories.remove(j, paths[j])
        # Only a path that can still make the neighbourhood cheaper is worth finding: a search that
        # would fail (or find a useless path) stops at that cost instead of exhausting space-time.
        # A parked robot counts in no sum of costs, hence has no such cap.
        cap = before - 1 - after - still if agents[j].goals else horizon
        found = plan_single(agents[j], horizon, trajectories.for_robot(j), expansions, min(cap, horizon))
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
            positions[i] = finder.positions([trial[i]])[0]
        return trial
    for i in changed:   # put the neighbourhood back as it was
        trajectories.replace(i, trial[i], paths[i])
    return None
