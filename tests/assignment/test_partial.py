import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tsotan_dist.assignment import AssignmentProblem, evaluate, modified_problem, partial_assign, route_cost

from .brute import optimum
from .strategies import metric_problem


@st.composite
def problem_with_previous(draw):
    problem = draw(metric_problem(max_robots=3, max_tasks=6, min_tasks=1))
    owner = [draw(st.integers(-1, problem.n_robots - 1)) for _ in range(problem.n_tasks)]
    previous = [[t for t in draw(st.permutations(range(1, problem.n_tasks + 1))) if owner[t - 1] == i]
                for i in range(problem.n_robots)]
    return problem, previous


def _appended(problem, previous, result):
    """The plain-appending routes a result corresponds to (its new tasks after the previous ones)."""
    new = {t for r in result.routes for t in r} - {t for r in previous for t in r}
    return [[*p, *(t for t in r if t in new)] for p, r in zip(previous, result.routes)]


@settings(max_examples=30, deadline=None)
@given(problem_with_previous())
def test_previous_tasks_keep_their_robot_and_reordering_never_hurts(case):
    problem, previous = case
    result = partial_assign(problem, previous, time_limit_s=math.inf)
    assert sorted(t for r in result.routes for t in r) == list(range(1, problem.n_tasks + 1))
    for i, (before, after) in enumerate(zip(previous, result.routes)):
        assert set(before) <= set(after), f"robot {i} lost a previous task"
        if set(after) == set(before):
            assert list(after) == list(before), "a robot that got nothing new keeps its order"
    appended = _appended(problem, previous, result)
    for i, (route, plain) in enumerate(zip(result.routes, appended)):
        assert route_cost(problem.costs[i], route) <= route_cost(problem.costs[i], plain)
    # The bound is proven for the restricted problem (previous tasks fixed to their robot, any order).
    fixed = {t: i for i, r in enumerate(previous) for t in r}
    best, _ = optimum(problem.costs, fixed=fixed)
    assert result.lower_bound <= best + 1e-9 and result.makespan >= best - 1e-9


@settings(max_examples=20, deadline=None)
@given(problem_with_previous())
def test_appending_is_optimal_for_the_modified_problem(case):
    problem, previous = case
    new_tasks = [t for t in range(1, problem.n_tasks + 1) if t not in {x for r in previous for x in r}]
    if not new_tasks:
        return
    modified = modified_problem(problem, previous, new_tasks)
    best, _ = optimum(modified.costs, modified.idle_cost)
    result = partial_assign(problem, previous, time_limit_s=math.inf)
    assert result.stats["append_makespan"] == best
    # Re-sequencing only shortens routes, so the final makespan is no worse than the best plain append.
    assert result.makespan <= best


def test_modified_matrix_carries_the_remaining_cost():
    costs = np.array([[0, 3, 5, 9], [0, 0, 2, 6], [0, 2, 0, 4], [0, 6, 4, 0]], dtype=float)
    problem = AssignmentProblem((costs,))
    modified = modified_problem(problem, [[1, 2]], [3])
    # Route 0 -> 1 -> 2 costs 5; from task 2 to task 3 is 4 more.
    assert modified.idle_cost == (5.0,)
    assert modified.costs[0].tolist() == [[0, 9], [0, 0]]


def test_no_new_tasks_keeps_everything():
    costs = np.array([[0, 3, 5], [0, 0, 2], [0, 2, 0]], dtype=float)
    problem = AssignmentProblem((costs, costs))
    result = partial_assign(problem, [[2, 1], []])
    assert result.routes == ((2, 1), ()) and result.makespan == evaluate(problem, [[2, 1], []])[0]


@pytest.mark.parametrize("previous, message", [
    ([[1]], "one list per robot"),
    ([[3], []], "not in 1..2"),
    ([[1], [1]], "twice"),
])
def test_wrong_previous(previous, message):
    costs = np.array([[0, 3, 5], [0, 0, 2], [0, 2, 0]], dtype=float)
    with pytest.raises(ValueError, match=message):
        partial_assign(AssignmentProblem((costs, costs)), previous)
