"""Errand tasks' costs (tsotan_dist.errands, tsotan_dist.costs): each entry against a walk along the errands."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tsotan_dist.cost_delta import AnswerMemory
from tsotan_dist.cost_source import CostRequest, RouteStart, robot_matrix
from tsotan_dist.costs import complete_matrix, modified_matrix
from tsotan_dist.coords import errand_cells
from tsotan_dist.errands import chain_times, walk_time
from tsotan_dist.generators import generate
from tsotan_dist.graphs import RobotGraph
from tsotan_dist.maps import GridMap


def _walk(graph, start, cells):
    """Travel along `cells` from `start`, each leg a breadth-first distance rounded up on its own."""
    total, here = 0.0, start
    for cell in cells:
        moves = graph.moves_between(here, cell)
        total += math.inf if math.isinf(moves) else math.ceil(moves / graph.speed)
        here = cell
    return total


def _tasks(draw, free, count):
    tasks = []
    for _ in range(count):
        n = draw(st.integers(1, 3))
        tasks.append(tuple(free[draw(st.integers(0, len(free) - 1))] for _ in range(n)))
    return tasks


@settings(max_examples=30, deadline=None)
@given(st.data(), st.integers(0, 40), st.sampled_from([1, 2]), st.sampled_from([4, 8]))
def test_each_entry_is_the_walk_along_the_errands(data, seed, speed, connectivity):
    grid = generate("random", 16, 16, seed=seed, obstacle_density=0.2)
    graph = RobotGraph(grid, connectivity=connectivity, speed=speed)
    free = grid.free_cells()
    start = free[data.draw(st.integers(0, len(free) - 1))]
    tasks = _tasks(data.draw, free, data.draw(st.integers(1, 5)))
    matrix = complete_matrix(graph, start, [t[0] for t in tasks], [t[1:] for t in tasks])
    for k, task in enumerate(tasks, start=1):
        assert matrix[0, k] == _walk(graph, start, task)
        for j, other in enumerate(tasks, start=1):
            if j != k:
                assert matrix[j, k] == _walk(graph, other[-1], task)
    assert np.all(matrix[:, 0] == 0) and np.all(np.diag(matrix) == 0)
    # Skipping a task never makes a route longer (what the Omega proofs lean on).
    m = len(tasks) + 1
    full = matrix.copy()
    np.fill_diagonal(full, np.inf)
    for a in range(m):
        for b in range(1, m):
            for c in range(1, m):
                if len({a, b, c}) == 3:
                    assert full[a, c] <= full[a, b] + full[b, c] + 1e-9


def test_one_errand_tails_give_the_one_cell_matrix():
    grid = generate("office", 20, 20, seed=3, obstacle_density=0.2)
    graph = RobotGraph(grid, speed=2)
    free = grid.free_cells()
    cells = [free[i] for i in (3, 50, 90, 120, 7)]
    one_cell = complete_matrix(graph, cells[0], cells[1:])
    assert np.array_equal(complete_matrix(graph, cells[0], cells[1:], [()] * 4), one_cell)
    request = CostRequest(1, tuple(cells[1:]), {"r": RouteStart(cells[0])}, (), ((),) * 4)
    assert request.tails == ()
    assert np.array_equal(robot_matrix(graph, request, "r"), one_cell)


def test_hand_case_pickup_then_delivery():
    graph = RobotGraph(GridMap.from_ascii("......\n......"))
    # Task 1: (1,0) then (5,0); task 2: (5,1) alone.
    matrix = complete_matrix(graph, (0, 0), [(1, 0), (5, 1)], [((5, 0),), ()])
    assert matrix.tolist() == [[0, 1 + 4, 6], [0, 0, 1], [0, 5 + 4, 0]]
    modified = modified_matrix(graph, (0, 1), 3, [(1, 0), (5, 1)], [((5, 0),), ()])
    assert modified[0].tolist() == [0, 3 + 2 + 4, 3 + 5]


def test_unreachable_errand_makes_the_task_unreachable():
    graph = RobotGraph(GridMap.from_ascii("..@.\n..@."))
    matrix = complete_matrix(graph, (0, 0), [(1, 0), (0, 1)], [((3, 0),), ()])
    assert math.isinf(matrix[0, 1]) and math.isinf(matrix[2, 1]) and matrix[0, 2] == 1
    assert walk_time(graph, (0, 0), [(1, 1), (3, 1)]) == math.inf
    assert chain_times(graph.topology, 1, [((3, 0),)], [(1, 0)]).tolist() == [math.inf]


def test_errand_requests_are_answered_whole_and_never_a_base():
    graph = RobotGraph(generate("random", 12, 12, seed=1, obstacle_density=0.1))
    free = graph.grid.free_cells()
    memory = AnswerMemory()
    tasks = tuple(free[i] for i in range(10, 30, 2))
    chained = CostRequest(1, tasks, {"r": RouteStart(free[0])}, (), ((free[40],),) + ((),) * 9)
    first = memory.answer(graph, chained, "r")
    assert isinstance(first, np.ndarray) and memory.last is None
    plain = CostRequest(2, tasks, {"r": RouteStart(free[0])})
    assert isinstance(memory.answer(graph, plain, "r", base=1), np.ndarray)
    again = CostRequest(3, tasks, {"r": RouteStart(free[1])}, (), chained.tails)
    assert np.array_equal(memory.answer(graph, again, "r", base=2), robot_matrix(graph, again, "r"))


def test_errand_cells_says_what_is_wrong():
    assert errand_cells([[1, 2], (3, 4)]) == ((1, 2), (3, 4))
    with pytest.raises(ValueError, match="1 to"):
        errand_cells([])
    with pytest.raises(ValueError, match=r"errands\[1\]"):
        errand_cells([[1, 2], [1]])
    with pytest.raises(ValueError, match="list of"):
        errand_cells("12")
