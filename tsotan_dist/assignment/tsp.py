"""Exact single-robot open-path TSP: the order in which one robot visits its tasks.

Held–Karp dynamic programming (vectorised over subsets of equal size) for
up to ``HELD_KARP_MAX`` tasks, CP-SAT ``AddCircuit`` above. Integer costs are
assumed by the CP-SAT path (scaled like the assignment oracle otherwise).
"""

from __future__ import annotations

import functools
import math
from typing import Sequence

import numpy as np
from ortools.sat.python import cp_model

from ..shared_block import as_costs
from .oracle_cpsat import NUM_WORKERS, RANDOM_SEED
from .problem import route_cost

HELD_KARP_MAX = 12


def best_order(matrix: np.ndarray, tasks: Sequence[int], time_limit_s: float = 5.0,
               fallback: Sequence[int] | None = None) -> tuple[tuple[int, ...], bool]:
    """The cheapest open path from index 0 through ``tasks``; (order, proven optimal).

    ``fallback`` (an order of the same tasks) is returned when the solver
    finds nothing better within the time limit.
    """
    tasks = list(tasks)
    if len(tasks) <= 1:
        return tuple(tasks), True
    if len(tasks) <= HELD_KARP_MAX:
        return _held_karp(as_costs(matrix), tasks), True
    order, proven = _circuit(as_costs(matrix), tasks, time_limit_s, fallback)
    if fallback is not None and route_cost(matrix, fallback) < route_cost(matrix, order):
        return tuple(fallback), False
    return order, proven


def _held_karp(matrix: np.ndarray, tasks: list[int]) -> tuple[int, ...]:
    k = len(tasks)
    nodes = np.array([0, *tasks])
    c = matrix[np.ix_(nodes, nodes)]          # local indices: 0 start, 1..k tasks
    into = c[1:, 1:].T                        # into[j, i]: cost of the arc from task i to task j
    full = 1 << k
    dp = np.full((full, k), np.inf)           # dp[S, j]: cheapest path from start over S ending at task j
    parent = np.full((full, k), -1, dtype=np.int64)
    dp[1 << np.arange(k), np.arange(k)] = c[0, 1:]
    for ending, last, before in _subset_layers(k):
        # candidates[p, i] = dp[before_p, i] + c[i, last_p]; i = last_p is inf already (dp[S, j] is
        # finite only for j in S, and before_p lacks last_p), so no mask is needed.
        candidates = dp[before] + into[last]
        choice = np.argmin(candidates, axis=1)
        dp[ending, last] = candidates[np.arange(len(ending)), choice]
        parent[ending, last] = choice
    mask, last = full - 1, int(np.argmin(dp[full - 1]))
    order = []
    while last >= 0:
        order.append(tasks[last])
        previous = int(parent[mask, last]) if mask & (mask - 1) else -1
        mask ^= 1 << last
        last = previous
    return tuple(reversed(order))


@functools.lru_cache(maxsize=HELD_KARP_MAX + 1)
def _subset_layers(k: int) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]:
    """Per subset size 2..k, every (subset S, task j in S, S without j): one vectorised DP step per size
    (a step per size and task made re-sequencing 50 robots' routes cost tens of milliseconds)."""
    masks = np.arange(1 << k)
    bits = (masks[:, None] >> np.arange(k)) & 1
    size = bits.sum(axis=1)
    layers = []
    for n in range(2, k + 1):
        which, last = np.nonzero(bits[size == n])
        ending = masks[size == n][which]
        layers.append((ending, last, ending ^ (1 << last)))
    return tuple(layers)


def _circuit(matrix: np.ndarray, tasks: list[int], time_limit_s: float,
             fallback: Sequence[int] | None) -> tuple[tuple[int, ...], bool]:
    nodes = [0, *tasks]
    finite = matrix[np.ix_(nodes, nodes)]
    values = finite[np.isfinite(finite)]
    scale = 1 if np.all(values == np.round(values)) else 10**6
    model = cp_model.CpModel()
    literals, arcs, terms = {}, [], []
    for a in range(len(nodes)):
        for b in range(1, len(nodes)):
            if a != b and math.isfinite(finite[a, b]):
                lit = model.new_bool_var(f"x_{a}_{b}")
                literals[(a, b)] = lit
                arcs.append((a, b, lit))
                terms.append((int(round(finite[a, b] * scale)), lit))
        if a:
            arcs.append((a, 0, model.new_bool_var(f"end_{a}")))
    model.add_circuit(arcs)
    model.minimize(cp_model.LinearExpr.weighted_sum([l for _, l in terms], [w for w, _ in terms]))
    if fallback is not None:
        position = {t: i for i, t in enumerate(nodes)}
        chosen = set(zip([0, *[position[t] for t in fallback]], [position[t] for t in fallback]))
        for key, lit in literals.items():
            model.add_hint(lit, key in chosen)
    solver = cp_model.CpSolver()
    solver.parameters.num_workers = NUM_WORKERS
    solver.parameters.random_seed = RANDOM_SEED
    solver.parameters.interleave_search = True
    solver.parameters.max_time_in_seconds = max(0.01, time_limit_s)
    status = solver.solve(model)
    if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return (tuple(fallback) if fallback is not None else tuple(tasks)), False
    succ = {a: b for (a, b), lit in literals.items() if solver.boolean_value(lit)}
    order, here = [], 0
    while here in succ:
        here = succ[here]
        order.append(nodes[here])
    return tuple(order), status == cp_model.OPTIMAL
