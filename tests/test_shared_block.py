"""Shared task blocks (tsotan_dist.shared_block): every read equals the dense matrix's, robots of one graph
shape share one block, and the assignment's bounds and solves read them as they read dense matrices."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tsotan_dist.assignment import AssignmentProblem, load_bound, omega_bound, reach_bound, solve
from tsotan_dist.assignment.oracle_cpsat import cost_scale
from tsotan_dist.assignment.partial import partial_assign
from tsotan_dist.assignment.problem import chain_costs, route_cost, task_block_groups
from tsotan_dist.cost_source import CostRequest, LocalCostSource, RouteStart, robot_matrix
from tsotan_dist.costs import complete_costs, complete_matrix, modified_costs, modified_matrix
from tsotan_dist.generators import generate
from tsotan_dist.graphs import RobotGraph
from tsotan_dist.shared_block import SharedBlockMatrix, distinct_parts, select


def _random_pair(seed: int, m: int, whole: bool = True):
    rng = np.random.default_rng(seed)
    dense = rng.integers(0, 9, (m + 1, m + 1)).astype(float)
    if not whole:
        dense += rng.random((m + 1, m + 1))
    dense[rng.random((m + 1, m + 1)) < 0.1] = np.inf
    dense[:, 0] = 0.0
    np.fill_diagonal(dense, 0.0)
    rows = dense[1:].copy()
    rows.setflags(write=False)
    return dense, SharedBlockMatrix(dense[0].copy(), rows)


KEYS = [(0, 3), (2, 3), (-1, 2), (np.int64(3), np.int64(1)), (0, slice(1, None)), (slice(1, None), slice(1, None)),
        (slice(None), 3), (slice(None), slice(1, None)), (slice(0, 3), slice(None)), (slice(2, 4), 1),
        np.ix_([0, 2, 3], [0, 3, 2]), (np.array([0, 1, 2]), np.array([1, 2, 0])), np.array([0, 2]), 0, 3,
        (np.array([[0], [3]]), slice(None)), slice(1, 3)]


@pytest.mark.parametrize("key", KEYS, ids=range(len(KEYS)))
def test_every_read_equals_the_dense_matrix(key):
    dense, shared = _random_pair(1, 5)
    got, want = shared[key], dense[key]
    assert np.shape(got) == np.shape(want)
    assert np.array_equal(np.asarray(got), want)


def test_boolean_masks_and_dense_copies():
    dense, shared = _random_pair(2, 4)
    assert np.array_equal(shared[np.isfinite(dense)], dense[np.isfinite(dense)])
    assert np.array_equal(np.asarray(shared), dense) and shared.tolist() == dense.tolist()
    assert shared.shape == dense.shape and len(shared) == 5


def test_rows_of_the_wrong_shape_are_refused():
    with pytest.raises(ValueError, match="row 0 of M\\+1"):
        SharedBlockMatrix(np.zeros(4), np.zeros((3, 3)))


def test_select_takes_each_shared_block_once():
    dense, shared = _random_pair(3, 6)
    other = SharedBlockMatrix(np.arange(7.0), shared.rows)
    taken = select([shared, other, dense], [0, 4, 2])
    assert taken[0].rows is taken[1].rows
    for got, source in zip(taken, (dense, np.asarray(other), dense)):
        assert np.array_equal(np.asarray(got), source[np.ix_([0, 4, 2], [0, 4, 2])])
    assert len(distinct_parts(taken)) == 4      # two rows 0, one shared block, one dense matrix


def _warehouse_costs(seed: int, robots: int = 4, tasks: int = 7, remaining: float = 0.0):
    grid = generate("warehouse", 24, 16, seed=seed)
    graph = RobotGraph(grid)
    rng = np.random.default_rng(seed)
    free = grid.free_cells()
    cells = [free[i] for i in rng.choice(len(free), size=robots + tasks, replace=False)]
    starts, targets = cells[:robots], cells[robots:]
    if remaining:
        return graph, [modified_costs(graph, s, remaining * (1 + i), targets) for i, s in enumerate(starts)], \
            [modified_matrix(graph, s, remaining * (1 + i), targets) for i, s in enumerate(starts)]
    return graph, [complete_costs(graph, s, targets) for s in starts], [complete_matrix(graph, s, targets) for s in starts]


@pytest.mark.parametrize("remaining", [0.0, 2.5])
def test_one_graph_shape_shares_one_block_and_reads_as_dense(remaining):
    _, shared, dense = _warehouse_costs(4, remaining=remaining)
    assert all(m.rows is shared[0].rows for m in shared)
    for s, d in zip(shared, dense):
        assert np.array_equal(np.asarray(s), d)
    a, b = AssignmentProblem(tuple(shared)), AssignmentProblem(tuple(dense))
    assert np.array_equal(a.reach, b.reach)
    assert a.integral == b.integral and cost_scale(a) == cost_scale(b)
    assert (reach_bound(a), omega_bound(a), load_bound(a)) == (reach_bound(b), omega_bound(b), load_bound(b))
    assert task_block_groups(a) == task_block_groups(b) == [[0, 1, 2, 3]]
    assert np.array_equal(chain_costs(shared[1], [0, 2, 5]), chain_costs(dense[1], [0, 2, 5]))
    assert route_cost(shared[2], [3, 1, 7]) == route_cost(dense[2], [3, 1, 7])


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000), st.booleans())
def test_chains_equal_the_dense_relaxation(seed, whole):
    """Not metric (random entries): the shared relaxation gives the dense one's chains exactly."""
    dense, shared = _random_pair(seed, 6, whole)
    assert np.array_equal(chain_costs(shared, [0, 3]), chain_costs(dense, [0, 3]))


def test_solves_are_the_same_on_shared_and_dense_matrices():
    _, shared, dense = _warehouse_costs(5, robots=3, tasks=6)
    a, b = AssignmentProblem(tuple(shared)), AssignmentProblem(tuple(dense))
    first, second = solve(a, time_limit_s=5), solve(b, time_limit_s=5)
    assert (first.routes, first.makespan, first.lower_bound) == (second.routes, second.makespan, second.lower_bound)
    previous = [list(r) for r in first.routes]
    previous[0] = previous[0][:-1] if previous[0] else previous[0]
    missing = sorted(set(range(1, 7)) - {t for r in previous for t in r})
    if missing:
        assert partial_assign(a, previous).routes == partial_assign(b, previous).routes


def test_the_local_source_shares_and_the_robot_process_answers_dense():
    grid = generate("warehouse", 24, 16, seed=6)
    free = grid.free_cells()
    graphs = {f"r{i}": RobotGraph(grid) for i in range(3)}
    request = CostRequest(1, tuple(free[10:16]), {f"r{i}": RouteStart(free[i]) for i in range(3)})
    gathered = LocalCostSource(graphs).gather(request)
    assert all(isinstance(m, SharedBlockMatrix) for m in gathered.values())
    assert gathered["r0"].rows is gathered["r2"].rows
    for robot_id, matrix in gathered.items():
        dense = robot_matrix(graphs[robot_id], request, robot_id)
        assert isinstance(dense, np.ndarray) and np.array_equal(np.asarray(matrix), dense)


def test_greedy_reads_one_shared_block_as_it_reads_dense_matrices():
    from tsotan_dist.assignment.greedy import greedy_routes
    _, shared, dense = _warehouse_costs(7, robots=5, tasks=12)
    assert greedy_routes(AssignmentProblem(tuple(shared))) == greedy_routes(AssignmentProblem(tuple(dense)))
    previous = [[3], [], [1, 2], [], []]
    assert greedy_routes(AssignmentProblem(tuple(shared)), previous) == \
        greedy_routes(AssignmentProblem(tuple(dense)), previous)
