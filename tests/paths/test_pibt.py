import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tsotan_dist.graphs import RobotGraph
from tsotan_dist.maps import GridMap
from tsotan_dist.paths import (CBSPlanner, PBSPlanner, PIBTPlanner, UnreachableGoal, make_planner, run_windowed,
                               validate_paths)
from tsotan_dist.paths.pibt import Crowd, PIBTStep, initial_priorities, pibt_step

from .helpers import agent, ascii_graph, crowd_on, movingai_map


def simulate(agents, steps, seed):
    crowd = Crowd(agents)
    here = [crowd.tables[i].index(a.start) for i, a in enumerate(agents)]
    visited = [crowd.advance(i, 0, c) for i, c in enumerate(here)]
    fractions = initial_priorities(crowd, here)
    priority = list(fractions)
    rng = np.random.default_rng(seed)
    cells = [[a.start] for a in agents]
    for _ in range(steps):
        here, visited, priority = pibt_step(crowd, here, visited, priority, fractions, rng)
        for i, c in enumerate(here):
            cells[i].append(crowd.tables[i].cell(c))
    return cells


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), count=st.integers(2, 30), radius=st.sampled_from([0.3, 0.4, 0.45, 0.5]))
def test_every_step_is_collision_free_for_mixed_robots(seed, count, radius):
    rng = np.random.default_rng(seed)
    grid = GridMap(tuple("".join("@" if rng.random() < 0.15 else "." for _ in range(9)) for _ in range(8)))
    graphs = [RobotGraph(grid, 4, 1), RobotGraph(grid, 8, 1), RobotGraph(grid, 4, 2)]
    agents = crowd_on(grid, count, rng, graphs, [0.3, radius])
    paths = simulate(agents, 8, seed)
    assert validate_paths(agents, paths, check_goals=False) == []


def test_dense_movingai_crowd_keeps_moving_without_collisions():
    grid = movingai_map("random-32-32-20.map")
    graph = RobotGraph(grid)
    agents = crowd_on(grid, 200, np.random.default_rng(4), [graph], [0.3])
    assert len(agents) == 200
    paths = simulate(agents, 30, seed=1)
    assert validate_paths(agents, paths, check_goals=False) == []
    # 24 % of the free cells are occupied, yet nearly everyone moves in the first step.
    assert sum(path[1] != path[0] for path in paths) >= 150


def test_priority_inheritance_pushes_a_line_of_parked_robots_out_of_the_way():
    graph = ascii_graph("............")
    runner = agent("runner", graph, (0, 0), (7, 0))
    parked = [agent(f"p{x}", graph, (x, 0)) for x in (2, 3, 4)]
    paths = PIBTPlanner(np.random.default_rng(0)).plan([runner, *parked], window=10)
    assert validate_paths([runner, *parked], paths, upto=10) == []
    # The runner never waits: the parked robots are pushed ahead of it, one step at a time.
    assert [cell[0] for cell in paths[0][:8]] == list(range(8))
    assert [path[7][0] for path in paths[1:]] == [8, 9, 10]


def test_a_head_on_swap_in_open_space_completes():
    graph = ascii_graph("""
.....
.....
.....
""")
    agents = [agent("a", graph, (0, 1), (4, 1)), agent("b", graph, (4, 1), (0, 1))]
    result = run_windowed(agents, make_planner("pibt", rng=np.random.default_rng(2)), window=10, horizon=5)
    assert result.completed and validate_paths(agents, result.paths) == []
    # PIBT is greedy: the lower-priority robot backs off before it sidesteps (CBS needs 6).
    assert 6 <= result.makespan <= 10


def test_forced_moves_are_honoured_or_refused():
    graph = ascii_graph("""
...
...
""")
    agents = [agent("a", graph, (0, 0), (2, 0)), agent("b", graph, (1, 0), (1, 1))]
    crowd = Crowd(agents)
    here = [0, 1]
    # a forced onto b's cell: b must move out of the way.
    moves = PIBTStep(crowd, here, [0, 0], np.random.default_rng(0)).run([0, 1], forced={0: 1})
    assert moves[0].dest == 1 and moves[1].dest not in (0, 1)
    # Both forced onto the same cell: impossible.
    assert PIBTStep(crowd, here, [0, 0], np.random.default_rng(0)).run([0, 1], forced={0: 1, 1: 1}) is None


def test_chains_fall_back_to_pibt_instead_of_waiting():
    graph = ascii_graph("""
.......
@@@.@@@
""")
    agents = [agent("a", graph, (0, 0), (6, 0)), agent("b", graph, (6, 0), (0, 0))]
    for planner in (CBSPlanner(time_limit_s=0.0), PBSPlanner(time_limit_s=0.0)):
        paths = planner.plan(agents, 10)
        assert planner.last_method in ("prioritized", "pibt") and "wait" not in planner.counts
        assert validate_paths(agents, paths, upto=10) == []


def test_same_seed_same_paths():
    grid = movingai_map("random-32-32-20.map")
    agents = crowd_on(grid, 60, np.random.default_rng(7), [RobotGraph(grid)], [0.3])
    runs = [run_windowed(agents, PIBTPlanner(np.random.default_rng(5)), 10, 5, max_timesteps=60).paths
            for _ in range(2)]
    assert runs[0] == runs[1]
    assert validate_paths(agents, runs[0], check_goals=False) == []


@pytest.mark.parametrize("name", ("pibt", "lacam", "lacam+pbs"))
def test_an_unreachable_goal_is_refused_like_the_other_planners_do(name):
    graph = ascii_graph("..@..")
    with pytest.raises(UnreachableGoal):
        make_planner(name).plan([agent("a", graph, (0, 0), (4, 0))], 4)
