import json
import math

import numpy as np
import pytest
from hypothesis import given, settings

from tsotan_dist.assignment import AssignmentProblem, AssignmentResult, evaluate, route_cost
from tsotan_dist.assignment.problem import chain_costs, make_result

from .strategies import arbitrary_problem

CONTRACT_COSTS = [[[0, 5, 9], [0, 0, 4], [0, 4, 0]],
                  [[0, 7, 3], [0, 0, 4], [0, 4, 0]]]


def test_sizes_and_defaults():
    problem = AssignmentProblem.from_lists(CONTRACT_COSTS)
    assert (problem.n_robots, problem.n_tasks) == (2, 2)
    assert problem.idle_cost == (0.0, 0.0)


@pytest.mark.parametrize("costs, message", [
    ([[[0, 1], [0, 0], [0, 0]]], "square"),
    ([[[0, 1], [0, 0]], [[0, 1, 2], [0, 0, 1], [0, 1, 0]]], "same size"),
    ([[[0, -1], [0, 0]]], ">= 0"),
    ([[[0, float("nan")], [0, 0]]], "NaN"),
    ([], "at least one robot"),
])
def test_invalid_matrices_are_refused(costs, message):
    with pytest.raises(ValueError, match=message):
        AssignmentProblem(tuple(np.array(c, dtype=float) for c in costs))


def test_ragged_lists_and_idle_length_are_refused():
    with pytest.raises(ValueError, match="ragged"):
        AssignmentProblem.from_lists([[[0, 1, 2], [0, 0]]])
    with pytest.raises(ValueError, match="idle_cost"):
        AssignmentProblem.from_lists(CONTRACT_COSTS, idle_cost=[1.0])


def test_none_means_impossible():
    problem = AssignmentProblem.from_lists([[[0, None], [0, 0]]])
    assert math.isinf(problem.costs[0][0, 1])


def test_route_cost_is_open():
    matrix = np.array(CONTRACT_COSTS[0], dtype=float)
    assert route_cost(matrix, []) == 0
    assert route_cost(matrix, [1, 2]) == 5 + 4
    assert route_cost(matrix, [2, 1]) == 9 + 4


def test_evaluate_uses_idle_cost_only_for_idle_robots():
    problem = AssignmentProblem.from_lists(CONTRACT_COSTS, idle_cost=[11, 2])
    assert evaluate(problem, [[1, 2], []]) == (9.0, 9.0)      # robot 0 busy (5 + 4), robot 1 idle at 2
    assert evaluate(problem, [[], [1, 2]]) == (11.0, 11.0)    # robot 0 idle at 11, robot 1 route 7 + 4


def test_result_json_matches_contract_shape():
    problem = AssignmentProblem.from_lists(CONTRACT_COSTS)
    result = make_result(problem, [[1], [2]], 5, 0.0123, "test")
    data = json.loads(result.to_json())
    assert data == {"assignment": [[1], [2]], "makespan": 5, "sum_of_costs": 8, "lower_bound": 5,
                    "optimal": True, "runtime_s": 0.0123}
    assert result.gap == 0.0


def test_result_refuses_incomplete_routes():
    problem = AssignmentProblem.from_lists(CONTRACT_COSTS)
    with pytest.raises(ValueError, match="exactly once"):
        make_result(problem, [[1], [1]], 0, 0, "test")


def test_gap():
    result = AssignmentResult(((1,),), 12.0, 12.0, 10.0, False, 0.0, "x")
    assert result.gap == pytest.approx(0.2)


@settings(max_examples=40, deadline=None)
@given(arbitrary_problem(max_robots=1, max_tasks=6))
def test_chain_costs_match_floyd_warshall(problem):
    matrix = problem.costs[0]
    dist = np.array(matrix, dtype=float)
    dist[:, 0] = np.inf                     # no chain returns to the start
    np.fill_diagonal(dist, 0.0)
    for k in range(len(dist)):
        dist = np.minimum(dist, dist[:, [k]] + dist[[k], :])
    sources = list(range(problem.n_tasks + 1))
    assert np.array_equal(chain_costs(matrix, sources), dist)
