import math

import numpy as np
from hypothesis import given, settings

from tsotan_dist.assignment import AssignmentProblem, lp_bound, omega_bound, reach_bound
from tsotan_dist.assignment.bounds import ArcFlowLP
from tsotan_dist.assignment.problem import reach_costs

from .brute import optimum
from .strategies import arbitrary_problem, metric_problem


def test_reach_bound_hand_case():
    # Task 2 is 9 from robot 0 and 3 from robot 1; task 1 is 5 and 7: the bound is max(5, 3) = 5.
    problem = AssignmentProblem.from_lists([[[0, 5, 9], [0, 0, 4], [0, 4, 0]],
                                            [[0, 7, 3], [0, 0, 4], [0, 4, 0]]])
    assert reach_bound(problem) == 5


def test_reach_costs_chain_through_tasks_when_cheaper():
    # Without the triangle inequality, 0 -> 1 -> 2 (1 + 1) beats the direct 0 -> 2 (10).
    matrix = np.array([[0, 1, 10], [0, 0, 1], [0, 1, 0]], dtype=float)
    assert list(reach_costs(matrix)) == [0, 1, 2]


def test_idle_cost_raises_reach_bound():
    problem = AssignmentProblem.from_lists([[[0, 3], [0, 0]], [[0, 4], [0, 0]]], idle_cost=[0, 9])
    # Robot 1 either idles (9) or travels at least 4: whatever happens it finishes at >= 4.
    assert reach_bound(problem) == 4


def test_omega_counts_zero_costs():
    # Two tasks on the robot's own cell: the optimum is 0, and so must the bound be.
    problem = AssignmentProblem.from_lists([[[0, 0, 0], [0, 0, 0], [0, 0, 0]]])
    assert omega_bound(problem) == 0


def test_lp_is_infeasible_below_a_clear_optimum():
    # One robot, tasks in a line at 1, 2, 3: the optimum is 3, so J = 2 must be refuted.
    costs = np.array([[0, 1, 2, 3], [0, 0, 1, 2], [0, 1, 0, 1], [0, 2, 1, 0]], dtype=float)
    lp = ArcFlowLP(AssignmentProblem((costs,)))
    assert not lp.feasible(2)
    assert lp.feasible(3)


def test_connectivity_cuts_beat_the_plain_lp():
    # Found by search: at J = 13 the LP without cuts (one round) is feasible, with cuts it is not.
    points = [(2, 8), (6, 0), (3, 8), (5, 0), (7, 7)]
    costs = np.array([[abs(a[0] - b[0]) + abs(a[1] - b[1]) for b in points] for a in points], dtype=float)
    costs[:, 0] = 0
    problem = AssignmentProblem((costs,))
    assert ArcFlowLP(problem, max_rounds=1).feasible(13)
    assert not ArcFlowLP(problem).feasible(13)
    assert optimum(problem.costs)[0] > 13


def _check(problem):
    best, _ = optimum(problem.costs, problem.idle_cost)
    reach, omega = reach_bound(problem), omega_bound(problem)
    assert reach <= best + 1e-9
    assert omega <= best + 1e-9
    if math.isfinite(best):
        lp = lp_bound(problem, reach, best, time_limit_s=5)
        assert reach <= lp <= best + 1e-9


@settings(max_examples=40, deadline=None)
@given(metric_problem(max_robots=3, max_tasks=6))
def test_bounds_never_exceed_the_optimum_metric(problem):
    _check(problem)


@settings(max_examples=40, deadline=None)
@given(arbitrary_problem(max_robots=3, max_tasks=5, with_idle=True))
def test_bounds_never_exceed_the_optimum_arbitrary(problem):
    _check(problem)
