"""Incremental cost replies: a robot's matrix sent as the change to one the coordinator holds.

Between two cost rounds most of a robot's matrix stays the same. An entry
between two tasks depends only on their cells, the robot's graph (its occupied
cells) and its speed, never on where the robot stands; what changes is row 0
(where its route starts) and the rows and columns of tasks that are new since
the round the coordinator holds. A `CostDelta` carries exactly those:

* ``source[k - 1]``: for task k (1..M) of this round, its index in the base
  matrix whose task-to-task entries it keeps, or -1 for a *fresh* task;
* ``rows``: row 0 and every fresh task's row, whole;
* ``cols``: the kept tasks' entries in every fresh column.

Every other entry [j, k] is the base's entry [source[j], source[k]] (with
source[0] = 0: a kept task's column 0 is the base's, zero for open routes). A fleet round with
one new task among 300 thus sends about 3 x 301 entries instead of 301 x 301,
and the robot computes only those: row 0 from its cached task fields, one
search for the new task.

Agent side, `AnswerMemory` remembers the round, task cells and occupied cells
of the robot's last answer; a request that names that round as the robot's
base, with the same occupied cells, gets a delta when a delta is the smaller
reply. Task cells are matched to the base's with their multiplicity (two tasks
on one cell keep two distinct base tasks), so no kept entry is read off the
diagonal. Coordinator side, `HeldMatrices` keeps each robot's last matrix,
names it as the base of the next request, and rebuilds the full matrix from a
delta (`CostDelta.apply`; robots on one graph share the work of a round). The rebuilt matrix equals the one the robot would
have sent whole (tests/test_cost_delta.py checks it against `robot_matrix`
and the previous implementation).
"""

from __future__ import annotations

import itertools
from collections import defaultdict, deque
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .coords import Coord
from .cost_source import CostRequest, RouteStart, occupy, robot_matrix
from .costs import check_remaining_cost, outside_map_error
from .fields import to_travel_time
from .graphs import RobotGraph


def _checked_values(value: np.ndarray, name: str, shape: tuple[int, int]) -> np.ndarray:
    values = np.array(value, dtype=np.float64)   # a copy: the delta owns its arrays
    if values.shape != shape:
        raise ValueError(f"{name} has shape {values.shape}, expected {shape}")
    if not (values >= 0).all():   # one pass: NaN fails the comparison too
        raise ValueError(f"{name} must hold travel times >= 0 or inf")
    values.setflags(write=False)
    return values


@dataclass(frozen=True, eq=False)
class CostDelta:
    """A robot's matrix of one round as the change to its matrix of round ``base``."""

    base: int
    source: np.ndarray      # (M,) ints: task k's index in the base matrix, or -1 (fresh)
    rows: np.ndarray        # (F + 1, M + 1): row 0, then the fresh tasks' rows in index order
    cols: np.ndarray        # (M - F, F): the kept tasks' entries in the fresh columns

    def __post_init__(self) -> None:
        source = np.asarray(self.source)
        if source.ndim != 1 or (source.size and source.dtype.kind not in "iu"):
            raise ValueError(f"source must be a vector of task indices, got {source.dtype} of shape {source.shape}")
        source = source.astype(np.int64)   # a copy: the delta owns it
        # Every check on one sorted copy (a few numpy calls: every reply of a fleet is checked here).
        ordered = np.sort(source)
        fresh = int(np.searchsorted(ordered, 0))   # the entries below 0
        if source.size and (ordered[0] < -1 or (fresh < source.size and ordered[fresh] == 0)):
            raise ValueError("source entries must be base task indices >= 1, or -1 for a fresh task")
        kept = ordered[fresh:]
        if (kept[1:] == kept[:-1]).any():
            raise ValueError("two tasks keep the same base task")
        source.setflags(write=False)
        object.__setattr__(self, "source", source)
        side = source.size + 1
        object.__setattr__(self, "rows", _checked_values(self.rows, "rows", (fresh + 1, side)))
        object.__setattr__(self, "cols", _checked_values(self.cols, "cols", (source.size - fresh, fresh)))

    @property
    def side(self) -> int:
        return self.source.size + 1

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, CostDelta) and self.base == other.base
                and all(np.array_equal(a, b) for a, b in zip((self.source, self.rows, self.cols),
                                                              (other.source, other.rows, other.cols))))

    def base_index(self, base_side: int) -> np.ndarray:
        """Where each entry of the matrix sits in a flat base of side ``base_side`` (row 0 and fresh
        tasks point at a dummy entry): the same for every robot of a round, so `HeldMatrices` keeps it."""
        if self.source.size and self.source.max() >= base_side:
            raise ValueError(f"keeps base task {int(self.source.max())}, the base has {base_side - 1} tasks")
        ext = np.concatenate(([0], np.maximum(self.source, 0)))
        return (ext[:, None] * base_side + ext[None, :]).ravel()

    def apply(self, base: np.ndarray, index: np.ndarray | None = None) -> np.ndarray:
        """The full (M+1)x(M+1) matrix: the delta's rows and columns, every other entry through ``base``
        (``index``: this delta's `base_index` for it, if known)."""
        side = self.side
        if index is None:
            index = self.base_index(base.shape[0])
        # One gather of the whole matrix through the base, then the delta's rows and columns over
        # it: cheaper than two-sided fancy indexing.
        matrix = np.ascontiguousarray(base).ravel().take(index).reshape(side, side)
        fresh = np.flatnonzero(self.source < 0) + 1
        kept = np.flatnonzero(self.source >= 0) + 1
        matrix[np.concatenate(([0], fresh)), :] = self.rows
        matrix[np.ix_(kept, fresh)] = self.cols
        matrix.setflags(write=False)
        return matrix


def kept_sources(base_tasks: Sequence[Coord], tasks: Sequence[Coord]) -> np.ndarray:
    """For each task, a distinct base task on the same cell (its 1-based index), or -1 (fresh).

    The k-th task on a cell keeps the k-th base task on that cell, so two tasks
    sharing a cell keep two distinct base tasks (their entry is off the
    diagonal in both matrices)."""
    at = {cell: index for index, cell in enumerate(base_tasks, start=1)}
    if len(at) == len(base_tasks) and len(set(tasks)) == len(tasks):   # no cell twice: one match each
        return np.array([at.get(cell, -1) for cell in tasks], dtype=np.int64)
    free: defaultdict[Coord, deque[int]] = defaultdict(deque)
    for index, cell in enumerate(base_tasks, start=1):
        free[cell].append(index)
    return np.array([free[cell].popleft() if free.get(cell) else -1 for cell in tasks], dtype=np.int64)


# Fresh tasks whose fields a delta does without (`_owed_distances`: each costs a read of every
# landmark and at most one stopping search, and its field later); more than this and the whole fields
# are searched at once, as before (a burst of new tasks is mostly a whole matrix anyway).
MAX_OWED = 8


def landmark_distance(a: np.ndarray, b: np.ndarray, unreachable: int) -> int | None:
    """The move count between two cells read off landmark fields, or None when they do not settle it.

    ``a[t]`` and ``b[t]`` are landmark t's field at either cell. On an
    undirected graph distances are a metric, so for every landmark that
    reaches both, ``|a - b| <= d <= a + b``; when the largest lower bound
    meets the smallest upper bound, that is ``d``. A landmark that reaches one
    cell and not the other puts them in two components: unreachable (a
    blocked cell is reached by nothing)."""
    reach_a, reach_b = a != unreachable, b != unreachable
    if (reach_a != reach_b).any():
        return unreachable
    if not reach_a.any():
        return None
    a, b = a[reach_a].astype(np.int64), b[reach_a].astype(np.int64)
    upper = int((a + b).min())
    return upper if upper == int(np.abs(a - b).max()) else None


def _owed_distances(topology, here: int, owed: list[int], at_here: np.ndarray,
                    at_owed: list[np.ndarray]) -> np.ndarray:
    """``pair[i, 0]``: moves from owed cell i to the route start ``here``; ``pair[i, 1 + j]``: to owed
    cell j. From the cached task fields read at ``here`` and at each owed cell (the landmarks) where
    they settle it (`landmark_distance`: with a few hundred of them most pairs are), else from
    searches that stop at the cells left."""
    unreachable = topology.unreachable
    at, ends = [at_here, *at_owed], [here, *owed]          # at[0]: the route start; at[1 + i]: owed i
    pair = np.full((len(owed), len(owed) + 1), unreachable, dtype=topology.dtype)
    for i, cell in enumerate(owed):
        pair[i, 1 + i] = 0 if topology.traversable(cell) else unreachable   # as the cell's own field says
        left = []   # ends the landmarks do not settle: the route start, and the owed cells after i
        for end in [0, *range(2 + i, len(owed) + 1)]:
            settled = landmark_distance(at[1 + i], at[end], unreachable)
            if settled is None:
                left.append(end)
            else:
                pair[i, end] = settled
        if left:
            pair[i, left] = topology.distances(cell, [ends[end] for end in left])
        pair[i + 1:, 1 + i] = pair[i, 2 + i:]   # the owed cells before i have their entry to i from there
    return pair


def delta_for(graph: RobotGraph, start: RouteStart, tasks: Sequence[Coord], source: np.ndarray,
              base: int, defer_fields: bool = False) -> tuple[CostDelta, list[Coord]]:
    """The entries of ``robot_matrix`` that a delta against a matrix with task indices ``source``
    carries, computed on ``graph`` (occupied cells already applied) without the rest; and the fresh
    task cells whose fields it did not compute (only with ``defer_fields``).

    Row 0 reads every task's field at the route start, as `complete_matrix` does;
    a fresh task's row and column are its own field read at the task cells (the
    graph is undirected, so that is the entry either way). A fresh task whose
    field is not cached does not need it: its entries to every task with a
    field are those fields read at its cell, and the few left (to the route
    start, between such tasks) mostly follow from those same fields as
    landmarks (`landmark_distance`), the rest from searches that stop once
    they reach them (`Topology.distances`). With ``defer_fields`` it is
    answered so and its field is owed: the robot's next answer reads it at its
    new start, so the caller computes it while idle (an agent queues it first
    in its `FieldPrefetch`); without, whole fields are searched now, as a
    caller that is never idle wants (the owed search would come on top).
    """
    topology = graph.topology
    here = topology.flat(start.cell)
    if here < 0:
        raise outside_map_error(graph, start.cell)
    index = topology.flat_cells(tasks)
    cells = index.tolist()
    fresh = np.flatnonzero(source < 0)
    kept = np.flatnonzero(source >= 0)
    owed = topology.uncached(index[fresh].tolist()) if defer_fields else []
    if len(owed) > MAX_OWED:
        owed = []
    owed_at = {cell: i for i, cell in enumerate(owed)}
    # The tasks whose fields are read (all but the owed ones), and those fields at the route start:
    # row 0's entries, and for owed tasks also landmark distances.
    known = [k for k, c in enumerate(cells) if c not in owed_at] if owed else list(range(len(cells)))
    fields = topology.fields([cells[k] for k in known] if owed else cells)
    dtype, unreachable = topology.dtype, topology.unreachable

    def read_all(cell: int) -> np.ndarray:
        return np.fromiter((f[cell] for f in fields), dtype=dtype, count=len(fields))

    first = read_all(here)
    if owed:
        at_owed = [read_all(cell) for cell in owed]
        pair = _owed_distances(topology, here, owed, first, at_owed)
        owed_tasks = np.array([k for k, c in enumerate(cells) if c in owed_at], dtype=np.int64)
        owed_index = np.array([owed_at[cells[k]] for k in owed_tasks], dtype=np.int64)

        def spread(known_values: np.ndarray, owed_values: np.ndarray) -> np.ndarray:
            values = np.empty(len(cells), dtype=dtype)
            values[known], values[owed_tasks] = known_values, owed_values[owed_index]
            return values

        first = spread(first, pair[:, 0])
    slot = {k: p for p, k in enumerate(known)} if owed else None   # task -> its field in `fields`
    side = len(tasks) + 1
    rows = np.zeros((fresh.size + 1, side))
    rows[0, 1:] = to_travel_time(first, unreachable, graph.speed)
    if not graph.is_traversable(start.cell):
        rows[0, 1:] = np.inf
    if start.modified:
        rows[0, 1:] += check_remaining_cost(start.remaining_cost)
    inside = index >= 0
    at = np.where(inside, index, 0)
    cols = np.empty((kept.size, fresh.size))
    for r, k in enumerate(fresh, start=1):
        if cells[k] in owed_at:
            i = owed_at[cells[k]]
            moves = spread(at_owed[i], pair[i, 1:])
        else:
            moves = fields[slot[int(k)] if owed else k][at]
        read = to_travel_time(np.where(inside, moves, unreachable), unreachable, graph.speed)
        read[k] = 0.0   # the diagonal
        rows[r, 1:] = read
        cols[:, r - 1] = read[kept]
    return CostDelta(base, source, rows, cols), [(cell % topology.width, cell // topology.width) for cell in owed]


class AnswerMemory:
    """A robot's last cost answer (round, task cells, occupied cells): the base of its next delta.

    ``defer_fields``: answer new tasks without their whole fields and leave them
    in `owed` for the caller to compute while idle (`delta_for`)."""

    def __init__(self, defer_fields: bool = False) -> None:
        self.last: tuple[int, tuple[Coord, ...], frozenset[Coord]] | None = None
        self.defer_fields = defer_fields
        self.owed: list[Coord] = []   # task cells whose fields the last answer did without

    def answer(self, graph: RobotGraph, request: CostRequest, robot_id: str,
               base: int | None = None) -> np.ndarray | CostDelta:
        """The robot's matrix for ``request``, as a delta against round ``base`` when the robot's
        last answer was that round, on the same occupied cells, and the delta is the smaller reply
        (fewer than half of the tasks fresh); otherwise whole."""
        start = occupy(graph, request, robot_id)
        occupied = graph.topology.occupied
        # Errand tasks are answered whole and are never a base: a delta keys kept entries on task cells alone.
        last, self.last = self.last, (None if request.tails else (request.round, request.tasks, occupied))
        self.owed = []
        if base is not None and last is not None and last[0] == base and last[2] == occupied and not request.tails:
            source = kept_sources(last[1], request.tasks)
            if 2 * (int((source < 0).sum()) + 1) <= len(request.tasks):
                delta, self.owed = delta_for(graph, start, request.tasks, source, base, self.defer_fields)
                return delta
        return robot_matrix(graph, request, robot_id)


# Families one matrix is compared with, at most, among those whose row 1 is its row 1: a round of N
# whole matrices costs at most N times this many comparisons, however many graphs share a row 1
# (a matrix found in none starts a family of its own, which is always exact).
COMPARED_FAMILIES = 4


@dataclass(frozen=True)
class _Held:
    round: int
    matrix: np.ndarray
    family: int     # held matrices of one family have byte-identical rows 1..M


class HeldMatrices:
    """The coordinator's side: every robot's last matrix and its round, the bases of the next deltas.

    Rebuilding a delta through its base is a permuted gather over the whole
    matrix; for a fleet that costs that pass once per robot. But robots on
    one graph (map, terrain, connectivity, speed, occupied cells) have the
    same task-to-task entries, and their matrices differ in row 0 only (a
    modified start too only changes row 0: `modified_matrix`, `delta_for`).
    So held matrices are grouped in *families* whose members have
    byte-identical rows 1..M, and a delta's rows 1..M are rebuilt once per
    family and round:

    Rows 1..M of `CostDelta.apply`'s matrix depend on nothing but the base's
    rows 1..M and the delta's ``source``, fresh rows (``rows[1:]``) and
    ``cols``: row 0 is ``rows[0]``; a kept task j reads base row
    ``source[j] >= 1`` (its column 0 too), a fresh task's row is the delta's,
    the kept tasks' fresh columns are ``cols``. Two deltas against bases of
    one family with byte-identical ``source``, ``rows[1:]`` and ``cols``
    thus rebuild to the same rows 1..M: the second copies them from the
    first and writes its own row 0, the matrix ``apply`` would have built,
    bit for bit. Families are found from the entries only, never from what
    a robot says of its graph: robots with another speed, terrain or
    occupied cells are in one family only if their rows 1..M are the same
    bytes, so exactness does not rest on telling graphs apart. A whole
    matrix (or a delta rebuilt the long way) joins the family of a matrix of
    the round with the same rows 1..M, or starts one.

    Held matrices must not change once kept (deltas of later rounds, also
    other robots', are rebuilt from them); those of a gather are read-only.
    """

    def __init__(self) -> None:
        self._held: dict[str, _Held] = {}
        self._index: tuple[tuple[bytes, int], np.ndarray] | None = None   # the last delta's base_index
        self._new_family = itertools.count().__next__
        # This round's (since `bases`): rows 1..M rebuilt, by what decides them, with their family ...
        self._rebuilt: dict[tuple[int, bytes, bytes, bytes], tuple[int, np.ndarray]] = {}
        # ... one matrix of each family, by shape and row 1, for whole matrices to be compared with ...
        self._members: dict[tuple[tuple[int, ...], bytes], list[tuple[int, np.ndarray]]] = {}
        # ... and what `resolve` returned to each robot, with its family, for `keep`.
        self._resolved: dict[str, tuple[np.ndarray, int]] = {}

    def bases(self, request: CostRequest) -> dict[str, int]:
        """The round each asked robot may answer ``request`` against; robots not asked are forgotten
        (a robot asked again later answers whole once). Called once per round: it begins one."""
        for robot_id in [r for r in self._held if r not in request.starts]:
            del self._held[robot_id]
        self._rebuilt.clear()
        self._members.clear()
        self._resolved.clear()
        return {robot_id: held.round for robot_id, held in self._held.items()}

    def resolve(self, robot_id: str, delta: CostDelta) -> np.ndarray:
        """The full matrix a delta from ``robot_id`` stands for; ValueError if it does not fit what is held."""
        held = self._held.get(robot_id)
        if held is None or held.round != delta.base:
            raise ValueError(f"robot {robot_id} sent a delta against round {delta.base}, "
                             f"held is {'none' if held is None else held.round}")
        # All that decides the rebuilt rows 1..M (the class docstring says why). The source's bytes
        # fix the side, and so the shapes of rows[1:] and cols.
        decided_by = (held.family, delta.source.tobytes(), delta.rows[1:].tobytes(), delta.cols.tobytes())
        known = self._rebuilt.get(decided_by)
        if known is not None:
            # The base's side was checked against the source when `known` was rebuilt: a family's
            # members have one shape.
            family, like = known
            matrix = np.empty_like(like)
            matrix[1:] = like[1:]
            matrix[0] = delta.rows[0]
            matrix.setflags(write=False)
        else:
            key = (decided_by[1], held.matrix.shape[0])
            if self._index is None or self._index[0] != key:
                self._index = (key, delta.base_index(key[1]))
            matrix = delta.apply(held.matrix, self._index[1])
            family = self._family_of(matrix)
            self._rebuilt[decided_by] = (family, matrix)
        self._resolved[robot_id] = (matrix, family)
        return matrix

    def keep(self, robot_id: str, round_: int, matrix: np.ndarray) -> None:
        """Hold ``matrix`` (which must not change any more) as ``robot_id``'s answer of ``round_``."""
        resolved = self._resolved.pop(robot_id, None)
        family = resolved[1] if resolved is not None and resolved[0] is matrix else self._family_of(matrix)
        self._held[robot_id] = _Held(round_, matrix, family)

    def _family_of(self, matrix: np.ndarray) -> int:
        """The family of a matrix of this round whose rows 1..M are ``matrix``'s, byte for byte, or a new one."""
        if matrix.dtype != np.float64 or matrix.ndim != 2 or not matrix.flags.c_contiguous:
            return self._new_family()   # not compared: only float64 bytes are copied as they are
        # As integers: equal bytes, not equal values (0.0 and -0.0 are two families).
        tail = matrix[1:].view(np.uint64)
        members = self._members.setdefault((matrix.shape, tail[:1].tobytes()), [])
        for family, member in members:
            if np.array_equal(member[1:].view(np.uint64), tail):
                return family
        family = self._new_family()
        if len(members) < COMPARED_FAMILIES:
            members.append((family, matrix))
        return family
