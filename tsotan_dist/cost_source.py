"""Where the policy gets cost matrices from: a `CostSource`.

In the one-process simulator every robot's graph lives in the same process
(`LocalCostSource`); in the Zenoh deployment each robot process answers the
same `CostRequest` with `robot_matrix` on its own graph, and the coordinator's
source gathers the replies. Both run `robot_matrix`, so both give the same
matrices.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Protocol

import numpy as np

from .coords import Coord, as_coord
from .costs import complete_costs, modified_costs
from .graphs import RobotGraph
from .shared_block import SharedBlockMatrix


@dataclass(frozen=True)
class RouteStart:
    """Where one robot's route starts: its current cell (complete matrix), or its
    last assigned task with the remaining path cost (modified matrix)."""

    cell: Coord
    remaining_cost: float = 0.0
    modified: bool = False
    standing: Coord | None = None   # where the robot stands now; None: at `cell`

    def __post_init__(self) -> None:
        object.__setattr__(self, "cell", as_coord(self.cell))
        object.__setattr__(self, "standing", self.cell if self.standing is None else as_coord(self.standing))
        if not (np.isfinite(self.remaining_cost) and self.remaining_cost >= 0):
            raise ValueError(f"remaining cost must be finite and >= 0, got {self.remaining_cost!r}")


@dataclass(frozen=True)
class CostRequest:
    """One round of cost generation: the task cells (columns 1..M) and each asked robot's route start.

    ``tasks`` are the tasks' first errands; ``tails[k]`` task k's errands after its first, or ``()``
    when every task is one cell (tsotan_dist/errands.py)."""

    round: int
    tasks: tuple[Coord, ...]
    starts: Mapping[str, RouteStart]
    occupied: tuple[Coord, ...] = field(default=())
    tails: tuple[tuple[Coord, ...], ...] = field(default=())

    def __post_init__(self) -> None:
        object.__setattr__(self, "tasks", tuple(as_coord(c) for c in self.tasks))
        object.__setattr__(self, "occupied", tuple(sorted(as_coord(c) for c in self.occupied)))
        tails = tuple(tuple(as_coord(c) for c in tail) for tail in self.tails)
        if tails and len(tails) != len(self.tasks):
            raise ValueError(f"tails needs one entry per task ({len(self.tasks)}), got {len(tails)}")
        object.__setattr__(self, "tails", tails if any(tails) else ())

    @classmethod
    def of_checked(cls, round: int, tasks: tuple[Coord, ...], starts: Mapping[str, RouteStart],
                   occupied: tuple[Coord, ...], tails: tuple[tuple[Coord, ...], ...] = ()) -> CostRequest:
        """A request whose cells are already tuples of two ints (a decoder checked them): built without
        checking each cell again, which is most of an agent's decode at fleet size."""
        request = object.__new__(cls)
        for name, value in (("round", round), ("tasks", tasks), ("starts", starts),
                            ("occupied", tuple(sorted(occupied))), ("tails", tails if any(tails) else ())):
            object.__setattr__(request, name, value)
        return request


class CostSource(Protocol):
    def gather(self, request: CostRequest) -> dict[str, np.ndarray]:
        """Matrices of the robots that answered, by robot id (a robot that did not answer is absent)."""
        ...


def occupy(graph: RobotGraph, request: CostRequest, robot_id: str) -> RouteStart:
    """Apply the request's occupied cells to the robot's graph; returns its route start.

    The robot's own current cell is never blocked for itself (it may be listed
    as occupied by a robot that failed next to it a moment ago, but not where
    it stands)."""
    start = request.starts[robot_id]
    graph.set_occupied(c for c in request.occupied if c != start.standing)
    return start


def robot_matrix(graph: RobotGraph, request: CostRequest, robot_id: str) -> np.ndarray:
    """One robot's answer to `request`, computed on its own graph (occupied cells applied first, `occupy`):
    the dense matrix a robot process sends."""
    return np.asarray(robot_costs(graph, request, robot_id))


def robot_costs(graph: RobotGraph, request: CostRequest, robot_id: str) -> SharedBlockMatrix:
    """`robot_matrix` with its task rows shared by every robot of the same graph shape in this process."""
    start = occupy(graph, request, robot_id)
    if start.modified:
        return modified_costs(graph, start.cell, start.remaining_cost, request.tasks, request.tails)
    return complete_costs(graph, start.cell, request.tasks, request.tails)


class LocalCostSource:
    """Every robot's graph in this process: the simulator's cost source. Its matrices share their task
    rows per graph shape (tsotan_dist/shared_block.py): one block a round, not one per robot."""

    def __init__(self, graphs: Mapping[str, RobotGraph]) -> None:
        self.graphs = dict(graphs)

    def gather(self, request: CostRequest) -> dict[str, np.ndarray]:
        return {robot_id: robot_costs(self.graphs[robot_id], request, robot_id)
                for robot_id in request.starts if robot_id in self.graphs}
