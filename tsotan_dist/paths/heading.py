"""Motion with a heading (LoRR's MAPF_T): a robot's state is (cell, heading); each timestep it does one action.

Headings are 0 east, 1 south, 2 west, 3 north (the Start-Kit's order); cells are ``row * cols + col``.
Actions: ``F`` one cell forward in its heading, ``R`` turn clockwise, ``C`` turn counter-clockwise, ``W`` wait.
A forward move into an obstacle or off the grid is not allowed (the Start-Kit reports it as "unallowed move").

`HeadingDistances` answers the fewest actions from any (cell, heading) to a goal cell, arriving with any
heading: one backward breadth-first search per goal over the 4 * cells states, one frontier layer at a time
on numpy arrays, cached per goal (least recently used goals dropped past ``capacity``).
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

HEADINGS = "ESWN"
ACTIONS = "FRCW"
UNREACHABLE = np.iinfo(np.int32).max


class HeadingGrid:
    """The free cells of a rows x cols grid and what each action does on it."""

    def __init__(self, free: np.ndarray, rows: int, cols: int) -> None:
        free = np.asarray(free, dtype=bool).reshape(-1)
        if free.size != rows * cols:
            raise ValueError(f"free has {free.size} cells, a {rows}x{cols} grid has {rows * cols}")
        self.free, self.rows, self.cols = free, rows, cols
        self.size = rows * cols
        # forward[state]: the state one F reaches from state = cell * 4 + heading, or -1 if not allowed.
        cells = np.arange(self.size)
        row, col = cells // cols, cells % cols
        forward = np.full((self.size, 4), -1, dtype=np.int64)
        targets = (cells + 1, cells + cols, cells - 1, cells - cols)
        inside = (col + 1 < cols, row + 1 < rows, col > 0, row > 0)
        for heading in range(4):
            ok = inside[heading] & free
            ok[ok] &= free[targets[heading][ok]]
            forward[ok, heading] = targets[heading][ok] * 4 + heading
        self.forward = forward.reshape(-1)
        self.forward_cell = np.where(self.forward >= 0, self.forward // 4, -1)

    def front(self, cell: int, heading: int) -> int:
        """The cell ahead, or -1 when a forward move is not allowed."""
        return int(self.forward_cell[cell * 4 + heading])

    def step(self, cell: int, heading: int, action: str) -> tuple[int, int] | None:
        """The state after one action, or None for a forward move that is not allowed."""
        if action == "F":
            ahead = self.front(cell, heading)
            return None if ahead < 0 else (ahead, heading)
        if action == "R":
            return cell, (heading + 1) % 4
        if action == "C":
            return cell, (heading + 3) % 4
        if action in ("W", "T"):
            return cell, heading
        raise ValueError(f"unknown action {action!r} (expected one of F, R, C, W, T)")

    def successors(self, cell: int, heading: int) -> list[tuple[str, int, int]]:
        """(action, cell, heading) for every allowed action."""
        out = []
        for action in ACTIONS:
            nxt = self.step(cell, heading, action)
            if nxt is not None:
                out.append((action, *nxt))
        return out


class GoalTables:
    """Distance tables over (cell, heading) states to goal cells, one per goal, the last ``capacity``
    kept; a subclass says how one is searched (`_search`)."""

    def __init__(self, grid: HeadingGrid, capacity: int = 4096) -> None:
        self.grid = grid
        self.capacity = capacity
        self._tables: OrderedDict[int, np.ndarray] = OrderedDict()
        self.searches = 0

    def _search(self, goal: int) -> np.ndarray:
        """dist[cell * 4 + heading] to the free cell ``goal`` (int32, UNREACHABLE where no path)."""
        raise NotImplementedError

    def table(self, goal: int) -> np.ndarray:
        """dist[cell * 4 + heading] to ``goal`` (int32, UNREACHABLE where no path); read-only."""
        found = self._tables.get(goal)
        if found is not None:
            self._tables.move_to_end(goal)
            return found
        if 0 <= goal < self.grid.size and self.grid.free[goal]:
            dist = self._search(goal)
        else:
            dist = np.full(self.grid.size * 4, UNREACHABLE, dtype=np.int32)
        dist.setflags(write=False)
        self.searches += 1
        self._tables[goal] = dist
        if len(self._tables) > self.capacity:
            self._tables.popitem(last=False)
        return dist

    def distance(self, cell: int, heading: int, goal: int) -> int:
        return int(self.table(goal)[cell * 4 + heading])


class HeadingDistances(GoalTables):
    """Fewest actions from (cell, heading) to a goal cell, best over arrival headings; cached per goal."""

    def __init__(self, grid: HeadingGrid, capacity: int = 4096) -> None:
        super().__init__(grid, capacity)
        n = grid.size * 4
        states = np.arange(n)
        # Backward edges: who reaches state s in one action. F: the unique state whose forward is s;
        # R: (cell, heading - 1); C: (cell, heading + 1).
        self._back_forward = np.full(n, -1, dtype=np.int64)
        ok = grid.forward >= 0
        self._back_forward[grid.forward[ok]] = states[ok]
        cell, heading = states // 4, states % 4
        self._back_turns = np.stack([cell * 4 + (heading + 3) % 4, cell * 4 + (heading + 1) % 4])

    def _search(self, goal: int) -> np.ndarray:
        """Breadth-first over the backward edges from the goal's four states."""
        dist = np.full(self.grid.size * 4, UNREACHABLE, dtype=np.int32)
        frontier = np.arange(goal * 4, goal * 4 + 4)
        dist[frontier] = 0
        level = 0
        while frontier.size:
            level += 1
            back = np.concatenate([self._back_forward[frontier], self._back_turns[0][frontier],
                                   self._back_turns[1][frontier]])
            back = back[back >= 0]
            back = np.unique(back[dist[back] == UNREACHABLE])
            dist[back] = level
            frontier = back
        return dist

    def cell_distance(self, start: int, goal: int) -> int:
        """Fewest actions from ``start`` facing its best heading (a lower bound for any arrival heading)."""
        return int(self.table(goal)[start * 4:start * 4 + 4].min())
