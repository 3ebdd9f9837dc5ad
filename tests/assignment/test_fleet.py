import math

import pytest
from hypothesis import given, settings, strategies as st

from tsotan_dist.assignment import AssignmentProblem, evaluate, greedy_assign, solve
from tsotan_dist.assignment.solve import FLEET_ABOVE_TASKS

from .brute import optimum
from .strategies import arbitrary_problem, metric_problem
from .test_solve import _grid_problem, _valid


@settings(max_examples=25, deadline=None)
@given(metric_problem(max_robots=3, max_tasks=6, min_tasks=1), st.sampled_from([1.0, 1.2, 1.5]))
def test_bound_is_proven_and_mu_claims_hold(problem, mu):
    best, _ = optimum(problem.costs)
    result = solve(problem, mu=mu, time_limit_s=0.3, oracle="pyvrp")
    _valid(problem, result)
    assert result.method == "pyvrp"
    assert result.lower_bound <= best + 1e-9
    assert result.makespan >= best - 1e-9
    if result.makespan <= mu * result.lower_bound + 1e-9:
        assert result.makespan <= mu * best + 1e-9


@settings(max_examples=20, deadline=None)
@given(arbitrary_problem(max_robots=3, max_tasks=5, with_idle=True))
def test_any_costs_give_a_valid_answer(problem):
    best, _ = optimum(problem.costs, problem.idle_cost)
    if math.isinf(best):
        with pytest.raises((ValueError, RuntimeError)):
            solve(problem, time_limit_s=0.3, oracle="pyvrp")
        return
    result = solve(problem, time_limit_s=0.3, oracle="pyvrp")
    _valid(problem, result)
    assert result.lower_bound <= best + 1e-9 <= result.makespan + 2e-9


def test_auto_uses_the_fleet_engine_above_the_threshold():
    problem = _grid_problem(8, FLEET_ABOVE_TASKS + 10, seed=2, size=40)
    result = solve(problem, time_limit_s=1.0)
    _valid(problem, result)
    assert result.method == "pyvrp"
    assert result.makespan <= greedy_assign(problem).makespan
    assert not result.optimal or result.makespan == result.lower_bound


def test_a_stranded_greedy_falls_back_to_routing():
    problem = AssignmentProblem.from_lists([[[0, 1, 5], [0, 0, None], [0, 1, 0]]])
    result = solve(problem, oracle="pyvrp", time_limit_s=1.0)
    assert result.routes == ((2, 1),) and result.makespan == 6


def test_non_integer_costs():
    problem = AssignmentProblem.from_lists([[[0, 1.5, 2.25], [0, 0, 0.5], [0, 0.5, 0]],
                                            [[0, 2.0, 1.75], [0, 0, 0.5], [0, 0.5, 0]]])
    best, _ = optimum(problem.costs)
    result = solve(problem, oracle="pyvrp", time_limit_s=0.5)
    _valid(problem, result)
    assert result.lower_bound <= best + 1e-9


def test_hint_is_kept_when_better():
    problem = _grid_problem(4, 20, seed=1)
    good = solve(problem, time_limit_s=5)
    result = solve(problem, oracle="pyvrp", time_limit_s=0.05, hint=good.routes)
    assert evaluate(problem, result.routes)[0] <= good.makespan
