"""The state graphs the flat LaCAM/PIBT core searches (`flatcore`): what a robot's state is, where one
timestep can take it, and how far each state is from a target cell.

Conflicts stay on cells: the core only ever compares ``cell_of[state]``, so two robots meet when they
are on one cell at one time (vertex) or exchange two cells (swap), whatever their headings.

- `CellStates` (motion ``"grid"``, today's model): a state is a free cell, its neighbours the graph's
  moves in ``graph.moves()`` order; the distance to a target is the graph's own distance field.
- `HeadingStates` (motion ``"rotate"``, the MAPF_T model of `heading.py`): a state is (free cell,
  heading), numbered ``compact_cell * 4 + heading`` (0 E, 1 S, 2 W, 3 N); its neighbours are one cell
  forward (when that cell is free), a 90-degree turn clockwise and one counter-clockwise. Waiting is
  the core's own last candidate in both. The distance from a state to a target cell is the fewest
  actions to stand on it with any heading (`heading.HeadingDistances`): turns cost a timestep, so it
  is never below the grid distance, and it is a lower bound on any rotate path (hence on the SOC).

Both number the free cells in the order of ``np.flatnonzero(mask)`` (``cells[compact]`` is the full
index ``y * width + x``), so cell arrays of the core have one slot per free cell.
"""

from __future__ import annotations

import weakref
from typing import Sequence

import numpy as np

from ..coords import Coord
from ..graphs import RobotGraph
from .heading import UNREACHABLE, HeadingDistances, HeadingGrid

# What the core's distance fields hold for "no way there": far above any real distance, and a few
# of them still add up inside int32.
FAR = 1 << 30
MOTIONS = ("grid", "rotate")


class CellStates:
    """Motion ``"grid"``: one state per free cell of a graph (see the module docstring)."""

    heading = False

    def __init__(self, graph: RobotGraph) -> None:
        self.graph = graph
        width = graph.grid.width
        mask = graph.mask.ravel()
        cells = np.flatnonzero(mask)
        self.cells = cells
        compact = np.full(mask.size, -1, dtype=np.int64)
        compact[cells] = np.arange(len(cells))
        self.compact = compact
        height = mask.size // width
        xs, ys = cells % width, cells // width
        moves = graph.moves()
        nbr = np.full((len(cells), len(moves)), -1, dtype=np.int32)
        deg = np.zeros(len(cells), dtype=np.int32)
        for dx, dy in moves:   # neighbours in the graph's move order, packed to the front
            nx, ny = xs + dx, ys + dy
            inside = (nx >= 0) & (nx < width) & (ny >= 0) & (ny < height)
            target = np.where(inside, compact[np.where(inside, ny * width + nx, 0)], -1)
            ok = target >= 0
            nbr[ok, deg[ok]] = target[ok]
            deg[ok] += 1
        self.nbr, self.deg = nbr, deg
        self.cell_of = np.arange(len(cells), dtype=np.int32)

    def state(self, index: int, heading: int = 0) -> int:
        """The state of a robot on full cell index ``index`` (the heading is ignored)."""
        return int(self.compact[index])

    def target(self, cell: Coord) -> int:
        """The compact cell the core compares ``cell_of[state]`` with."""
        return int(self.compact[cell[1] * self.graph.grid.width + cell[0]])

    def rows(self, targets: Sequence[Coord]) -> np.ndarray:
        """``dist[row, state]`` to each target (int32, `FAR` where unreachable)."""
        graph, cells = self.graph, self.cells
        fields = graph.compact_fields(list(targets))
        dist = np.empty((len(targets), len(cells)), dtype=np.int32)
        for r, field in enumerate(fields):
            row = field[cells].astype(np.int32)
            row[field[cells] == graph.unreachable] = FAR
            dist[r] = row
        return dist

    def decode(self, states: np.ndarray) -> tuple[list[int], list[int] | None]:
        """Full cell indices (and headings: None for this motion) of an array of states."""
        return self.cells[states].tolist(), None


class HeadingStates(CellStates):
    """Motion ``"rotate"``: one state per (free cell, heading) (see the module docstring)."""

    heading = True

    def __init__(self, graph: RobotGraph) -> None:
        super().__init__(graph)
        width = graph.grid.width
        mask = graph.mask.ravel()
        self.grid = HeadingGrid(mask, mask.size // width, width)
        self.distances = HeadingDistances(self.grid)
        n = len(self.cells)
        states = np.arange(4 * n)
        cell, heading = states // 4, states % 4
        ahead = self.grid.forward_cell[self.cells[cell] * 4 + heading]
        forward = np.where(ahead >= 0, self.compact[np.maximum(ahead, 0)] * 4 + heading, -1)
        nbr = np.full((4 * n, 3), -1, dtype=np.int32)
        deg = np.zeros(4 * n, dtype=np.int32)
        ok = forward >= 0
        nbr[ok, 0] = forward[ok]
        deg[ok] = 1
        # The two turns, packed after the forward move where there is one.
        nbr[states, deg] = cell * 4 + (heading + 1) % 4
        nbr[states, deg + 1] = cell * 4 + (heading + 3) % 4
        self.nbr, self.deg = nbr, deg + 2
        self.cell_of = cell.astype(np.int32)

    def state(self, index: int, heading: int = 0) -> int:
        return int(self.compact[index]) * 4 + int(heading)

    def rows(self, targets: Sequence[Coord]) -> np.ndarray:
        width = self.graph.grid.width
        full = (self.cells[:, None] * 4 + np.arange(4)[None, :]).ravel()
        dist = np.empty((len(targets), full.size), dtype=np.int32)
        for r, cell in enumerate(targets):
            row = self.distances.table(cell[1] * width + cell[0])[full]
            dist[r] = np.where(row == UNREACHABLE, FAR, row)
        return dist

    def decode(self, states: np.ndarray) -> tuple[list[int], list[int] | None]:
        states = np.asarray(states)
        return self.cells[states // 4].tolist(), (states % 4).tolist()


_CACHE: weakref.WeakKeyDictionary[RobotGraph, dict[str, CellStates]] = weakref.WeakKeyDictionary()


def state_graph(graph: RobotGraph, motion: str = "grid") -> CellStates:
    """The cached state graph of ``graph`` for ``motion`` (rebuilt if the graph's mask changed)."""
    if motion not in MOTIONS:
        raise ValueError(f"unknown motion {motion!r}; choose from {MOTIONS}")
    per = _CACHE.setdefault(graph, {})
    found = per.get(motion)
    if found is None or found.mask is not graph.mask:
        found = (HeadingStates if motion == "rotate" else CellStates)(graph)
        found.mask = graph.mask
        per[motion] = found
    return found
