"""One timestep of MAPF_T actions for every robot: priority inheritance (PIBT) over cells, headings costed.

Each robot picks the cell it will stand on next among its four neighbours and its own cell, cheapest first,
a neighbour in direction d costing ``turns to face d + 1 + dist((neighbour, d), goal)`` and staying
``1 + dist((cell, heading), goal)`` (distances over (cell, heading), `HeadingDistances`; with a ``guide``, e.g. the one-way lanes of
`guidance.HighwayDistances`, a turn or a wait costs its ``along`` units, the forward move its lane cost, dist the
guide's table). In priority order a
robot takes the first free cell; if another robot stands there and has not chosen yet, that robot must move
out first (priority inheritance) and may not take its pusher's cell (no swap); if it cannot, it stays and
the pusher tries its next cell. A chosen neighbour the robot does not face is turned towards (R or C), and chosen
afresh next timestep (the Start-Kit's default planner keeps it reserved until reached; on RANDOM-01 that
finished fewer tasks here, 514-532 against 531-546 over three seeds). A robot that stays turns in place when that brings it closer to its goal.
Then a forward move into a cell whose robot does not move forward out of it is cancelled (a wait), which
may cancel the robots behind it; a last pass cancels forward moves until no two robots share a cell or swap,
so every answer is valid by construction.

Cells of equal cost and turns are tried in a random order (a fixed order by cell number jammed RANDOM-02:
682 tasks against 736). Priority: timesteps since the robot's goal last changed, plus ``DEAD_END_BONUS`` for a busy robot in a dead
end (the Start-Kit's default planner adds 10; a bonus that elapsed time can outgrow let a robot wanting into
a dead end block the one leaving it for good, measured on RANDOM-01 at 50 robots); robots with no task lowest; ties broken by a per-robot
random fraction drawn once from the seeded generator. A robot with no task standing in a dead end is given
the nearest junction (a cell with three free neighbours or more) as its goal: pushed, it could only leave
through its pusher's cell, so a robot whose errand is that dead end would wait for it for ever (seen in
makespan mode on RANDOM-01, where most robots end idle: 4 of 600 tasks never done). Like every PIBT it is not complete: two robots meeting
head-on in a long corridor can wait for each other.
"""

from __future__ import annotations

import sys

import numpy as np

from ..paths.heading import HeadingDistances, HeadingGrid

DEAD_END_BONUS = 1e6    # a busy robot in a dead end goes first: only it can let the robot behind it in
_FREE_COST = 0          # a robot with no task: staying costs nothing, a move costs its turns + 1


def _nearest_junction(grid: HeadingGrid, degree: np.ndarray) -> list[int]:
    """For every cell, the nearest cell with three or more free neighbours (-1 if none is reachable):
    where a robot with no task in a dead end goes, so that it cannot wall in an errand there."""
    way_out = [-1] * grid.size
    frontier = [c for c in range(grid.size) if grid.free[c] and degree[c] >= 3]
    for c in frontier:
        way_out[c] = c
    neighbours = grid.forward_cell.reshape(-1, 4).tolist()
    while frontier:
        nxt = []
        for c in frontier:
            for v in neighbours[c]:
                if v >= 0 and way_out[v] == -1:
                    way_out[v] = way_out[c]
                    nxt.append(v)
        frontier = nxt
    return way_out


class HeadingPIBT:
    """Per-timestep planner; keeps priorities between calls."""

    def __init__(self, grid: HeadingGrid, distances: HeadingDistances, team_size: int,
                 rng: np.random.Generator, guide=None) -> None:
        self.grid, self.distances = grid, distances
        # what the robots steer by: the distances themselves, or a guidance (`guidance.HighwayDistances`)
        self.guide = guide if guide is not None else distances
        self._unit = getattr(self.guide, "along", 1)
        forward_cost = getattr(self.guide, "forward_cost", None)
        self._fcost = forward_cost.tolist() if forward_cost is not None else [1] * (grid.size * 4)
        self.tie = rng.random(team_size)
        self.rng = rng
        self.elapsed = np.zeros(team_size)
        self.last_goal = [-2] * team_size
        self._front = grid.forward_cell.tolist()
        degree = (grid.forward_cell.reshape(-1, 4) >= 0).sum(axis=1)
        self._dead_end = (degree == 1).astype(float)
        self._way_out = _nearest_junction(grid, degree)
        sys.setrecursionlimit(max(sys.getrecursionlimit(), 4 * team_size + 1000))

    def _costs(self, cell: int, heading: int, goal: int) -> list[tuple[int, int, int]]:
        """(cost, turns, cell) of every next cell, the robot's own cell included."""
        front = self._front
        table = self.guide.table(goal) if goal >= 0 else None
        unit, fcost = self._unit, self._fcost
        out = []
        for d in range(4):
            nxt = front[cell * 4 + d]
            if nxt < 0:
                continue
            turns = (1, 0, 1, 2)[(d - heading + 1) % 4]      # 0 ahead, 1 either side, 2 behind
            rest = int(table[nxt * 4 + d]) if table is not None else _FREE_COST
            out.append((turns * unit + fcost[cell * 4 + d] + rest, turns, nxt))
        stay = unit + int(table[cell * 4 + heading]) if table is not None else _FREE_COST
        out.append((stay, 3, cell))
        return out

    def plan(self, cells: list[int], headings: list[int], goals: list[int]) -> list[str]:
        n = len(cells)
        goals = [self._way_out[cells[r]] if g < 0 and self._dead_end[cells[r]] else g for r, g in enumerate(goals)]
        for r in range(n):
            if goals[r] != self.last_goal[r]:
                self.elapsed[r] = 0
                self.last_goal[r] = goals[r]
            elif goals[r] >= 0:
                self.elapsed[r] += 1
        busy = np.array(goals) >= 0
        priority = np.where(busy, self.elapsed + self.tie + DEAD_END_BONUS * self._dead_end[cells], self.tie - 1.0)
        order = np.argsort(-priority, kind="stable").tolist()
        occupant = {cell: r for r, cell in enumerate(cells)}
        reserved: dict[int, int] = {}
        nxt = [-1] * n

        def pibt(i: int, pusher: int) -> bool:
            here = cells[i]
            options = self._costs(here, headings[i], goals[i])
            shuffle = self.rng.random(len(options))
            for *_, v in sorted((cost, turns, shuffle[j], v) for j, (cost, turns, v) in enumerate(options)):
                if v in reserved:
                    continue
                if pusher >= 0 and v == cells[pusher]:
                    continue
                k = occupant.get(v, -1)
                if k >= 0 and k != i and nxt[k] == here:
                    continue                                    # k moves into our cell: no swap
                reserved[v] = i
                nxt[i] = v
                if k >= 0 and k != i and nxt[k] == -1 and not pibt(k, i):
                    continue                                    # k could not leave; it keeps v
                return True
            nxt[i] = here
            reserved[here] = i
            return False

        for r in order:
            if nxt[r] == -1:
                pibt(r, -1)
        actions = [self._action(r, cells[r], headings[r], nxt[r], goals[r]) for r in range(n)]
        self._cancel_blocked(cells, headings, actions)
        self._repair(cells, headings, actions)
        return actions

    def _action(self, r: int, cell: int, heading: int, target: int, goal: int) -> str:
        if target == cell:
            if goal < 0:
                return "W"
            table = self.guide.table(goal)
            now = int(table[cell * 4 + heading])
            right, left = int(table[cell * 4 + (heading + 1) % 4]), int(table[cell * 4 + (heading + 3) % 4])
            best = min(right, left)
            if best < now:
                return "R" if right <= left else "C"
            return "W"
        if self._front[cell * 4 + heading] == target:
            return "F"
        d = next(d for d in range(4) if self._front[cell * 4 + d] == target)
        return "C" if (d - heading) % 4 == 3 else "R"

    def _cancel_blocked(self, cells: list[int], headings: list[int], actions: list[str]) -> None:
        """A forward move into a cell whose robot does not move forward out of it becomes a wait."""
        occupant = {cell: r for r, cell in enumerate(cells)}
        state = [0] * len(cells)           # 0 unknown, 1 in progress, 2 moves, 3 stays

        for start in range(len(cells)):
            if actions[start] != "F" or state[start]:
                continue
            chain = []
            r = start
            verdict = None
            while True:
                if actions[r] != "F":
                    verdict = False
                    break
                if state[r] == 2 or state[r] == 1:           # known mover, or a cycle of forward moves
                    verdict = True
                    break
                if state[r] == 3:
                    verdict = False
                    break
                state[r] = 1
                chain.append(r)
                ahead = occupant.get(self._front[cells[r] * 4 + headings[r]], -1)
                if ahead < 0:
                    verdict = True
                    break
                r = ahead
            for robot in chain:
                state[robot] = 2 if verdict else 3
                if not verdict:
                    actions[robot] = "W"

    def _repair(self, cells: list[int], headings: list[int], actions: list[str]) -> None:
        """Cancel forward moves until the set is valid (a guard: the steps above should leave nothing)."""
        while True:
            nxt = [self._front[cells[r] * 4 + headings[r]] if a == "F" else cells[r] for r, a in enumerate(actions)]
            bad = set()
            seen: dict[int, int] = {}
            for r, cell in enumerate(nxt):
                if cell in seen:
                    bad.update((r, seen[cell]))
                seen[cell] = r
            where = {cell: r for r, cell in enumerate(cells)}
            for r, cell in enumerate(nxt):
                k = where.get(cell, -1)
                if k >= 0 and k != r and nxt[k] == cells[r]:
                    bad.update((r, k))
            movers = [r for r in bad if actions[r] == "F"]
            if not movers:
                return
            for r in movers:
                actions[r] = "W"
