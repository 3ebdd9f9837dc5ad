"""Distance fields shared by every graph of one shape in a process, stored compactly.

A robot's move counts depend on the map, its terrain, its connectivity and the
cells marked occupied, never on its speed or radius. Every `RobotGraph` with
the same four shares one `Topology` (looked up in a process-wide registry that
holds topologies only while some graph uses them), so a breadth-first search
from a task cell runs once per process however many robots ask for it: in the
simulator, the policy's planning graphs and the cost source's graphs all share.

A field is a flat array over the map's cells (``y * width + x``) in the
smallest unsigned integer dtype that holds the topology's longest possible
distance; the dtype's largest value marks an unreachable cell. Fields are
kept in one least-recently-used cache with a byte budget for the whole
process (`set_budget`, from ``tsotan.field_cache_mib``): fields of finished
tasks are no longer asked for, so they are the first to go.

Occupied cells changing makes a new topology. When cells are only added to
the occupied set, the old topology's fields that no blocked cell lies on a
needed shortest path of are carried over (`Topology.adopt`), so a robot failing
costs a search only for the fields it really changes.
"""

from __future__ import annotations

import threading
import weakref
from collections import OrderedDict
from typing import Sequence

import numpy as np

from .coords import Coord
from .maps import GridMap, shifted

STRAIGHT = ((1, 0), (-1, 0), (0, 1), (0, -1))
DIAGONAL = ((1, 1), (1, -1), (-1, 1), (-1, -1))
DEFAULT_BUDGET_MIB = 512.0
# Fields computed per breadth-first batch: bounds the transient (sources x cells) array, and
# amortises numpy's per-call cost over many sources (about 160 fields of a 200x120 map).
BATCH_CELLS = 4_000_000
# Compact dtypes up to uint16 turn into floats through a lookup table (512 KiB at most).
LUT_LIMIT = 2**16 - 1

# One lock for the registry, the cache and every topology's fields: submissions are
# checked on Zenoh's threads while the mission loop computes costs.
_LOCK = threading.RLock()


def compact_dtype(cells: int) -> np.dtype:
    """The smallest unsigned dtype whose largest value (the unreachable mark) exceeds any
    distance on a graph of ``cells`` traversable cells (distances are at most cells - 1)."""
    for dtype in (np.uint8, np.uint16, np.uint32):
        if cells <= np.iinfo(dtype).max:
            return np.dtype(dtype)
    return np.dtype(np.uint64)


def moves_for(connectivity: int) -> tuple[tuple[int, int], ...]:
    return STRAIGHT + DIAGONAL if connectivity == 8 else STRAIGHT


class FieldCache:
    """The process's fields in least-recently-used order, evicted beyond a byte budget."""

    def __init__(self, budget_bytes: int) -> None:
        self.budget_bytes = int(budget_bytes)
        self.bytes = 0
        self.evicted = 0
        self._order: OrderedDict[tuple[int, int], int] = OrderedDict()
        self._owners: weakref.WeakValueDictionary[int, Topology] = weakref.WeakValueDictionary()

    def touch(self, topology: Topology, source: int) -> None:
        self._order.move_to_end((id(topology), source))

    def touch_all(self, topology: Topology, sources: Sequence[int]) -> None:
        owner, move = id(topology), self._order.move_to_end
        for source in sources:
            move((owner, source))

    def added(self, topology: Topology, source: int, nbytes: int) -> None:
        self._owners[id(topology)] = topology
        self._order[(id(topology), source)] = nbytes
        self.bytes += nbytes
        self._evict(keep=(id(topology), source))

    def forget(self, owner: int, sources: Sequence[int]) -> None:
        """A topology went away: its fields no longer count."""
        for source in sources:
            self.bytes -= self._order.pop((owner, source), 0)

    def set_budget(self, budget_bytes: int) -> None:
        self.budget_bytes = int(budget_bytes)
        self._evict(keep=None)

    def _evict(self, keep: tuple[int, int] | None) -> None:
        while self.bytes > self.budget_bytes and self._order:
            key, nbytes = next(iter(self._order.items()))
            if key == keep:
                break   # the field just computed stays: its caller is about to read it
            self._order.popitem(last=False)
            self.bytes -= nbytes
            self.evicted += 1
            owner = self._owners.get(key[0])
            if owner is not None:
                owner._fields.pop(key[1], None)


CACHE = FieldCache(int(DEFAULT_BUDGET_MIB * 2**20))


def set_budget(mib: float) -> None:
    """Bound the memory of this process's cached distance fields to ``mib`` MiB."""
    if not (isinstance(mib, (int, float)) and mib > 0):
        raise ValueError(f"the field cache budget must be > 0 MiB, got {mib!r}")
    with _LOCK:
        CACHE.set_budget(int(mib * 2**20))


def _discard(owner: int, sources: list[int]) -> None:
    with _LOCK:
        CACHE.forget(owner, sources)


class Topology:
    """One graph shape: the traversable cells, the moves between them and their cached fields."""

    def __init__(self, grid: GridMap, connectivity: int, terrain: frozenset[str], occupied: frozenset[Coord]) -> None:
        self.width, self.height = grid.width, grid.height
        self.connectivity = connectivity
        self.occupied = occupied
        mask = grid.passable(terrain)
        for x, y in occupied:
            mask[y, x] = False
        mask.setflags(write=False)
        self.mask = mask
        self.cells = int(mask.sum())
        self.dtype = compact_dtype(max(self.cells, 1))
        self.unreachable = int(np.iinfo(self.dtype).max)
        # Cells are numbered y * width + x over the whole map (blocked ones have no moves), so
        # every topology of one map numbers cells alike and fields carry over between them.
        # A move is a flat offset and the mask of cells it may leave from.
        self.steps: list[tuple[int, np.ndarray]] = []
        for dx, dy in moves_for(connectivity):
            # Cells whose neighbour (x+dx, y+dy) is inside the grid and traversable.
            src = mask & shifted(mask, dx, dy)
            if dx and dy:
                # No corner cutting: both orthogonal neighbours must be free too.
                src &= shifted(mask, dx, 0) & shifted(mask, 0, dy)
            self.steps.append((dy * self.width + dx, src.ravel()))
        self._fields: dict[int, np.ndarray] = {}
        self._views: weakref.WeakValueDictionary[int, np.ndarray] = weakref.WeakValueDictionary()
        self._memo: tuple[tuple[Coord, ...], list[np.ndarray], np.ndarray, dict[int, np.ndarray]] | None = None
        self._nx = None
        self._lut: np.ndarray | None = None
        self._table: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        weakref.finalize(self, _discard, id(self), self._fields)

    # -- cells ------------------------------------------------------------------------
    def flat(self, cell: Coord) -> int:
        """The cell's index ``y * width + x``, or -1 off the map."""
        x, y = cell
        if 0 <= x < self.width and 0 <= y < self.height:
            return y * self.width + x
        return -1

    def flat_cells(self, cells: Sequence[Coord]) -> np.ndarray:
        """`flat` of every cell (int64, -1 off the map)."""
        width, height = self.width, self.height
        return np.array([y * width + x if 0 <= x < width and 0 <= y < height else -1 for x, y in cells],
                        dtype=np.int64)

    def traversable(self, index: int) -> bool:
        return index >= 0 and bool(self.mask.flat[index])

    # -- fields -----------------------------------------------------------------------
    def fields(self, sources: Sequence[int]) -> list[np.ndarray]:
        """Compact read-only fields (flat, ``unreachable`` where nothing leads) from each source index."""
        with _LOCK:
            cached = self._fields
            found = [cached.get(s) for s in sources]
            if all(field is not None for field in found):   # an agent's usual round: nothing to search
                CACHE.touch_all(self, sources)
                return found
            missing = list(dict.fromkeys(s for s, field in zip(sources, found) if field is None))
            step = max(1, BATCH_CELLS // max(1, self.width * self.height))
            # This call's fields are kept for its answer even when the budget evicts them from the cache
            # (more tasks than the budget holds: at 1,000 robots × 2,000 tasks three in four were searched
            # twice); the cache still keeps only what its budget allows.
            searched = {}
            for begin in range(0, len(missing), step):
                for source, field in zip(missing[begin:begin + step], self._search(missing[begin:begin + step])):
                    field.setflags(write=False)
                    self._fields[source] = field
                    searched[source] = field
                    CACHE.added(self, source, field.nbytes)
            found = []
            for source in sources:
                field = self._fields.get(source)
                if field is None:   # evicted by a later field of this same call (a small budget)
                    field = searched.get(source)
                    if field is None:
                        field = self._search([source])[0]
                        field.setflags(write=False)
                else:
                    CACHE.touch(self, source)
                found.append(field)
            return found

    def uncached(self, sources: Sequence[int]) -> list[int]:
        """The distinct map cells among ``sources`` whose fields are not cached (off-map ones never are
        searched for real: their field is all unreachable)."""
        with _LOCK:
            return [s for s in dict.fromkeys(sources) if s >= 0 and s not in self._fields]

    def distances(self, source: int, targets: Sequence[int]) -> np.ndarray:
        """Move counts from ``source`` to each cell of ``targets`` (flat indices, -1 off the map): the
        entries ``fields([source])[0]`` holds there, from a search that stops once every target is
        reached and keeps no field (a cached field is read instead)."""
        targets = np.asarray(targets, dtype=np.int64)
        inside = targets >= 0
        at = np.where(inside, targets, 0)
        with _LOCK:
            field = self._fields.get(source)
            if field is None:
                field = self._search_one(source, stop_at=at[inside])
        return np.where(inside, field[at], self.unreachable).astype(self.dtype)

    def prefetch(self, source: int) -> bool:
        """Compute ``source``'s field ahead of need if it is not cached and fits the cache budget
        without evicting anything (a guess must not push out a field in use); returns whether it
        searched. The field is the one `fields` would compute: fields do not depend on timing."""
        with _LOCK:
            nbytes = self.width * self.height * self.dtype.itemsize
            if source < 0 or source in self._fields or CACHE.bytes + nbytes > CACHE.budget_bytes:
                return False
            self.fields([source])
            return True

    def neighbours(self, index: int) -> list[int]:
        """Cell indices one move from ``index``, ascending (row-major order)."""
        return sorted(index + offset for offset, allowed in self.steps if allowed[index])

    def _search(self, sources: list[int]) -> list[np.ndarray]:
        """Breadth-first move counts from each source (`_search_one` for a single one)."""
        if len(sources) == 1:
            return [self._search_one(sources[0])]
        return self._search_batch(sources)

    def _search_one(self, source: int, stop_at: np.ndarray | None = None) -> np.ndarray:
        """Breadth-first move counts from one source, through a table of every cell's neighbours.

        A single source is what a new task costs (an agent's every round): with
        a neighbour table a level is a handful of numpy calls whatever the
        number of moves, faster than `_search_batch` for one source and slower
        for batches (docs/fleet.md). A cell reached from two frontier cells is
        kept once: each candidate stamps its position and only the last
        stamp's owner stays. With ``stop_at`` (cell indices) the search ends
        once all of them are reached: their entries are final, the others not.
        """
        size = self.width * self.height
        table, stamp, positions = self._neighbour_table()
        dist = np.full(size + 1, self.unreachable, dtype=self.dtype)
        dist[size] = 0   # the table's "no move" entry: never taken as unreached
        frontier = np.array([source] if self.traversable(source) else [], dtype=np.intp)
        dist[frontier] = 0
        pending = None if stop_at is None else [int(t) for t in stop_at]
        level = 0
        while frontier.size:
            if pending is not None:
                while pending and dist[pending[-1]] != self.unreachable:
                    pending.pop()
                if not pending:
                    break
            level += 1
            reached = table[frontier].ravel()
            reached = reached[dist[reached] == self.unreachable]
            mine = positions[:reached.size]
            stamp[reached] = mine
            frontier = reached[stamp[reached] == mine]
            dist[frontier] = level
        return dist[:size].copy()

    def _neighbour_table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(table, stamp, positions)``: ``table[cell, m]`` the cell one move ``m`` away, or the
        extra index ``width * height`` where the move is not allowed; scratch arrays for `_search_one`."""
        if self._table is None:
            size = self.width * self.height
            table = np.full((size, len(self.steps)), size, dtype=np.intp)
            for m, (offset, allowed) in enumerate(self.steps):
                cells = np.flatnonzero(allowed)
                table[cells, m] = cells + offset
            self._table = (table, np.zeros(size + 1, dtype=np.intp), np.arange(table.size, dtype=np.intp))
        return self._table

    def _search_batch(self, sources: list[int]) -> list[np.ndarray]:
        """Breadth-first move counts from each source, all sources expanded together.

        One flat array holds every source's distances side by side; each level
        moves the whole frontier by each step's offset where that step is
        allowed, and keeps the cells not reached yet. A cell reached by two
        steps in one level is kept once: the first step marks it reached.
        """
        size = self.width * self.height
        dist = np.full(len(sources) * size, self.unreachable, dtype=self.dtype)
        # From a blocked cell nothing is reachable, not even itself.
        frontier = np.array([row * size + source for row, source in enumerate(sources) if self.traversable(source)],
                            dtype=np.int64)
        dist[frontier] = 0
        level = 0
        while frontier.size:
            level += 1
            cells = frontier % size
            reached = []
            for offset, allowed in self.steps:
                step = frontier[allowed[cells]] + offset
                step = step[dist[step] == self.unreachable]
                dist[step] = level
                reached.append(step)
            frontier = np.concatenate(reached)
        # Copies, so that evicting one field frees its memory whatever happens to the others.
        return [row.copy() for row in dist.reshape(len(sources), size)]

    def _floats(self) -> np.ndarray:
        """Compact value -> float move count (``inf`` for the unreachable mark): one gather per view."""
        if self._lut is None:
            self._lut = np.arange(self.unreachable + 1, dtype=float)
            self._lut[self.unreachable] = np.inf
        return self._lut

    def view(self, source: int) -> np.ndarray:
        """The float ``[y, x]`` field of ``source`` (``inf`` unreachable), shared while someone holds it."""
        with _LOCK:
            found = self._views.get(source)
            if found is None:
                field = self.fields([source])[0]
                if self.unreachable <= LUT_LIMIT:
                    found = self._floats()[field]
                else:
                    found = np.where(field == self.unreachable, np.inf, field.astype(float))
                found = found.reshape(self.height, self.width)
                found.setflags(write=False)
                self._views[source] = found
            return found

    def moves_block(self, tasks: tuple[Coord, ...]) -> tuple[list[np.ndarray], np.ndarray]:
        """``(fields, block)`` for task cells: ``fields[k]`` is task k's field, ``block[j, k]`` the moves
        from task j to task k read from k's field.

        Kept for the last task tuple, so every robot of this shape asked in one
        cost round reads the same one; a new tuple keeps the entries between
        tasks it shares with the last one and reads only the new tasks' rows and
        columns from their fields (the graph is undirected: row j is task j's
        own field read at the task cells).
        """
        with _LOCK:
            memo = self._memo
            if memo is not None and memo[0] == tasks:
                return memo[1], memo[2]
            index = np.array([self.flat(c) for c in tasks], dtype=np.int64)
            before = {cell: k for k, cell in enumerate(memo[0])} if memo is not None else {}
            old = np.array([before.get(cell, -1) for cell in tasks], dtype=np.int64)
            # The last tuple's fields are held by its memo: only the new cells' fields are asked for
            # (the cache may have evicted the others when the tasks outgrow its budget).
            asked = [int(index[k]) for k in np.flatnonzero(old < 0)]
            new_fields = iter(self.fields(asked))
            fields = [memo[1][o] if o >= 0 else next(new_fields) for o in old.tolist()]
            inside = index >= 0
            at = np.where(inside, index, 0)
            block = np.empty((len(tasks), len(tasks)), dtype=self.dtype)
            kept = np.flatnonzero(old >= 0)
            block[np.ix_(kept, kept)] = memo[2][np.ix_(old[kept], old[kept])] if len(kept) else 0
            for k in np.flatnonzero(old < 0):
                read = np.where(inside, fields[k][at], self.unreachable)
                block[:, k] = read
                block[k, :] = read
            self._memo = (tasks, fields, block, {})
            return fields, block

    def travel_block(self, tasks: tuple[Coord, ...], speed: int) -> np.ndarray:
        """`moves_block` in timesteps at ``speed`` (float, ``inf`` unreachable), kept with it."""
        with _LOCK:
            _, block = self.moves_block(tasks)
            times = self._memo[3]
            if speed not in times:
                times[speed] = to_travel_time(block, self.unreachable, speed)
            return times[speed]

    # -- occupied cells changing ----------------------------------------------------------
    def adopt(self, older: Topology) -> int:
        """Take over ``older``'s fields that blocking this topology's extra occupied cells leaves
        unchanged; returns how many. Only for ``older.occupied`` a subset of ``self.occupied``.

        Distances only grow when cells are blocked. A cell keeps its distance exactly when it
        still has a neighbour one move closer that kept its own; only cells that lost a
        neighbour (next to a newly blocked cell) can fail that, so checking them suffices.
        """
        blocked = self.occupied - older.occupied
        if not older.occupied <= self.occupied or older.connectivity != self.connectivity:
            return 0
        with _LOCK:
            if not older._fields:
                return 0
            gone = np.array([self.flat(c) for c in blocked if self.flat(c) >= 0], dtype=np.int64)
            touched = sorted({self.flat((x + dx, y + dy)) for x, y in blocked
                              for dx in (-1, 0, 1) for dy in (-1, 0, 1)
                              if self.flat((x + dx, y + dy)) >= 0 and self.traversable(self.flat((x + dx, y + dy)))})
            sources = list(older._fields)
            neighbours = {cell: self.neighbours(cell) for cell in touched}
            columns = np.array(sorted(set(touched).union(*map(set, neighbours.values()))), dtype=np.int64)
            column = {int(c): i for i, c in enumerate(columns)}
            near = np.stack([older._fields[s][columns] for s in sources]).astype(np.int64)
            keep = ~np.isin(np.array(sources), gone)
            for cell in touched:
                here = near[:, column[cell]]
                around = [column[int(c)] for c in neighbours[cell]]
                closer = (near[:, around] == (here - 1)[:, None]).any(axis=1)
                needs_parent = (here > 0) & (here != older.unreachable)
                keep &= ~needs_parent | closer
            adopted = 0
            for source, kept in zip(sources, keep):
                if not kept or source in self._fields:
                    continue
                old = older._fields[source]
                field = old.astype(self.dtype)
                field[old == older.unreachable] = self.unreachable
                field[gone] = self.unreachable
                field.setflags(write=False)
                self._fields[source] = field
                CACHE.added(self, source, field.nbytes)
                adopted += 1
            return adopted


def to_travel_time(moves: np.ndarray, unreachable: int, speed: int) -> np.ndarray:
    """Timesteps for compact move counts at ``speed``: ceil(moves / speed), ``inf`` where unreachable."""
    times = np.ceil(moves.astype(float) / speed)
    times[moves == unreachable] = np.inf
    return times


_REGISTRY: weakref.WeakValueDictionary[tuple, Topology] = weakref.WeakValueDictionary()


def topology(grid: GridMap, connectivity: int, terrain: frozenset[str], occupied: frozenset[Coord],
             previous: Topology | None = None) -> Topology:
    """The process's shared topology for this shape, built on first use (adopting ``previous``'s
    still-valid fields when only occupied cells were added to it)."""
    key = (grid, connectivity, terrain, occupied)
    with _LOCK:
        found = _REGISTRY.get(key)
        if found is None:
            found = Topology(grid, connectivity, terrain, occupied)
            _REGISTRY[key] = found
            if previous is not None and previous.occupied <= occupied:
                found.adopt(previous)
        return found
