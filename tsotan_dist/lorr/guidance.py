"""Guidance for the planner on crowded maps: one-way "highway" costs over (cell, heading), as distance tables.

Robots going opposite ways along one row meet head-on, and a one-timestep planner can only make one of
them wait or detour. `HighwayDistances` makes every row and column of the grid a preferred one-way lane,
alternating (even rows east, odd rows west, even columns south, odd columns north), and costs a forward
move against its lane ``against`` units, along it ``along``; a turn costs ``along`` units. Its tables
answer the cheapest such cost from every (cell, heading) to a goal cell (any arrival heading): Dijkstra
over the reversed state graph (scipy), cached per goal (`GoalTables`) like `HeadingDistances`.
The planner steers by these costs; the schedulers and Omega keep the true action counts.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from ..paths.heading import UNREACHABLE, GoalTables, HeadingGrid


ALONG, AGAINST = 1, 3      # measured on RANDOM-01..03 against 2,3 / 1,2 / 1,4 / 1,5 (docs/lorr.md)


class HighwayDistances(GoalTables):
    def __init__(self, grid: HeadingGrid, along: int = ALONG, against: int = AGAINST, capacity: int = 4096) -> None:
        super().__init__(grid, capacity)
        self.along, self.against = along, against
        n = grid.size * 4
        states = np.arange(n)
        cell, heading = states // 4, states % 4
        row, col = cell // grid.cols, cell % grid.cols
        # preferred heading of a move along a row (E/W) or a column (S/N)
        lane = np.where(heading % 2 == 0, np.where(row % 2 == 0, 0, 2), np.where(col % 2 == 0, 1, 3))
        self.forward_cost = np.where(lane == heading, along, against).astype(np.int64)
        ok = grid.forward >= 0
        src = np.concatenate([states[ok], states, states])
        dst = np.concatenate([grid.forward[ok], cell * 4 + (heading + 1) % 4, cell * 4 + (heading + 3) % 4])
        weight = np.concatenate([self.forward_cost[ok], np.full(n, along), np.full(n, along)]).astype(float)
        # reversed graph: an edge dst -> src, so that a search from the goal's states gives costs to the goal
        self._reverse = csr_matrix((weight, (dst, src)), shape=(n, n))

    def _search(self, goal: int) -> np.ndarray:
        """Dijkstra from the goal's four states over the reversed, lane-weighted state graph."""
        dist = np.full(self.grid.size * 4, UNREACHABLE, dtype=np.int32)
        costs = dijkstra(self._reverse, directed=True, indices=list(range(goal * 4, goal * 4 + 4)), min_only=True)
        reached = np.isfinite(costs)
        dist[reached] = costs[reached].astype(np.int32)
        return dist
