"""The CP-SAT mTSP model shared by the bisection and min-max oracles.

One ``AddCircuit`` per robot over its start (node 0) and the tasks: a chosen
arc j -> k means robot i goes from j to k; the arc k -> 0 closes the circuit
at no cost (open routes); the self-loop 0 -> 0 means the robot stays idle,
and the self-loop k -> k that it skips task k. Each task is served by exactly
one robot. Arcs are pruned by the makespan cap p: arc j -> k is left out
when reach[j] + c[j, k] > p (no route of cost <= p can use it; ``reach`` is
the cheapest chain from the start, see bounds.py), and robot i may only serve
tasks it can reach within p. The pruning removes no solution of makespan <= p.

CP-SAT needs integer costs. Costs are timesteps in practice; a matrix with
non-integer entries is scaled by 10^k (the smallest k <= 6 that makes it
integral, else 10^6 with rounding), and bounds coming back from the solver
are converted back conservatively.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from ortools.sat.python import cp_model

from .problem import reach_costs
from ..shared_block import distinct_parts
from .problem import AssignmentProblem

NUM_WORKERS = 2
RANDOM_SEED = 20240601
INTERLEAVE = False


@dataclass(frozen=True)
class ScaledCosts:
    """Integer versions of the costs for CP-SAT; ``None`` marks an impossible arc."""

    matrices: tuple[tuple[tuple[int | None, ...], ...], ...]
    idle: tuple[int, ...]
    scale: int
    exact: bool          # scaling lost nothing
    max_arcs: int        # arcs in one route at most, to bound the rounding error

    def to_cost(self, value: float) -> float:
        return value / self.scale

    def lower_to_cost(self, value: float) -> float:
        """A scaled lower bound as a proven bound in cost units."""
        if self.exact:
            return value / self.scale
        # Each rounded entry is at most 0.5 too small, a route has at most max_arcs entries.
        return max(0.0, (value - 0.5 * self.max_arcs) / self.scale)

    def cap(self, value: float) -> int:
        """A makespan cap in cost units as a scaled integer cap that removes no solution."""
        if not math.isfinite(value):
            return self.huge()
        scaled = value * self.scale
        return int(math.floor(scaled + 1e-9)) if self.exact else int(math.ceil(scaled + 0.5 * self.max_arcs))

    def huge(self) -> int:
        longest = 0
        for m in self.matrices:
            finite = [v for row in m for v in row if v is not None]
            longest += sum(sorted(finite)[-self.max_arcs:]) if finite else 0
        return int(longest + max(self.idle, default=0) + 1)


def cost_scale(problem: AssignmentProblem) -> tuple[int, bool]:
    """(10^k, exact): the smallest k <= 6 that makes every finite cost an integer, else (10^6, False)."""
    if problem.integral:     # exactly whole (computed once per problem): k = 0 without a second pass
        return 1, True
    for k in range(7):
        if all(_integral(m[np.isfinite(m)] * 10**k) for m in distinct_parts(problem.costs)) and \
                _integral(np.array(problem.idle_cost) * 10**k):
            return 10**k, True
    return 10**6, False


def _integral(values: np.ndarray) -> bool:
    return bool(np.all(np.abs(values - np.round(values)) < 1e-9 * np.maximum(1.0, np.abs(values))))


def scale_costs(problem: AssignmentProblem) -> ScaledCosts:
    scale, exact = cost_scale(problem)
    matrices = tuple(_scaled_rows(m, scale) for m in problem.costs)
    idle = tuple(int(round(v * scale)) for v in problem.idle_cost)
    return ScaledCosts(matrices, idle, scale, exact, problem.n_tasks)


def _scaled_rows(matrix: np.ndarray, scale: int) -> tuple[tuple[int | None, ...], ...]:
    """``int(round(v * scale))`` for every finite entry, None for the others; in numpy while the scaled
    values are exact in float64 (a Python call per entry took 5 ms at 50 robots × 10 tasks)."""
    finite = np.isfinite(matrix)
    scaled = np.where(finite, matrix, 0.0) * scale
    if np.abs(scaled).max(initial=0.0) >= 2.0 ** 52:
        return tuple(tuple(int(round(v * scale)) if math.isfinite(v) else None for v in row) for row in matrix.tolist())
    values = np.round(scaled).astype(np.int64).astype(object)
    values[~finite] = None
    return tuple(map(tuple, values.tolist()))


@dataclass
class CircuitModel:
    """The model plus the handles the oracles need."""

    model: cp_model.CpModel
    arcs: list[dict[tuple[int, int], cp_model.IntVar]]   # per robot: (j, k) -> literal
    route_cost: list[cp_model.LinearExpr]
    finish: list[cp_model.IntVar]
    makespan: cp_model.IntVar
    total: cp_model.LinearExpr


def build_model(problem: AssignmentProblem, scaled: ScaledCosts, cap: int, floor: int = 0,
                allowed: Sequence[frozenset[int] | None] | None = None) -> CircuitModel | None:
    """Every route <= ``cap`` (scaled units), makespan >= ``floor``; None if trivially infeasible.

    ``allowed[i]`` (optional) restricts the tasks robot i may serve.
    """
    n, m = problem.n_robots, problem.n_tasks
    model = cp_model.CpModel()
    arcs: list[dict[tuple[int, int], cp_model.IntVar]] = []
    serve: list[dict[int, cp_model.IntVar]] = []
    route_cost, finish = [], []
    cap = max(cap, floor)
    for i in range(n):
        c = scaled.matrices[i]
        reach = reach_costs(np.array([[math.inf if v is None else v for v in row] for row in c], dtype=float))
        usable = [k for k in range(1, m + 1) if reach[k] <= cap and (allowed is None or allowed[i] is None
                                                                       or k in allowed[i])]
        literals: dict[tuple[int, int], cp_model.IntVar] = {}
        circuit = []
        idle = model.new_bool_var(f"idle_{i}")
        literals[(0, 0)] = idle
        circuit.append((0, 0, idle))
        serve_i = {}
        for k in usable:
            skip = model.new_bool_var(f"skip_{i}_{k}")
            circuit.append((k, k, skip))
            # Without this, an idle robot's self-looped start would let the tasks form a circuit of their own.
            model.add_implication(idle, skip)
            serve_i[k] = skip.Not()
            close = model.new_bool_var(f"end_{i}_{k}")
            circuit.append((k, 0, close))
        terms = []
        for j in [0, *usable]:
            for k in usable:
                if j == k or c[j][k] is None or reach[j] + c[j][k] > cap:
                    continue
                lit = model.new_bool_var(f"x_{i}_{j}_{k}")
                literals[(j, k)] = lit
                circuit.append((j, k, lit))
                if c[j][k]:
                    terms.append((c[j][k], lit))
        model.add_circuit(circuit)
        cost = cp_model.LinearExpr.weighted_sum([lit for _, lit in terms], [w for w, _ in terms])
        finish_i = model.new_int_var(0, cap, f"finish_{i}")
        # An idle robot finishes at its idle cost; a busy one when its route ends.
        model.add(finish_i == cost + scaled.idle[i] * idle)
        arcs.append(literals)
        serve.append(serve_i)
        route_cost.append(cost)
        finish.append(finish_i)
    for k in range(1, m + 1):
        servers = [s[k] for s in serve if k in s]
        if not servers:
            return None
        model.add_exactly_one(servers)
    makespan = model.new_int_var(floor, cap, "makespan")
    model.add_max_equality(makespan, finish)
    total = cp_model.LinearExpr.sum(route_cost)
    return CircuitModel(model, arcs, route_cost, finish, makespan, total)


def add_hint(built: CircuitModel, routes: Sequence[Sequence[int]]) -> None:
    """Hint a complete assignment (every literal), if all its arcs survived the pruning."""
    chosen = [set(zip((0, *r), r)) | ({(0, 0)} if not r else set()) for r in routes]
    if any(not arcs <= set(literals) for arcs, literals in zip(chosen, built.arcs)):
        return
    for literals, arcs in zip(built.arcs, chosen):
        for key, lit in literals.items():
            built.model.add_hint(lit, key in arcs)


def solver(time_limit_s: float, relative_gap: float = 0.0) -> cp_model.CpSolver:
    """CP-SAT with the project's fixed settings: 2 workers, fixed seed, deterministic interleaving."""
    s = cp_model.CpSolver()
    s.parameters.num_workers = NUM_WORKERS
    s.parameters.random_seed = RANDOM_SEED
    # Interleaved search makes the outcome independent of thread timing (same input ⇒ same output
    # whenever the solve finishes before the wall-clock limit).
    s.parameters.interleave_search = INTERLEAVE
    s.parameters.max_time_in_seconds = max(0.01, float(time_limit_s))
    if relative_gap > 0:
        s.parameters.relative_gap_limit = relative_gap
    return s


def extract_routes(s: cp_model.CpSolver, built: CircuitModel, n_tasks: int) -> tuple[tuple[int, ...], ...]:
    routes = []
    for literals in built.arcs:
        succ = {j: k for (j, k), lit in literals.items() if j != k and s.boolean_value(lit)}
        route, here = [], 0
        while here in succ:
            here = succ[here]
            route.append(here)
        routes.append(tuple(route))
    return tuple(routes)
