"""Cost generation (the paper's section V-A): each robot's matrix of direct-path travel times.

A robot's matrix is (M+1)x(M+1): index 0 is where its route starts, indices
1..M the tasks. Entry [j, k] is the robot's travel time from j to k on its own
graph Gⁱ; column 0 is zero because routes are open (nobody returns to the
depot). Unreachable entries are ``inf``.

Graphs are undirected, so the whole matrix is read off the tasks' distance
fields alone (dist(start, j) = field_j[start]). Those fields are shared by
every graph of the same shape in the process, and so is the task-to-task block
of one cost round (`Topology.travel_block`): each robot adds only its row 0,
and a new task costs one search, the rest is read from cached fields.

A task of several errands (tsotan_dist/errands.py) is one column too: entry
[j, k] is the travel from j's last errand to k's first plus k's own chain,
read off the same fields (k's first errand's, and one per later errand for
the chain).
"""

from __future__ import annotations

import math
import threading
import weakref
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .coords import Coord, as_coord
from .errands import errand_block, has_chains
from .fields import to_travel_time
from .graphs import RobotGraph
from .shared_block import SharedBlockMatrix


def outside_map_error(graph: RobotGraph, start: Coord) -> ValueError:
    return ValueError(f"route start {list(start)} is outside the {graph.grid.width}x{graph.grid.height} map")


def check_remaining_cost(remaining_cost: float) -> float:
    """A modified matrix's remaining path cost: finite and >= 0."""
    if not (math.isfinite(remaining_cost) and remaining_cost >= 0):
        raise ValueError(f"remaining cost must be finite and >= 0, got {remaining_cost!r}")
    return remaining_cost


def complete_matrix(graph: RobotGraph, start: Coord, tasks: Sequence[Coord],
                    tails: Sequence[tuple[Coord, ...]] = ()) -> np.ndarray:
    """The complete matrix for a robot with no assignment, standing at ``start``.

    ``tasks`` are the tasks' first errands; ``tails[k]``, when given, task k's
    errands after its first (tsotan_dist/errands.py): entry [j, k] is then the
    travel from j's last errand to k's first plus k's own chain. Dense: the
    matrix `complete_costs` shares."""
    return np.asarray(complete_costs(graph, start, tasks, tails))


def complete_costs(graph: RobotGraph, start: Coord, tasks: Sequence[Coord],
                   tails: Sequence[tuple[Coord, ...]] = (), remaining_cost: float = 0.0) -> SharedBlockMatrix:
    """`complete_matrix` as the robot's own row 0 and the task rows its graph shape shares
    (tsotan_dist/shared_block.py): the rows are built once per cost round and graph shape, not per robot.
    ``remaining_cost`` is added to row 0's task entries (a modified matrix)."""
    topology = graph.topology
    tasks = tuple(tasks)
    fields, _ = topology.moves_block(tasks)
    here = topology.flat(as_coord(start))
    if here < 0:
        raise outside_map_error(graph, start)
    row0 = np.zeros(len(tasks) + 1)
    row = np.fromiter((field[here] for field in fields), dtype=topology.dtype, count=len(fields))
    row0[1:] = to_travel_time(row, topology.unreachable, graph.speed)
    if has_chains(tails):
        block, chain = errand_block(topology, graph.speed, fields, tasks, tuple(tails))
        row0[1:] += chain
    else:
        block = topology.travel_block(tasks, graph.speed)
    # A robot standing on a blocked cell (e.g. marked occupied) can still leave it only
    # if it is traversable; otherwise nothing is reachable from it.
    if not graph.is_traversable(start):
        row0[1:] = np.inf
    if remaining_cost:
        row0[1:] += remaining_cost
    return SharedBlockMatrix(row0, _task_rows(block), metric=True)


# The task rows (rows 1..M with column 0 and the diagonal zero) of each live task block, by the block's
# identity: every robot of a graph shape gets the same rows object in one cost round. An entry lives as
# long as its block (the topology's memo holds it for the round's task tuple), not longer.
_ROWS: dict[int, tuple[weakref.ref, np.ndarray]] = {}
_ROWS_LOCK = threading.Lock()


def _task_rows(block: np.ndarray) -> np.ndarray:
    key = id(block)
    with _ROWS_LOCK:
        held = _ROWS.get(key)
        if held is not None and held[0]() is block:
            return held[1]
    rows = np.zeros((block.shape[0], block.shape[0] + 1))
    rows[:, 1:] = block
    rows[:, 1:][np.diag_indices(block.shape[0])] = 0.0
    rows.setflags(write=False)

    def forget(ref: weakref.ref) -> None:
        if _ROWS.get(key, (None,))[0] is ref:   # one dict operation each: safe without the lock
            _ROWS.pop(key, None)

    with _ROWS_LOCK:
        _ROWS[key] = (weakref.ref(block, forget), rows)
    return rows


def modified_matrix(graph: RobotGraph, last_task: Coord, remaining_cost: float,
                    tasks: Sequence[Coord], tails: Sequence[tuple[Coord, ...]] = ()) -> np.ndarray:
    """The modified matrix for a robot that already has an assignment.

    Row 0 starts at the robot's last assigned task and carries the cost of the
    path it still has to travel to get there, so a route's cost is the robot's
    whole finishing time.
    """
    return np.asarray(modified_costs(graph, last_task, remaining_cost, tasks, tails))


def modified_costs(graph: RobotGraph, last_task: Coord, remaining_cost: float,
                   tasks: Sequence[Coord], tails: Sequence[tuple[Coord, ...]] = ()) -> SharedBlockMatrix:
    """`modified_matrix` with its task rows shared (see `complete_costs`)."""
    check_remaining_cost(remaining_cost)
    return complete_costs(graph, last_task, tasks, tails, remaining_cost)


@dataclass(frozen=True)
class UnreachableTask:
    """A task that no robot can reach, with the reason spelled out."""

    task: int
    reason: str


def unreachable_tasks(matrices: Sequence[np.ndarray]) -> list[UnreachableTask]:
    """Tasks (1..M) that no robot can reach from where its route starts."""
    if not matrices:
        return []
    reach = np.vstack([np.asarray(m)[0, 1:] for m in matrices])
    blocked = np.all(~np.isfinite(reach), axis=0)
    return [UnreachableTask(int(j) + 1, f"task {int(j) + 1} cannot be reached by any of the {len(matrices)} robots")
            for j in np.flatnonzero(blocked)]
