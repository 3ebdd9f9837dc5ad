import itertools
import math
import time

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tsotan_dist.assignment import AssignmentProblem, evaluate, greedy_assign, lp_bound, reach_bound, solve
from tsotan_dist.assignment import set_partitioning as sp
from tsotan_dist.assignment.oracle_cpsat import scale_costs

from .brute import best_route, optimum
from .strategies import arbitrary_problem, metric_problem
from .test_solve import _grid_problem


def _pool(problem):
    return sp.RoutePool(scale_costs(problem))


def _with_optimum(problem):
    return (problem, *optimum(problem.costs, problem.idle_cost))


# Tiny instances with their brute-force (least makespan, least sum among makespan-optimal); feasible only.
SOLVED = st.one_of(metric_problem(max_robots=3, max_tasks=6, min_tasks=1),
                   arbitrary_problem(max_robots=3, max_tasks=5, with_idle=True)) \
    .map(_with_optimum).filter(lambda solved: math.isfinite(solved[1]))


@settings(max_examples=40, deadline=None)
@given(arbitrary_problem(max_robots=1, max_tasks=6), st.integers(0, 40))
def test_enumeration_lists_every_set_with_its_cheapest_route(problem, cap):
    matrix = problem.costs[0]
    sets = sp.enumerate_route_sets(matrix, cap, max_prefixes=10**6)
    listed = {int(mask): float(cost) for mask, cost in zip(sets.masks, sets.costs)}
    m = problem.n_tasks
    expected = {}
    for size in range(1, m + 1):
        for tasks in itertools.combinations(range(1, m + 1), size):
            cost, _ = best_route(matrix, tasks)
            if cost <= cap:
                expected[sum(1 << (t - 1) for t in tasks)] = cost
    assert listed == expected
    assert list(sets.costs) == sorted(sets.costs)
    for j in range(len(sets.masks)):
        route = sets.route(j)
        assert sum(1 << (t - 1) for t in route) == sets.masks[j] and len(set(route)) == len(route)
        assert evaluate(AssignmentProblem((matrix,)), [route])[0] == sets.costs[j]


def test_enumeration_gives_up_beyond_its_limit():
    problem = _grid_problem(1, 12, seed=3)
    assert sp.enumerate_route_sets(problem.costs[0], 10**6, max_prefixes=100) is None
    pool = sp.RoutePool(scale_costs(problem), max_prefixes=100)
    assert pool.at(10**6) is None and sp.lp_refutes(pool, 10**6) is None
    assert sp.probe(pool, 10**6, math.inf) == ("TOO_MANY_ROUTES", None)


@settings(max_examples=40, deadline=None)
@given(SOLVED)
def test_lp_never_refutes_a_cap_at_or_above_the_optimum(solved):
    problem, best, _ = solved
    pool = _pool(problem)
    assert sp.lp_refutes(pool, int(best)) is False
    assert sp.lp_refutes(pool, int(best) + 3) is False


@settings(max_examples=40, deadline=None)
@given(SOLVED)
def test_probe_is_the_least_sum_under_the_cap_and_infeasible_below_the_optimum(solved):
    problem, best, total = solved
    pool = _pool(problem)
    status, routes = sp.probe(pool, int(best), math.inf)
    assert status == "OPTIMAL"
    assert evaluate(problem, routes) == (best, total)
    if best >= 1:
        assert sp.probe(pool, int(best) - 1, math.inf) == ("INFEASIBLE", None)


@settings(max_examples=40, deadline=None)
@given(SOLVED, st.integers(1, 4))
def test_price_and_branch_claims_the_least_sum_only_when_proven(solved, kept):
    problem, best, total = solved
    pool = _pool(problem)
    with pytest.MonkeyPatch.context() as patch:
        # Every probe goes through the restricted guess, on very few columns (often a poor one).
        patch.setattr(sp, "RESTRICT_ABOVE", 0)
        patch.setattr(sp, "RESTRICTED_COLUMNS", kept)
        status, routes = sp.probe(pool, int(best), math.inf)
    assert status == "OPTIMAL" and evaluate(problem, routes) == (best, total)


def test_a_guess_above_the_lp_bound_is_not_returned_as_the_least_sum(monkeypatch):
    # Least sum 4 (robot 0 -> task 1, robot 1 -> task 2); the swapped split also fits under 10 but sums 20.
    problem = AssignmentProblem.from_lists([[[0, 2, 10], [0, 0, 10], [0, 10, 0]],
                                            [[0, 10, 2], [0, 10, 0], [0, 10, 0]]])
    pool = _pool(problem)
    counts = pool.columns(10)

    def column(robot, mask):
        return sum(counts[:robot]) + int(np.flatnonzero(pool.sets[robot].masks[:counts[robot]] == mask)[0])

    def swapped_guess(costs, *_):
        guess = np.zeros(len(costs))
        guess[[column(0, 0b10), column(1, 0b01)]] = 1
        return guess, 4

    monkeypatch.setattr(sp, "RESTRICT_ABOVE", 0)
    monkeypatch.setattr(sp, "_restricted_guess", swapped_guess)
    assert sp.probe(pool, 10, math.inf) == ("OPTIMAL", ((1,), (2,)))


@settings(max_examples=40, deadline=None)
@given(arbitrary_problem(max_robots=3, max_tasks=5, with_idle=True), st.sampled_from([1.0, 1.05, 1.5]))
def test_oracle_settles_tiny_instances_within_mu(problem, mu):
    best, total = optimum(problem.costs, problem.idle_cost)
    if math.isinf(best):
        return
    try:
        incumbent = greedy_assign(problem).routes
    except ValueError:
        return      # greedy stuck on impossible arcs: solve's other path, tested in test_solve
    if not math.isfinite(evaluate(problem, incumbent)[0]):
        return
    outcome = sp.set_partitioning(problem, scale_costs(problem), 0.0, incumbent, math.inf, mu, math.inf)
    makespan, sum_of_costs = evaluate(problem, outcome.routes)
    assert outcome.stats["settled"] and outcome.stats["sp_lp_complete"]
    assert outcome.lower_bound <= best <= makespan <= mu * outcome.lower_bound + 1e-9
    if mu == 1.0:
        assert outcome.min_sum and (makespan, sum_of_costs) == (best, total)


def test_idle_robot_must_finish_its_earlier_work():
    # Robot 1 is still busy until 9 (modified matrix: row 0 carries it); robot 0 is free.
    problem = AssignmentProblem.from_lists([[[0, 4, 6], [0, 0, 3], [0, 3, 0]],
                                            [[0, 10, 11], [0, 0, 1], [0, 1, 0]]], idle_cost=[0, 9])
    outcome = sp.set_partitioning(problem, scale_costs(problem), 0.0, ((1, 2), ()), math.inf, 1.0, math.inf)
    assert evaluate(problem, outcome.routes) == optimum(problem.costs, problem.idle_cost) == (9.0, 7.0)
    assert outcome.routes == ((1, 2), ()) and outcome.min_sum


def test_scaled_costs_are_enumerated_in_scaled_units():
    problem = AssignmentProblem.from_lists([[[0, 1.5, 2.25], [0, 0, 0.5], [0, 0.5, 0]],
                                            [[0, 2.0, 1.75], [0, 0, 0.5], [0, 0.5, 0]]])
    outcome = sp.set_partitioning(problem, scale_costs(problem), 0.0, greedy_assign(problem).routes, math.inf, 1.0,
                                  math.inf)
    assert evaluate(problem, outcome.routes) == pytest.approx(optimum(problem.costs))
    assert outcome.stats["settled"]


def test_inexact_scaling_is_left_to_the_circuit_model():
    problem = AssignmentProblem.from_lists([[[0, 1 / 3, 1], [0, 0, 1], [0, 1, 0]]])
    assert sp.set_partitioning(problem, scale_costs(problem), 0.0, ((1, 2),), math.inf, 1.0, math.inf) is None


def test_lp_is_stronger_than_the_arc_flow_lp_on_a_grid_instance():
    # No wall-clock limit anywhere (the circuit model proves this optimum in about 0.1 s): the verdict cannot
    # depend on how busy the machine is. (4, 14, seed 6) took the circuit model 28 s on a loaded machine.
    problem = _grid_problem(4, 10, seed=2)
    exact = solve(problem, time_limit_s=math.inf, oracle="bisection")
    assert exact.optimal
    outcome = sp.set_partitioning(problem, scale_costs(problem), reach_bound(problem), exact.routes,
                                  math.inf, 1.0, math.inf)
    arc_flow = lp_bound(problem, reach_bound(problem), exact.makespan, time_limit_s=math.inf)
    assert arc_flow <= outcome.stats["sp_lp_bound"] <= exact.makespan
    assert outcome.stats["sp_lp_bound"] > arc_flow
    assert (outcome.lower_bound, *evaluate(problem, outcome.routes)) == \
        (exact.makespan, exact.makespan, exact.sum_of_costs)


def test_solve_falls_back_to_the_circuit_model_when_routes_are_too_many(monkeypatch):
    problem = _grid_problem(3, 10, seed=2)
    expected = solve(problem, time_limit_s=math.inf, oracle="bisection")
    monkeypatch.setattr(sp, "MAX_PREFIXES", 5)
    result = solve(problem, time_limit_s=math.inf)
    assert result.optimal and (result.makespan, result.sum_of_costs) == (expected.makespan, expected.sum_of_costs)
    assert result.stats.get("sp_lp_complete") is not True and not result.stats.get("settled")


def test_out_of_time_keeps_a_valid_bound():
    problem = _grid_problem(6, 30, seed=1, size=50)
    incumbent = greedy_assign(problem).routes
    outcome = sp.set_partitioning(problem, scale_costs(problem), reach_bound(problem), incumbent, math.inf, 1.0,
                                  time.perf_counter() + 0.01)
    assert reach_bound(problem) <= outcome.lower_bound <= evaluate(problem, outcome.routes)[0]
    assert evaluate(problem, outcome.routes) <= evaluate(problem, incumbent)


def test_same_input_same_output_on_a_paper_sized_instance():
    problem = _grid_problem(6, 20, seed=3, size=50)
    first, second = solve(problem, time_limit_s=math.inf), solve(problem, time_limit_s=math.inf)
    assert first.optimal and first.stats["settled"]
    assert (first.routes, first.makespan, first.sum_of_costs, first.lower_bound) == \
        (second.routes, second.makespan, second.sum_of_costs, second.lower_bound)
