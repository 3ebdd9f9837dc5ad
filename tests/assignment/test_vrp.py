import math

import numpy as np
import pytest

from tsotan_dist.assignment import AssignmentProblem, evaluate, greedy_assign, route_cost
from tsotan_dist.assignment.vrp import VrpModel, vrp_bisection
from tsotan_dist.costs import complete_matrix
from tsotan_dist.generators import generate
from tsotan_dist.graphs import RobotGraph


def _mixed_fleet(seed=3, n_tasks=25):
    """Five robots on one map: three at speed 1 (one shared profile), one at speed 2, one with a wall."""
    grid = generate("random", 30, 30, seed=seed, obstacle_density=0.2)
    rng = np.random.default_rng(seed)
    free = grid.free_cells()
    cells = [tuple(int(v) for v in free[i]) for i in rng.choice(len(free), size=5 + n_tasks, replace=False)]
    starts, tasks = cells[:5], cells[5:]
    matrices = [complete_matrix(RobotGraph(grid), s, tasks) for s in starts[:3]]
    matrices.append(complete_matrix(RobotGraph(grid, speed=2), starts[3], tasks))
    detour = complete_matrix(RobotGraph(grid), starts[4], tasks)
    detour[1:, 1:] += 3 * (detour[1:, 1:] > 0)      # a robot whose legs all cost more
    matrices.append(detour)
    return AssignmentProblem(tuple(matrices))


def test_each_robot_keeps_its_own_costs():
    problem = _mixed_fleet()
    model = VrpModel(problem, scale=1)
    assert model.data.num_profiles == 3                  # the three speed-1 robots share one
    routes = greedy_assign(problem).routes
    solution = model.solution(model.data, routes)
    by_robot = {r.vehicle_type(): r.distance() for r in solution.routes()}
    for i, route in enumerate(routes):
        assert by_robot.get(i, 0) == route_cost(problem.costs[i], route)
    assert model.routes(solution) == routes


def test_probe_respects_its_cap():
    problem = _mixed_fleet()
    model = VrpModel(problem, scale=1)
    start = greedy_assign(problem).routes
    cap = int(evaluate(problem, start)[0]) - 1
    # Counted in PyVRP's iterations, not seconds, so that a busy machine cannot change the verdict.
    found = model.probe(cap, start, seconds=math.inf, iterations=2_000)
    assert found is not None
    assert sorted(t for r in found for t in r) == list(range(1, problem.n_tasks + 1))
    assert all(route_cost(m, r) <= cap for m, r in zip(problem.costs, found))


def test_impossible_arcs_are_never_used():
    problem = _mixed_fleet(n_tasks=12)
    costs = [np.array(m) for m in problem.costs]
    costs[0][0, 1:] = np.inf                             # robot 0 cannot leave its cell
    problem = AssignmentProblem(tuple(costs))
    start = greedy_assign(problem).routes
    best, _ = vrp_bisection(problem, 1, 0.0, start, 1.0, deadline=_after(0.5))
    assert best[0] == ()
    assert evaluate(problem, best) <= evaluate(problem, start)


def _after(seconds):
    import time
    return time.perf_counter() + seconds


@pytest.mark.parametrize("mu", [1.0, 1.5])
def test_bisection_stops_when_the_bound_is_met(mu):
    problem = _mixed_fleet(n_tasks=12)
    start = greedy_assign(problem).routes
    makespan = evaluate(problem, start)[0]
    # A caller's bound at the greedy makespan: nothing to do, no probe runs.
    best, probes = vrp_bisection(problem, 1, makespan, start, mu, deadline=_after(5))
    assert best == start and probes == []


def test_a_loose_mu_bisects_like_mu_one_instead_of_starting_at_its_target():
    """μ = 1.05 over a bound below 20 has its target, ⌊μ·low⌋, at the bound itself: the first probe must
    still bisect the bracket (it used to go to the target and spend the budget there)."""
    problem = _mixed_fleet(n_tasks=20)
    start = greedy_assign(problem).routes
    high = int(evaluate(problem, start)[0])
    low = 5                                     # a weak but valid bound (every route costs more)
    assert int(1.05 * low) == low and high - low > 2
    _, probes = vrp_bisection(problem, 1, low, start, 1.05, deadline=_after(0.5))
    assert probes and probes[0].cap == (low + high) // 2
