import math

import numpy as np
import pytest

from tsotan_dist.graphs import RobotGraph
from tsotan_dist.paths import LaCAMPlanner, PlanningAgent, lower_bound, make_planner, run_windowed, validate_paths
from tsotan_dist.paths.lacam import lacam_search
from tsotan_dist.paths.pibt import Crowd

from .helpers import agent, ascii_graph, crowd_on, movingai_map


def solve(agents, seed=0):
    crowd = Crowd(agents)
    starts = [crowd.tables[i].index(a.start) for i, a in enumerate(agents)]
    found = lacam_search(crowd, starts, np.random.default_rng(seed), math.inf, 10**6)   # a node limit, no wall clock
    if found is None:
        return None
    return [[crowd.tables[i].cell(c[i]) for c in found] for i in range(len(agents))]


def test_dead_end_reordering_through_a_side_pocket():
    graph = ascii_graph("""
@@@@.@@@@
.........
""")
    # "deep" must get past "shallow" to the far end of the row; both end where the other starts, and the
    # only way to reorder is the side pocket at (4, 0). (Windowed PIBT alone livelocks here for 300 steps.)
    agents = [agent("shallow", graph, (1, 1), (8, 1)), agent("deep", graph, (7, 1), (0, 1)),
              agent("parked", graph, (3, 1))]
    paths = solve(agents)
    assert paths is not None
    assert validate_paths(agents, paths) == []
    assert [p[-1] for p in paths] == [(8, 1), (0, 1), (3, 1)]


def test_unsolvable_swap_is_exhausted_and_the_planner_falls_back_to_pibt():
    graph = ascii_graph("....")
    agents = [agent("a", graph, (0, 0), (3, 0)), agent("b", graph, (3, 0), (0, 0))]
    assert solve(agents) is None   # the whole configuration space is explored well within the budget
    planner = LaCAMPlanner(time_limit_s=math.inf)
    paths = planner.plan(agents, 6)
    assert planner.last_method == "pibt"
    assert validate_paths(agents, paths, upto=6) == []


def test_windowed_run_follows_the_one_shot_solution_to_the_classic_goal():
    grid = movingai_map("random-32-32-20.map")
    agents = crowd_on(grid, 150, np.random.default_rng(2), [RobotGraph(grid)], [0.3])
    planner = make_planner("lacam", time_limit_s=math.inf, rng=np.random.default_rng(1))
    result = run_windowed(agents, planner, window=10, horizon=5)
    assert result.completed and validate_paths(agents, result.paths) == []
    assert set(result.methods) == {"lacam"}   # one search, its continuation reused every window
    assert all(path[-1] == a.goals[-1] for a, path in zip(agents, result.paths))
    assert result.makespan >= max(lower_bound(a) for a in agents)


def test_mixed_robots_and_goal_sequences_reach_their_last_goals():
    grid = movingai_map("random-32-32-20.map")
    graphs = [RobotGraph(grid, 4, 1), RobotGraph(grid, 8, 1), RobotGraph(grid, 4, 2)]
    rng = np.random.default_rng(6)
    base = crowd_on(grid, 40, rng, graphs, [0.3, 0.45])
    free = grid.free_cells()
    finals = {a.goals[-1] for a in base}
    agents = []
    for a in base:
        extra = free[int(rng.integers(len(free)))]
        # Last goals stay distinct: two robots cannot both end on one cell.
        if extra not in finals and a.graph.moves_between(a.goals[-1], extra) < float("inf"):
            finals.discard(a.goals[-1])
            finals.add(extra)
            a = PlanningAgent(a.id, a.graph, a.start, a.goals + (extra,), a.radius)
        agents.append(a)
    paths = solve(agents, seed=3)
    assert paths is not None and validate_paths(agents, paths) == []


@pytest.mark.parametrize("seed", (0, 4))
def test_same_seed_same_solution(seed):
    grid = movingai_map("random-32-32-20.map")
    agents = crowd_on(grid, 80, np.random.default_rng(seed), [RobotGraph(grid)], [0.3])
    first, second = solve(agents, seed), solve(agents, seed)
    assert first == second and first is not None
    assert validate_paths(agents, first) == []


def test_a_robot_parked_on_another_robots_goal_is_moved_away_for_good():
    graph = ascii_graph("""
.....
.....
""")
    agents = [agent("worker", graph, (0, 0), (2, 0)), agent("parked", graph, (2, 0))]
    paths = solve(agents)
    assert paths is not None and validate_paths(agents, paths) == []
    assert paths[0][-1] == (2, 0) and paths[1][-1] != (2, 0)
