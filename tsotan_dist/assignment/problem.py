"""The task-assignment problem (the paper's section V-B) and its answer.

Each robot i has its own (M+1)x(M+1) cost matrix: row/column 0 is where its
route starts, 1..M are the tasks. Routes are open, so column 0 is ignored.
A robot's finishing time is the cost of its route, or ``idle_cost[i]`` if it
gets no task (used for *modified* matrices, whose row 0 already carries the
cost of the path the robot still has to travel). The makespan is the largest
finishing time; the paper breaks ties by the sum of costs.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ..shared_block import SharedBlockMatrix, distinct_parts, same_block

Routes = tuple[tuple[int, ...], ...]

# Relative slack when comparing float makespans with float bounds.
_EPS = 1e-9


@dataclass(frozen=True)
class AssignmentProblem:
    """N robots' cost matrices over the same M tasks; validates itself.

    Each matrix is copied, except a read-only float64 array, which is kept as it is: whoever made it
    read-only promises not to change it (``read_only`` makes such a view; at 50 robots × 300 tasks a copy
    of every matrix costs about 5 ms a round).
    """

    costs: tuple[np.ndarray, ...]
    idle_cost: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        matrices = []
        checked: set[int] = set()     # shared task rows already checked (one check per graph shape)
        for i, raw in enumerate(self.costs):
            if isinstance(raw, SharedBlockMatrix):
                parts = [raw.row0] if id(raw.rows) in checked else [raw.row0, raw.rows]
                checked.add(id(raw.rows))
                for part in parts:
                    _check_signs(i, part)
                matrices.append(raw)
                continue
            kept = isinstance(raw, np.ndarray) and raw.dtype == np.float64 and not raw.flags.writeable
            try:
                matrix = raw if kept else np.array(raw, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"robot {i}: costs must be a numeric matrix") from None
            if matrix.ndim != 2 or matrix.shape[0] != matrix.shape[1] or matrix.shape[0] < 1:
                raise ValueError(f"robot {i}: costs must be a square (M+1)x(M+1) matrix, got shape {matrix.shape}")
            _check_signs(i, matrix)
            matrix.setflags(write=False)
            matrices.append(matrix)
        if not matrices:
            raise ValueError("an assignment problem needs at least one robot")
        sizes = {m.shape[0] for m in matrices}
        if len(sizes) != 1:
            raise ValueError(f"every robot's matrix must have the same size, got {sorted(sizes)}")
        object.__setattr__(self, "costs", tuple(matrices))
        idle = tuple(float(v) for v in self.idle_cost) if self.idle_cost else (0.0,) * len(matrices)
        if len(idle) != len(matrices):
            raise ValueError(f"idle_cost needs one value per robot ({len(matrices)}), got {len(idle)}")
        if any(not (math.isfinite(v) and v >= 0) for v in idle):
            raise ValueError("idle costs must be finite and >= 0")
        object.__setattr__(self, "idle_cost", idle)

    @functools.cached_property
    def reach(self) -> np.ndarray:
        """(N, M+1): ``reach_costs`` of every robot's matrix, computed once (three callers per solve)."""
        return np.vstack([reach_costs(m) for m in self.costs])

    @functools.cached_property
    def integral(self) -> bool:
        """Every finite cost and idle cost is a whole number; computed once (see ``is_integral``)."""
        # inf rounds to itself, and NaN is rejected above, so no finiteness mask is needed. One scratch
        # buffer for every matrix: at 50 robots × 300 tasks a fresh rounded copy of each cost 5 ms.
        parts = distinct_parts(self.costs)
        scratch = np.empty(max(p.size for p in parts))
        for part in parts:
            rounded = scratch[:part.size].reshape(part.shape)
            np.round(part, out=rounded)
            if not np.equal(rounded, part, out=rounded).all():
                return False
        return all(float(v).is_integer() for v in self.idle_cost)

    @property
    def n_robots(self) -> int:
        return len(self.costs)

    @property
    def n_tasks(self) -> int:
        return self.costs[0].shape[0] - 1

    @classmethod
    def from_lists(cls, costs: Sequence, idle_cost: Sequence[float] = ()) -> AssignmentProblem:
        """From nested lists (e.g. parsed JSON); ``None`` or ``"inf"`` entries mean impossible."""
        def number(v):
            if v is None:
                return math.inf
            if isinstance(v, bool):
                raise ValueError(f"a cost must be a number, got {v!r}")
            return float(v)
        matrices = []
        for i, rows in enumerate(costs):
            if not isinstance(rows, (list, tuple)) or not all(isinstance(r, (list, tuple)) for r in rows):
                raise ValueError(f"robot {i}: costs must be a list of rows")
            widths = {len(r) for r in rows}
            if len(widths) > 1:
                raise ValueError(f"robot {i}: ragged matrix (row lengths {sorted(widths)})")
            try:
                matrices.append(np.array([[number(v) for v in r] for r in rows], dtype=float).reshape(len(rows), -1))
            except (TypeError, ValueError) as error:
                raise ValueError(f"robot {i}: {error}") from None
        return cls(tuple(matrices), tuple(idle_cost))

    def finishing_time(self, robot: int, route: Sequence[int]) -> float:
        return route_cost(self.costs[robot], route) if route else self.idle_cost[robot]

    def check_routes(self, routes: Sequence[Sequence[int]]) -> Routes:
        """Validate a complete assignment: one route per robot, every task exactly once."""
        if len(routes) != self.n_robots:
            raise ValueError(f"need one route per robot ({self.n_robots}), got {len(routes)}")
        seen: list[int] = [t for r in routes for t in r]
        if sorted(seen) != list(range(1, self.n_tasks + 1)):
            raise ValueError("routes must visit every task 1..M exactly once")
        return tuple(tuple(int(t) for t in r) for r in routes)


def _check_signs(robot: int, values: np.ndarray) -> None:
    if not (values >= 0).all():       # one pass; NaN fails it too
        if np.isnan(values).any():
            raise ValueError(f"robot {robot}: costs contain NaN")
        raise ValueError(f"robot {robot}: costs must be >= 0")


def read_only(matrix: np.ndarray) -> np.ndarray:
    """A read-only float64 view of ``matrix`` (a copy only if it is not float64): ``AssignmentProblem`` keeps
    it without copying, so the caller must not change ``matrix`` while the problem is in use. A shared
    matrix (tsotan_dist/shared_block.py) is read-only already and is returned as it is."""
    if isinstance(matrix, SharedBlockMatrix):
        return matrix
    view = np.asarray(matrix, dtype=np.float64).view()
    view.setflags(write=False)
    return view


def reach_costs(matrix: np.ndarray, source: int = 0) -> np.ndarray:
    """Cheapest cost from ``source`` (default the route's start, index 0) to each index, chaining entries."""
    return chain_costs(matrix, [source])[0]


def chain_costs(matrix: np.ndarray, sources: Sequence[int]) -> np.ndarray:
    """(len(sources), M+1): cheapest chains of matrix entries from each source to each index.

    No chain passes through index 0 (routes never return to their start).
    Bellman–Ford from all sources, one min-plus relaxation over every
    intermediate index per round: matrices of direct-path costs obey the
    triangle inequality, so the first round already changes nothing and the
    loop stops after it (Floyd–Warshall's O(M³) made this the bottleneck with
    hundreds of open tasks). The relaxation reads ``matrix`` as it is: its
    column 0 and its diagonal cannot shorten a chain to a task (costs are
    >= 0), so only column 0 of the result is set apart; one (M+1)² scratch
    buffer per call, reused for every source, instead of a copy of the matrix
    and an (S, M+1, M+1) temporary.
    """
    sources = np.asarray(sources, dtype=np.int64)
    if isinstance(matrix, SharedBlockMatrix):
        return _shared_chain_costs(matrix, sources)
    matrix = np.asarray(matrix, dtype=float)
    reach = matrix[sources]                   # a copy (fancy indexing)
    reach[:, 0] = np.inf
    reach[np.arange(len(sources)), sources] = 0.0
    scratch = np.empty_like(matrix)
    return _relaxed(reach, lambda row, out: np.min(np.add(row[:, None], matrix, out=scratch), axis=0, out=out))


def _relaxed(reach: np.ndarray, relax_row) -> np.ndarray:
    """Rounds of ``relax_row(row, out)`` (out = the cheapest one-entry extension of each chain in ``row``)
    over every source's row until nothing changes; column 0 stays as it is."""
    relaxed = np.empty_like(reach)
    for _ in range(reach.shape[1]):
        for k, row in enumerate(reach):
            relax_row(row, relaxed[k])
        np.minimum(relaxed, reach, out=relaxed)
        relaxed[:, 0] = reach[:, 0]
        if np.array_equal(relaxed, reach):
            break
        reach, relaxed = relaxed, reach
    return reach


def _shared_chain_costs(matrix: SharedBlockMatrix, sources: np.ndarray) -> np.ndarray:
    """`chain_costs` of a shared matrix. Built from one graph's travel times (``metric``) with whole
    costs, it obeys the triangle inequality exactly, so the relaxation's first round would change
    nothing: the direct entries are the answer. Otherwise the same relaxation, row 0 and the shared
    rows taken apart (no dense copy)."""
    reach = matrix[sources[:, None], np.arange(matrix.shape[0])[None, :]]
    reach[:, 0] = np.inf
    reach[np.arange(len(sources)), sources] = 0.0
    whole = matrix.metric and _whole(matrix.row0) and _whole_rows(matrix.rows)
    if whole:
        return reach
    rows, scratch = matrix.rows, np.empty_like(matrix.rows)
    return _relaxed(reach, lambda row, out: np.minimum(np.min(np.add(row[1:, None], rows, out=scratch), axis=0),
                                                      row[0] + matrix.row0, out=out))


def _whole(values: np.ndarray) -> bool:
    finite = values[np.isfinite(values)]
    return bool(np.all(finite == np.round(finite)) and (finite.size == 0 or finite.max() < 2.0**52))


_WHOLE_ROWS: dict[int, tuple[np.ndarray, bool]] = {}


def _whole_rows(rows: np.ndarray) -> bool:
    """`_whole` of shared rows, remembered for the last block (every robot of a shape asks)."""
    held = _WHOLE_ROWS.get(id(rows))
    if held is not None and held[0] is rows:
        return held[1]
    answer = _whole(rows)
    _WHOLE_ROWS.clear()
    _WHOLE_ROWS[id(rows)] = (rows, answer)
    return answer


def task_block_groups(problem: AssignmentProblem) -> list[list[int]]:
    """Robots grouped by identical task-to-task costs (rows/columns 1..M), first-seen order.

    Robots on one map at one speed differ only in row 0 (where they stand), so the fleet engine keeps one
    copy of the block per group. Each robot is compared with the groups' first members only.
    """
    groups: list[list[int]] = []
    for i, matrix in enumerate(problem.costs):
        block = matrix[1:, 1:]
        for group in groups:
            first = problem.costs[group[0]]
            if same_block(first, matrix) or np.array_equal(first[1:, 1:], block):
                group.append(i)
                break
        else:
            groups.append([i])
    return groups


def scaled_integers(values: np.ndarray, scale: int, impossible: int) -> np.ndarray:
    """``values`` × scale rounded to int64, inf (and anything above ``impossible``) as ``impossible``."""
    finite = np.isfinite(values)
    scaled = np.round(np.where(finite, values, 0.0) * scale)
    return np.where(finite, np.minimum(scaled, impossible), impossible).astype(np.int64)


def route_cost(matrix: np.ndarray, route: Sequence[int]) -> float:
    """Cost of one open route from index 0 through ``route`` (0 for the empty route)."""
    if not route:
        return 0.0
    nodes = np.fromiter((0, *route), dtype=np.int64)
    matrix = matrix if isinstance(matrix, SharedBlockMatrix) else np.asarray(matrix)
    return float(matrix[nodes[:-1], nodes[1:]].sum())


def evaluate(problem: AssignmentProblem, routes: Sequence[Sequence[int]]) -> tuple[float, float]:
    """(makespan, sum of costs) of a set of routes; ``inf`` if some leg is impossible.

    The sum counts route costs only: an idle robot's ``idle_cost`` is time it
    spends on earlier work, not travel this assignment decides.
    """
    times = [problem.finishing_time(i, r) for i, r in enumerate(routes)]
    total = sum(route_cost(problem.costs[i], r) for i, r in enumerate(routes))
    return (max(times) if times else 0.0), float(total)


@dataclass(frozen=True)
class AssignmentResult:
    """An assignment with its makespan and a proven lower bound on the optimal makespan."""

    routes: Routes
    makespan: float
    sum_of_costs: float
    lower_bound: float
    optimal: bool
    runtime_s: float
    method: str
    stats: dict = field(default_factory=dict, compare=False)

    @property
    def gap(self) -> float:
        """makespan / lower_bound - 1 (0 when proven optimal, inf with a zero bound and positive makespan)."""
        if self.makespan <= self.lower_bound * (1 + _EPS):
            return 0.0
        return math.inf if self.lower_bound <= 0 else self.makespan / self.lower_bound - 1.0

    def to_dict(self) -> dict:
        def number(v: float):
            return int(v) if float(v).is_integer() else float(v)
        return {"assignment": [list(r) for r in self.routes], "makespan": number(self.makespan),
                "sum_of_costs": number(self.sum_of_costs), "lower_bound": number(self.lower_bound),
                "optimal": bool(self.optimal), "runtime_s": round(self.runtime_s, 4)}

    def to_json(self) -> str:
        """The answer JSON of `tsotan assign` (docs/assignment.md)."""
        return json.dumps(self.to_dict())


def make_result(problem: AssignmentProblem, routes: Sequence[Sequence[int]], lower_bound: float,
                runtime_s: float, method: str, optimal: bool | None = None, **stats) -> AssignmentResult:
    """Build a result, computing makespan and sum from the costs and clipping the bound at the makespan.

    A bound above the makespan of a feasible assignment can only come from
    rounding (scaled float costs), so it is clipped: the makespan itself is then
    the optimum.
    """
    routes = problem.check_routes(routes)
    makespan, total = evaluate(problem, routes)
    lower = min(float(lower_bound), makespan)
    if optimal is None:
        optimal = is_proven(makespan, lower)
    return AssignmentResult(routes, makespan, total, lower, bool(optimal), float(runtime_s), method, dict(stats))


def is_proven(makespan: float, lower_bound: float) -> bool:
    """Makespan proven optimal by the bound (equal up to float noise).

    With integer costs the bounds are rounded up to integers where they are
    computed, so "within integrality" needs no extra slack here.
    """
    return makespan <= lower_bound * (1 + _EPS) + _EPS


def round_up_bound(problem: AssignmentProblem, value: float) -> float:
    """A proven lower bound rounded up to a whole number when J* is one (every cost integral).

    A whole (or infinite) value stays as it is without looking at the costs: the integrality check reads
    every matrix (7 ms at 50 robots × 300 tasks), and sums of integer costs are whole already.
    """
    value = float(value)
    if not math.isfinite(value) or value.is_integer() or not is_integral(problem):
        return value
    return float(math.ceil(value - 1e-9))


def is_integral(problem: AssignmentProblem) -> bool:
    """Every finite cost and idle cost is a whole number (the usual case: timesteps)."""
    return problem.integral
