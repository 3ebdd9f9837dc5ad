"""Algorithm 1 on errand matrices (tsotan_dist.errands): μ = 1 is the brute-force optimum over every
assignment and order of tasks of 1-3 errands, walked on each robot's own graph."""

import pytest
from hypothesis import given, settings, strategies as st

from errand_brute import Walker, errand_optimum
from tsotan_dist.assignment import AssignmentProblem, evaluate, load_bound, solve
from tsotan_dist.costs import complete_matrix
from tsotan_dist.generators import generate
from tsotan_dist.graphs import RobotGraph

from .brute import optimum
from .strategies import arbitrary_problem

ORACLES = ("set-partitioning", "minmax", "bisection")


@st.composite
def errand_instance(draw):
    grid = generate("random", 9, 9, seed=draw(st.integers(0, 30)), obstacle_density=0.2)
    free = grid.free_cells()
    cell = st.integers(0, len(free) - 1).map(lambda i: free[i])
    n = draw(st.integers(2, 4))
    graphs = [RobotGraph(grid, connectivity=draw(st.sampled_from([4, 8])), speed=draw(st.sampled_from([1, 2])))
              for _ in range(n)]
    starts = [draw(cell) for _ in range(n)]
    tasks = [tuple(draw(cell) for _ in range(draw(st.integers(1, 3)))) for _ in range(draw(st.integers(1, 6)))]
    return graphs, starts, tasks


@settings(max_examples=40, deadline=None)
@given(errand_instance(), st.sampled_from(ORACLES))
def test_mu_one_is_the_brute_force_optimum(instance, oracle):
    graphs, starts, tasks = instance
    matrices = tuple(complete_matrix(g, s, [t[0] for t in tasks], [t[1:] for t in tasks])
                     for g, s in zip(graphs, starts))
    problem = AssignmentProblem(matrices)
    best = errand_optimum([Walker(g) for g in graphs], starts, tasks)
    result = solve(problem, mu=1.0, time_limit_s=20, oracle=oracle)
    assert sorted(k for route in result.routes for k in route) == list(range(1, len(tasks) + 1))
    assert result.optimal and result.makespan == best
    assert evaluate(problem, result.routes)[0] == pytest.approx(best)
    assert result.lower_bound <= best


@settings(max_examples=20, deadline=None)
@given(errand_instance(), st.sampled_from([1.2, 1.5]))
def test_mu_bound_holds_on_errand_matrices(instance, mu):
    graphs, starts, tasks = instance
    problem = AssignmentProblem(tuple(complete_matrix(g, s, [t[0] for t in tasks], [t[1:] for t in tasks])
                                      for g, s in zip(graphs, starts)))
    best = errand_optimum([Walker(g) for g in graphs], starts, tasks)
    result = solve(problem, mu=mu, time_limit_s=20)
    assert best <= result.makespan <= mu * best + 1e-9
    assert result.lower_bound <= best + 1e-9


@settings(max_examples=30, deadline=None)
@given(errand_instance())
def test_the_load_bound_is_below_the_brute_force_optimum_on_errand_matrices(instance):
    graphs, starts, tasks = instance
    problem = AssignmentProblem(tuple(complete_matrix(g, s, [t[0] for t in tasks], [t[1:] for t in tasks])
                                      for g, s in zip(graphs, starts)))
    assert load_bound(problem) <= errand_optimum([Walker(g) for g in graphs], starts, tasks)


@settings(max_examples=40, deadline=None)
@given(arbitrary_problem(max_robots=3, max_tasks=5, with_idle=True))
def test_the_load_bound_holds_without_the_triangle_inequality(problem):
    best, _ = optimum(problem.costs, problem.idle_cost)
    assert load_bound(problem) <= best + 1e-9


def test_the_load_bound_hand_case():
    # Two robots, two tasks whose cheapest entering arcs cost 6 and 4: J* >= 10 / 2.
    problem = AssignmentProblem.from_lists([[[0, 6, 9], [0, 0, 4], [0, 8, 0]],
                                            [[0, 7, 5], [0, 0, 6], [0, 9, 0]]])
    assert load_bound(problem) == 5
