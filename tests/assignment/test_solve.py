import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tsotan_dist.assignment import AssignmentProblem, evaluate, solve
from tsotan_dist.costs import complete_matrix
from tsotan_dist.generators import generate
from tsotan_dist.graphs import RobotGraph

from .brute import optimum
from .strategies import arbitrary_problem, metric_problem

ORACLES = ("set-partitioning", "minmax", "bisection")


def _valid(problem, result):
    assert sorted(t for r in result.routes for t in r) == list(range(1, problem.n_tasks + 1))
    assert (result.makespan, result.sum_of_costs) == pytest.approx(evaluate(problem, result.routes))
    assert result.lower_bound <= result.makespan + 1e-9


@pytest.mark.parametrize("oracle", ORACLES)
def test_hand_case(oracle):
    # Robot 0 takes task 1 (5), robot 1 task 2 (3): makespan 5. Any other split costs 7 or more.
    problem = AssignmentProblem.from_lists([[[0, 5, 9], [0, 0, 4], [0, 4, 0]],
                                            [[0, 7, 3], [0, 0, 4], [0, 4, 0]]])
    result = solve(problem, oracle=oracle)
    assert result.routes == ((1,), (2,))
    assert (result.makespan, result.sum_of_costs, result.lower_bound, result.optimal) == (5, 8, 5, True)


def test_tie_break_prefers_the_least_sum():
    # Both robots can do both tasks within makespan 10; only one split has sum 4.
    problem = AssignmentProblem.from_lists([[[0, 2, 10], [0, 0, 10], [0, 10, 0]],
                                            [[0, 10, 2], [0, 10, 0], [0, 10, 0]]])
    result = solve(problem)
    assert result.routes == ((1,), (2,)) and result.sum_of_costs == 4


def test_no_tasks():
    problem = AssignmentProblem.from_lists([[[0]], [[0]]], idle_cost=[3, 4])
    result = solve(problem)
    assert result.routes == ((), ()) and result.makespan == 4 and result.optimal


def test_unreachable_task_is_named():
    problem = AssignmentProblem.from_lists([[[0, 1, None], [0, 0, None], [0, None, 0]]])
    with pytest.raises(ValueError, match="task\\(s\\) 2 cannot be reached"):
        solve(problem)


def test_bad_parameters():
    problem = AssignmentProblem.from_lists([[[0, 1], [0, 0]]])
    with pytest.raises(ValueError, match="mu"):
        solve(problem, mu=0.5)
    with pytest.raises(ValueError, match="oracle"):
        solve(problem, oracle="magic")


def test_non_integer_costs_are_solved_exactly():
    problem = AssignmentProblem.from_lists([[[0, 1.5, 2.25], [0, 0, 0.5], [0, 0.5, 0]],
                                            [[0, 2.0, 1.75], [0, 0, 0.5], [0, 0.5, 0]]])
    best, total = optimum(problem.costs)
    result = solve(problem)
    assert result.makespan == pytest.approx(best) and result.sum_of_costs == pytest.approx(total)
    assert result.optimal


@settings(max_examples=35, deadline=None)
@given(metric_problem(max_robots=3, max_tasks=6, min_tasks=1), st.sampled_from(ORACLES))
def test_exact_matches_brute_force(problem, oracle):
    best, total = optimum(problem.costs)
    result = solve(problem, mu=1.0, time_limit_s=math.inf, oracle=oracle)
    _valid(problem, result)
    assert result.optimal
    assert result.makespan == best
    assert result.sum_of_costs == total
    assert result.lower_bound <= best


@settings(max_examples=25, deadline=None)
@given(arbitrary_problem(max_robots=3, max_tasks=5, with_idle=True), st.sampled_from(ORACLES))
def test_exact_matches_brute_force_without_triangle_inequality(problem, oracle):
    best, total = optimum(problem.costs, problem.idle_cost)
    if math.isinf(best):
        with pytest.raises(ValueError, match="cannot be"):
            solve(problem, mu=1.0, time_limit_s=math.inf, oracle=oracle)
        return
    result = solve(problem, mu=1.0, time_limit_s=math.inf, oracle=oracle)
    _valid(problem, result)
    assert result.makespan == best and result.sum_of_costs == total and result.optimal


@settings(max_examples=60, deadline=None)
@given(arbitrary_problem(max_robots=5, max_tasks=1, with_idle=True), st.sampled_from([1.0, 1.5]))
def test_one_task_is_solved_by_enumeration_exactly(problem, mu):
    # Ties (equal idle costs, equal reaches) are frequent with these small integers.
    best, total = optimum(problem.costs, problem.idle_cost)
    result = solve(problem, mu=mu, time_limit_s=math.inf)
    _valid(problem, result)
    assert (result.makespan, result.sum_of_costs) == (best, total)
    assert result.optimal and result.lower_bound == best


@settings(max_examples=30, deadline=None)
@given(metric_problem(max_robots=3, max_tasks=6, min_tasks=1), st.sampled_from([1.05, 1.2, 1.5, 2.0]),
       st.sampled_from(ORACLES))
def test_mu_bound_holds(problem, mu, oracle):
    best, _ = optimum(problem.costs)
    result = solve(problem, mu=mu, time_limit_s=math.inf, oracle=oracle)
    _valid(problem, result)
    assert result.makespan <= mu * best + 1e-9
    assert result.lower_bound <= best + 1e-9
    assert result.makespan <= mu * result.lower_bound + 1e-9


def _grid_problem(n_robots, n_tasks, seed, size=30):
    grid = generate("random", size, size, seed=seed, obstacle_density=0.2)
    rng = np.random.default_rng(seed)
    free = grid.free_cells()
    cells = [free[i] for i in rng.choice(len(free), size=n_robots + n_tasks, replace=False)]
    graph = RobotGraph(grid)
    return AssignmentProblem(tuple(complete_matrix(graph, s, cells[n_robots:]) for s in cells[:n_robots]))


def test_same_input_same_output():
    problem = _grid_problem(3, 9, seed=4)
    first, second = solve(problem, time_limit_s=math.inf), solve(problem, time_limit_s=math.inf)
    assert first.optimal
    assert (first.routes, first.makespan, first.sum_of_costs, first.lower_bound) == \
        (second.routes, second.makespan, second.sum_of_costs, second.lower_bound)


@pytest.mark.parametrize("oracle", ORACLES)
def test_tiny_time_limit_still_returns_a_feasible_assignment(oracle):
    problem = _grid_problem(6, 40, seed=1, size=50)
    result = solve(problem, mu=1.0, time_limit_s=0.05, oracle=oracle)
    _valid(problem, result)
    assert result.lower_bound >= 0 and math.isfinite(result.makespan)
    if not result.optimal:
        assert result.gap > 0


def test_external_bounds_and_hint():
    problem = _grid_problem(3, 8, seed=2)
    exact = solve(problem)
    # A caller's lower bound equal to the optimum and the optimal routes as a hint: same answer.
    hinted = solve(problem, lower=exact.makespan, upper=exact.makespan, hint=exact.routes)
    assert hinted.makespan == exact.makespan and hinted.sum_of_costs == exact.sum_of_costs and hinted.optimal
    seeded = solve(problem, rng=np.random.default_rng(5))
    assert seeded.makespan == exact.makespan


@pytest.mark.parametrize("oracle", ORACLES)
def test_feasible_when_greedy_gets_stuck(oracle):
    # Greedy appends task 1 first and then cannot reach task 2 from it; 0 -> 2 -> 1 (5 + 1) works.
    problem = AssignmentProblem.from_lists([[[0, 1, 5], [0, 0, None], [0, 1, 0]]])
    result = solve(problem, oracle=oracle)
    assert result.routes == ((2, 1),) and result.makespan == 6 and result.optimal


@pytest.mark.parametrize("spent, budget, first", [(0.8, 1.0, "routing"), (0.0, 10.0, "lp")])
def test_a_loose_mu_runs_the_lp_before_routing_only_when_routing_keeps_its_share(monkeypatch, spent, budget, first):
    """μ > 1 used to run the LP bound first whatever was left after set partitioning; with 1 s that left
    routing nothing, and μ = 1.05 ended worse than μ = 1 (6 × 30: 44 vs 36). The clock is advanced by
    hand: set partitioning 'spends' ``spent`` of the budget."""
    import types
    import importlib
    solve_module = importlib.import_module("tsotan_dist.assignment.solve")   # the package exports the function
    from tsotan_dist.assignment.minmax import OracleOutcome
    grid = generate("random", 32, 32, seed=0, obstacle_density=0.2)
    free = grid.free_cells()
    cells = [free[i] for i in np.random.default_rng(0).choice(len(free), 36, replace=False)]
    problem = AssignmentProblem(tuple(complete_matrix(RobotGraph(grid), s, cells[6:]) for s in cells[:6]))
    offset, order = [0.0], []
    real_clock = solve_module.time.perf_counter
    monkeypatch.setattr(solve_module, "time", types.SimpleNamespace(perf_counter=lambda: real_clock() + offset[0]))

    def set_partitioning(problem, scaled, bound, routes, cap, mu, deadline, lp_deadline):
        offset[0] += spent * budget
        return types.SimpleNamespace(routes=routes, lower_bound=bound, min_sum=False,
                                     stats={"settled": False, "sp_lp_complete": False})

    def lp_bound(problem, bound, makespan, time_limit_s, enough):
        order.append("lp")
        return bound

    def routing_routes(problem, seconds, start=None):
        order.append("routing")
        return None
    monkeypatch.setattr(solve_module, "set_partitioning", set_partitioning)
    monkeypatch.setattr(solve_module, "lp_bound", lp_bound)
    monkeypatch.setattr(solve_module, "routing_routes", routing_routes)
    monkeypatch.setitem(solve_module.ORACLES, "bisection",
                        lambda problem, scaled, bound, routes, cap, mu, deadline: OracleOutcome(routes, bound, False))
    result = solve(problem, mu=1.05, time_limit_s=budget)
    assert order and order[0] == first
    _valid(problem, result)
