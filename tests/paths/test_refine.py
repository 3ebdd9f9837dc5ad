import numpy as np
import pytest

from tsotan_dist.graphs import RobotGraph
from tsotan_dist.paths import validate_paths
from tsotan_dist.paths.lacam import LaCAMPlanner
from tsotan_dist.paths.lowlevel import lower_bound
from tsotan_dist.paths.refine import classic_cost, refine

from .helpers import agent, ascii_graph, crowd_on, movingai_map


def test_a_robot_pushed_off_its_goal_stays_when_the_passer_can_go_around():
    graph = ascii_graph("""
.....
.....
""")
    home = agent("home", graph, (2, 0), (2, 0))
    passer = agent("passer", graph, (0, 0), (4, 0))
    # A complete, collision-free solution in which the passer pushes "home" off its goal and back.
    paths = [[(2, 0), (3, 0), (3, 1), (2, 1), (2, 0)], [(0, 0), (1, 0), (2, 0), (3, 0), (4, 0)]]
    assert validate_paths([home, passer], paths) == []
    assert classic_cost(home, paths[0]) == (4, 0)
    better = refine([home, passer], paths)
    assert validate_paths([home, passer], better) == []
    assert set(better[0]) == {(2, 0)}
    assert better[1][-1] == (4, 0) and classic_cost(passer, better[1])[0] == 6   # around "home": +2


def test_a_robot_delayed_on_its_way_gets_its_shortest_path_and_the_one_in_its_way_is_replanned():
    graph = ascii_graph("""
.....
.....
""")
    late = agent("late", graph, (0, 0), (4, 0))
    crosser = agent("crosser", graph, (1, 1), (3, 1))
    # Nobody is ever pushed off a goal, but both wait or go round: "late" waits for the crosser,
    # which goes through row 0, right across late's shortest path.
    paths = [[(0, 0)] * 4 + [(1, 0), (2, 0), (3, 0), (4, 0)], [(1, 1), (1, 0), (2, 0), (3, 0), (3, 1)]]
    assert validate_paths([late, crosser], paths) == []
    assert [classic_cost(a, p) for a, p in zip([late, crosser], paths)] == [(7, 7), (4, 4)]
    better = refine([late, crosser], paths)
    assert validate_paths([late, crosser], better) == []
    assert [classic_cost(a, p)[0] for a, p in zip([late, crosser], better)] == [lower_bound(late), lower_bound(crosser)]


def test_refining_a_dense_lacam_solution_keeps_it_valid_and_never_costlier():
    grid = movingai_map("random-32-32-20.map")
    agents = crowd_on(grid, 120, np.random.default_rng(3), [RobotGraph(grid)], [0.3])
    plain = LaCAMPlanner(30.0, np.random.default_rng(0), refine_s=0.0).plan(agents, 10)
    refined = LaCAMPlanner(30.0, np.random.default_rng(0), refine_s=5.0).plan(agents, 10)
    assert validate_paths(agents, plain) == [] and validate_paths(agents, refined) == []
    cost = lambda paths: sum(classic_cost(a, p)[0] for a, p in zip(agents, paths))   # noqa: E731
    assert cost(refined) <= cost(plain)   # strictly lower in practice; the budget is wall-clock
    assert all(p[-1] == a.goals[-1] for a, p in zip(agents, refined))


def test_a_recurring_configuration_does_not_replay_the_solution_forever():
    graph = ascii_graph("....")
    a = agent("a", graph, (0, 0), (3, 0))
    planner = LaCAMPlanner(5.0, refine_s=0.0)
    # A cached solution in which the configuration at t = 1 recurs at t = 3.
    path = [(0, 0), (1, 0), (2, 0), (1, 0), (2, 0), (3, 0)]
    planner._remember([a], [path])
    moved = agent("a", graph, (1, 0), (3, 0))
    starts = []
    for _ in range(3):
        plan = planner._continuation([moved], 2)
        starts.append(planner._offset)
        moved = agent("a", graph, plan[0][2], (3, 0))   # the caller executes two steps
    # Standing at (1, 0) again after two steps is t = 3, not t = 1 once more.
    assert starts == [1, 3, 5]


def test_refinement_budget_is_validated():
    with pytest.raises(ValueError, match="refine_s"):
        LaCAMPlanner(5.0, refine_s=-1.0)
    assert LaCAMPlanner(5.0).refine_s is None   # default: no wall-clock cap of its own (work: refine_trials)
