import math

import numpy as np
from hypothesis import given, settings

from tsotan_dist.assignment import AssignmentProblem, reach_bound
from tsotan_dist.assignment.route_lp import WalkLP, WalkPricing, route_lp_bound

from .brute import optimum, path_cost
from .strategies import arbitrary_problem, metric_problem
from .test_solve import _grid_problem


def _no_zero_arcs(problem):
    """The DP needs task-to-task arcs >= 1: raise every zero one to 1 (still any non-metric problem)."""
    costs = []
    for m in problem.costs:
        c = np.array(m)
        block = c[1:, 1:]
        block[(block == 0) & ~np.eye(problem.n_tasks, dtype=bool)] = 1.0
        costs.append(c)
    return AssignmentProblem(tuple(costs), problem.idle_cost)


@settings(max_examples=60, deadline=None)
@given(metric_problem(max_robots=3, max_tasks=6, min_tasks=1))
def test_bound_never_exceeds_the_optimum_metric(problem):
    problem = _no_zero_arcs(problem)
    best, _ = optimum(problem.costs)
    # The bisection may test caps above the optimum (upper is loose): none of them may be refuted.
    assert route_lp_bound(problem, 1, 0.0, 2 * best + 5, deadline=math.inf) <= best


@settings(max_examples=60, deadline=None)
@given(arbitrary_problem(max_robots=3, max_tasks=5, with_idle=True))
def test_bound_never_exceeds_the_optimum_any_costs(problem):
    problem = _no_zero_arcs(problem)
    best, _ = optimum(problem.costs, problem.idle_cost)
    if math.isinf(best):
        return
    # The bisection may test caps above the optimum (upper is loose): none of them may be refuted.
    assert route_lp_bound(problem, 1, 0.0, 2 * best + 5, deadline=math.inf) <= best


@settings(max_examples=40, deadline=None)
@given(arbitrary_problem(max_robots=2, max_tasks=4))
def test_pricing_finds_the_best_walk(problem):
    # Brute force over every walk of up to 2 * M legs that stays within the cap.
    problem = _no_zero_arcs(problem)
    pricing = WalkPricing(problem, 1)
    assert pricing.usable
    rng = np.random.default_rng(problem.n_tasks)
    prizes = rng.uniform(-1, 1, problem.n_tasks)
    cap = 12
    values, walks = pricing.best_walks(prizes, cap, per_robot=1)
    for i, matrix in enumerate(problem.costs):
        best = -math.inf
        frontier = [((t,), matrix[0][t]) for t in range(1, problem.n_tasks + 1) if matrix[0][t] <= cap]
        while frontier:
            grown = []
            for walk, cost in frontier:
                best = max(best, sum(prizes[t - 1] for t in walk))
                for t in range(1, problem.n_tasks + 1):
                    if t != walk[-1] and cost + matrix[walk[-1]][t] <= cap and len(walk) < 2 * problem.n_tasks:
                        grown.append((walk + (t,), cost + matrix[walk[-1]][t]))
            frontier = grown
        if best == -math.inf:
            assert values[i] == -math.inf
        else:
            assert values[i] >= best - 1e-9
    for robot, visits, cost in walks:
        # Every walk returned is real: its cost is what the matrix says, within the cap.
        assert cost == path_cost(problem.costs[robot], [v + 1 for v in visits]) <= cap


def test_stronger_than_reach_on_a_grid_instance():
    problem = _grid_problem(6, 45, seed=3, size=40)
    upper = 10 * reach_bound(problem)
    bound = route_lp_bound(problem, 1, reach_bound(problem), upper, deadline=math.inf)
    assert bound > reach_bound(problem)


def test_a_zero_cost_arc_between_tasks_skips_the_bound():
    problem = AssignmentProblem.from_lists([[[0, 3, 3], [0, 0, 0], [0, 0, 0]]])
    assert not WalkPricing(problem, 1).usable
    assert route_lp_bound(problem, 1, 2.0, 3.0, deadline=math.inf) == 2.0


def test_a_robot_that_cannot_idle_and_reaches_nothing_refutes():
    # Robot 1 must work (idle cost 9 > cap) but reaches no task within cap 5: J* > 5.
    problem = AssignmentProblem.from_lists([[[0, 1, 2], [0, 0, 1], [0, 1, 0]],
                                            [[0, 8, 8], [0, 0, 1], [0, 1, 0]]], idle_cost=[0, 9])
    assert WalkLP(problem, 1).refutes(5, deadline=math.inf) is True
