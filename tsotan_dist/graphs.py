"""Each robot's own graph Gⁱ: its traversable cells, connectivity and speed.

Distances are counted in *moves* (edges, each of length one move whether
straight or diagonal) and turned into *travel time* in timesteps with the
robot's integer speed: a robot of speed s makes up to s moves per timestep and
must stand on a task cell at an integer timestep to complete it, so a leg of
d moves takes ceil(d / s) timesteps.

The cells and moves live in a `Topology` (tsotan_dist.fields) shared by every
graph of this process with the same map, terrain, connectivity and occupied
cells, and so do its distance fields: a breadth-first search from a cell runs
once however many robots ask. Marking cells occupied moves the graph to the
topology of the new set.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Iterable, Sequence

import numpy as np

from . import fields as shared
from .coords import Coord, as_coord
from .fields import moves_for
from .maps import TERRAIN, GridMap

if TYPE_CHECKING:
    import networkx as nx


@dataclass(frozen=True)
class RobotSpec:
    """What a robot is: where it starts, how big and fast it is, where it may go."""

    id: str
    start: Coord
    radius: float = 0.3
    speed: int = 1
    connectivity: int = 4
    terrain: frozenset[str] = field(default_factory=frozenset)

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not self.id:
            raise ValueError("a robot id must be a non-empty string")
        object.__setattr__(self, "start", as_coord(self.start))
        if not (isinstance(self.radius, (int, float)) and math.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"robot {self.id}: radius must be a positive number, got {self.radius!r}")
        if isinstance(self.speed, bool) or not isinstance(self.speed, int) or self.speed < 1:
            raise ValueError(f"robot {self.id}: speed must be a positive integer (moves per timestep), got {self.speed!r}")
        if self.connectivity not in (4, 8):
            raise ValueError(f"robot {self.id}: connectivity must be 4 or 8, got {self.connectivity!r}")
        terrain = frozenset(self.terrain)
        if not terrain <= TERRAIN:
            raise ValueError(f"robot {self.id}: terrain may only add {sorted(TERRAIN)}, got {sorted(terrain)}")
        object.__setattr__(self, "terrain", terrain)


class RobotGraph:
    """Gⁱ for one robot on one map, with cells that can be marked occupied."""

    def __init__(self, grid: GridMap, connectivity: int = 4, speed: int = 1,
                 terrain: frozenset[str] = frozenset()) -> None:
        if connectivity not in (4, 8):
            raise ValueError(f"connectivity must be 4 or 8, got {connectivity!r}")
        if speed < 1:
            raise ValueError(f"speed must be >= 1, got {speed!r}")
        self.grid = grid
        self.connectivity = connectivity
        self.speed = int(speed)
        self.terrain = frozenset(terrain)
        self.topology = shared.topology(grid, connectivity, self.terrain, frozenset())

    @classmethod
    def for_robot(cls, grid: GridMap, spec: RobotSpec) -> RobotGraph:
        return cls(grid, spec.connectivity, spec.speed, spec.terrain)

    # -- topology -------------------------------------------------------------
    @property
    def mask(self) -> np.ndarray:
        """Read-only ``[y, x]`` mask of traversable cells (a new object whenever the occupied cells change)."""
        return self.topology.mask

    def moves(self) -> tuple[tuple[int, int], ...]:
        return moves_for(self.connectivity)

    @property
    def occupied(self) -> frozenset[Coord]:
        return self.topology.occupied

    def set_occupied(self, cells: Iterable[Coord]) -> bool:
        """Make exactly ``cells`` occupied (impassable); returns whether anything changed."""
        cells = frozenset(c for c in map(as_coord, cells) if self.grid.in_bounds(c))
        if cells == self.topology.occupied:
            return False
        self.topology = shared.topology(self.grid, self.connectivity, self.terrain, cells, previous=self.topology)
        return True

    def mark_occupied(self, cells: Iterable[Coord]) -> bool:
        return self.set_occupied(self.topology.occupied | {as_coord(c) for c in cells})

    def is_traversable(self, cell: Coord) -> bool:
        return self.topology.traversable(self.topology.flat(cell))

    def neighbors(self, cell: Coord) -> list[Coord]:
        """Cells one move away (no corner cutting on diagonals), in row-major order."""
        node = self.topology.flat(cell)
        if node < 0:
            return []
        width = self.grid.width
        return [(i % width, i // width) for i in self.topology.neighbours(node)]

    @property
    def nx_graph(self) -> nx.Graph:
        """Gⁱ as a networkx graph over ``(x, y)`` nodes (built on first use, shared with the topology)."""
        topology = self.topology
        if topology._nx is None:
            import networkx as nx   # only tests and tools want it: agents start without it

            width = self.grid.width
            graph = nx.Graph()
            ys, xs = np.nonzero(topology.mask)
            graph.add_nodes_from(zip(xs.tolist(), ys.tolist()))
            for offset, allowed in topology.steps:
                for a in np.flatnonzero(allowed).tolist():
                    if offset > 0:   # each undirected edge once
                        graph.add_edge((a % width, a // width), ((a + offset) % width, (a + offset) // width))
            topology._nx = graph
        return topology._nx

    # -- distances --------------------------------------------------------------
    @property
    def unreachable(self) -> int:
        """The value that marks an unreachable cell in `compact_fields`."""
        return self.topology.unreachable

    def compact_fields(self, sources: Sequence[Coord]) -> list[np.ndarray]:
        """Move counts from each source as flat read-only arrays over ``y * width + x`` in the
        topology's compact dtype (`unreachable` where nothing leads), shared with every graph
        of the same shape."""
        return self.topology.fields([self.topology.flat(as_coord(s)) for s in sources])

    def distance_fields(self, sources: Iterable[Coord]) -> list[np.ndarray]:
        """Move counts ``[y, x]`` as floats from each source (``inf`` where unreachable).

        Float views of the compact fields, made on demand: a view is shared while
        someone holds it and costs no memory after.
        """
        topology = self.topology
        return [topology.view(topology.flat(as_coord(s))) for s in sources]

    def distance_field(self, source: Coord) -> np.ndarray:
        return self.distance_fields([source])[0]

    def moves_between(self, a: Coord, b: Coord) -> float:
        """Shortest number of moves from ``a`` to ``b`` (``inf`` if unreachable).

        The graph is undirected, so the field of either end answers; ``b``'s is
        used, because callers ask for distances to goals and tasks, whose fields
        are reused, from robot cells, which change.
        """
        topology = self.topology
        target = topology.flat(as_coord(a))
        if target < 0:
            return math.inf
        moves = int(topology.fields([topology.flat(as_coord(b))])[0][target])
        return math.inf if moves == topology.unreachable else float(moves)

    def travel_time(self, moves: float | np.ndarray) -> float | np.ndarray:
        """Timesteps needed for ``moves`` moves at this robot's speed."""
        return np.ceil(np.asarray(moves, dtype=float) / self.speed) if isinstance(moves, np.ndarray) \
            else (math.inf if math.isinf(moves) else float(math.ceil(moves / self.speed)))

    def path(self, a: Coord, b: Coord) -> list[Coord]:
        """A shortest direct path of single moves from ``a`` to ``b``, both included; [] if unreachable."""
        a, b = as_coord(a), as_coord(b)
        topology = self.topology
        field_ = topology.fields([topology.flat(b)])[0]
        start = topology.flat(a)
        if not topology.traversable(start) or field_[start] == topology.unreachable:
            return []
        width = self.grid.width
        path = [a]
        cell = a
        while cell != b:
            here = int(field_[cell[1] * width + cell[0]])
            # The first neighbour one move closer, in fixed move order: deterministic.
            cell = next(n for n in self.neighbors(cell) if int(field_[n[1] * width + n[0]]) == here - 1)
            path.append(cell)
        return path
