"""What one timestep can do on a robot's graph: the canonical move chains.

A robot of speed s moves in one timestep from cell a to any cell b at most s
moves away. The cells it passes through are fixed by one rule, shared with
the validator: it takes d = dist(a, b) moves, and from each cell it steps to
the first neighbour, in ``graph.moves()`` order, that is one move closer to b.
Waiting is the chain ``(a,)``.

`MoveTable` holds these chains per cell with integer cell indices
(``y * width + x``), built lazily and cached per graph (rebuilt when the graph's
occupied cells change, since that replaces ``graph.mask``).
"""

from __future__ import annotations

import weakref
from collections import deque

import numpy as np

from ..coords import Coord
from ..graphs import RobotGraph


class MoveTable:
    """Successor moves of every cell of one graph, with their chains."""

    def __init__(self, graph: RobotGraph) -> None:
        self.graph = graph
        self.mask = graph.mask
        self.width = graph.grid.width
        self.speed = graph.speed
        self._steps: dict[int, list[Coord]] = {}
        self._moves: dict[int, list[tuple[int, tuple[Coord, ...], tuple[int, ...]]]] = {}
        self._flat: dict[Coord, np.ndarray] = {}
        self._hops: dict[Coord, dict[Coord, Coord]] = {}   # per goal: the next cell of shortest_path

    def index(self, cell: Coord) -> int:
        return cell[1] * self.width + cell[0]

    def cell(self, index: int) -> Coord:
        y, x = divmod(index, self.width)
        return (x, y)

    def _neighbours(self, cell: Coord) -> list[Coord]:
        here = self.index(cell)
        found = self._steps.get(here)
        if found is None:
            allowed = set(self.graph.neighbors(cell))
            found = [(cell[0] + dx, cell[1] + dy) for dx, dy in self.graph.moves()
                     if (cell[0] + dx, cell[1] + dy) in allowed]
            self._steps[here] = found
        return found

    def _local_distances(self, source: Coord) -> dict[Coord, int]:
        distance = {source: 0}
        queue = deque([source])
        while queue:
            cell = queue.popleft()
            if distance[cell] == self.speed:
                continue
            for nxt in self._neighbours(cell):
                if nxt not in distance:
                    distance[nxt] = distance[cell] + 1
                    queue.append(nxt)
        return distance

    def chain(self, a: Coord, b: Coord) -> tuple[Coord, ...] | None:
        """The canonical chain from a to b, or None when b is more than one step away."""
        if a == b:
            return (a,)
        to_b = self._local_distances(b)
        if a not in to_b:
            return None
        chain = [a]
        while chain[-1] != b:
            left = to_b[chain[-1]]
            chain.append(next(n for n in self._neighbours(chain[-1]) if to_b.get(n) == left - 1))
        return tuple(chain)

    def flat_field(self, goal: Coord) -> np.ndarray:
        """Moves to ``goal`` from every cell index (``inf`` where unreachable), cached."""
        found = self._flat.get(goal)
        if found is None:
            found = self.graph.distance_field(goal).ravel()
            self._flat[goal] = found
        return found

    def shortest_path(self, a: Coord, b: Coord) -> list[Coord]:
        """A shortest path of single moves a .. b along the goal's cached distance field
        (the same choice rule as ``RobotGraph.path``: first neighbour one move closer).
        Each cell's next step towards b is remembered: paths to one goal share their tails."""
        hops = self._hops.setdefault(b, {})
        field = None
        path = [a]
        while path[-1] != b:
            here = path[-1]
            step = hops.get(here)
            if step is None:
                if field is None:
                    field = self.graph.distance_field(b)
                left = field[here[1], here[0]] - 1
                step = next(n for n in self._neighbours(here) if field[n[1], n[0]] == left)
                hops[here] = step
            path.append(step)
        return path

    def moves_from(self, index: int) -> list[tuple[int, tuple[Coord, ...], tuple[int, ...]]]:
        """``(destination, chain cells, chain indices)`` for every one-step move from a cell, waiting first."""
        found = self._moves.get(index)
        if found is None:
            a = self.cell(index)
            found = [(index, (a,), (index,))]
            if self.speed == 1:
                for b in self._neighbours(a):
                    found.append((self.index(b), (a, b), (index, self.index(b))))
            else:
                for b in sorted(self._local_distances(a), key=self.index):
                    if b != a:
                        chain = self.chain(a, b)
                        found.append((self.index(b), chain, tuple(self.index(c) for c in chain)))
            self._moves[index] = found
        return found


_TABLES: weakref.WeakKeyDictionary[RobotGraph, MoveTable] = weakref.WeakKeyDictionary()


def move_table(graph: RobotGraph) -> MoveTable:
    """The cached `MoveTable` of a graph, rebuilt if its occupied cells changed."""
    table = _TABLES.get(graph)
    if table is None or table.mask is not graph.mask:
        table = MoveTable(graph)
        _TABLES[graph] = table
    return table


def chain_between(table: MoveTable, a: Coord, b: Coord) -> tuple[Coord, ...]:
    """The canonical chain of the step a -> b; raises ValueError when b is not one step from a."""
    if a == b:
        return (a,)
    if table.speed == 1:
        return (a, b)
    chain = table.chain(a, b)
    if chain is None:
        raise ValueError(f"{b} is not one step from {a} at speed {table.speed}")
    return chain
