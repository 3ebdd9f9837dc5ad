import math
import time

import numpy as np
import pytest

from tsotan_dist.paths import CBSPlanner, PBSPlanner, lower_bound, make_planner, run_windowed, validate_paths
from tsotan_dist.paths.lowlevel import MoveConstraints, plan_single

from .helpers import agent, ascii_graph

PLANNERS = ("cbs", "pbs")


def plan_and_check(name, agents, window=10, method=None):
    planner = make_planner(name, time_limit_s=math.inf)      # node limits only: no verdict on wall-clock
    paths = planner.plan(agents, window)
    assert validate_paths(agents, paths, upto=window) == []
    assert validate_paths(agents, paths, check_goals=True, upto=0) == []
    assert all(len(path) >= window + 1 for path in paths)
    assert planner.last_method == (method or name)
    return paths


def arrival(path, goal):
    return min(t for t, cell in enumerate(path) if all(c == goal for c in path[t:]))


@pytest.mark.parametrize("name", PLANNERS)
def test_corridor_swap_uses_the_side_pocket(name):
    graph = ascii_graph("""
.......
@@@.@@@
""")
    agents = [agent("a", graph, (0, 0), (6, 0)), agent("b", graph, (6, 0), (0, 0))]
    # PBS is incomplete here: whichever robot goes first blocks the other's way to the pocket,
    # so PBS hands over to CBS.
    paths = plan_and_check(name, agents, window=12, method="cbs")
    assert any((3, 1) in path for path in paths)
    result = run_windowed(agents, make_planner(name), window=10, horizon=5)
    assert result.completed and validate_paths(agents, result.paths) == []
    assert result.makespan == 8   # one robot waits in the pocket: 6 moves + 2 extra


@pytest.mark.parametrize("name", PLANNERS)
def test_head_on_in_open_space(name):
    graph = ascii_graph("""
.....
.....
.....
""")
    agents = [agent("a", graph, (0, 1), (4, 1)), agent("b", graph, (4, 1), (0, 1))]
    paths = plan_and_check(name, agents)
    # One robot sidesteps: 4 + 6 moves (CBS is optimal; PBS happens to be here too).
    assert sum(arrival(p, a.goals[-1]) for p, a in zip(paths, agents)) == 10


@pytest.mark.parametrize("name", PLANNERS)
def test_crossing_at_a_junction(name):
    graph = ascii_graph("""
@@.@@
@@.@@
.....
@@.@@
@@.@@
""")
    agents = [agent("a", graph, (0, 2), (4, 2)), agent("b", graph, (2, 0), (2, 4))]
    paths = plan_and_check(name, agents)
    assert sorted(arrival(p, a.goals[-1]) for p, a in zip(paths, agents)) == [4, 5]


@pytest.mark.parametrize("name", PLANNERS)
def test_right_angle_following_with_radius_04_costs_a_wait(name):
    graph = ascii_graph("""
...
@.@
@.@
""")
    for radius, a_arrives in ((0.3, 2), (0.4, 3)):
        agents = [agent("a", graph, (0, 0), (1, 1), radius=radius), agent("b", graph, (1, 0), (1, 2), radius=radius)]
        paths = plan_and_check(name, agents)
        assert arrival(paths[0], (1, 1)) == a_arrives and arrival(paths[1], (1, 2)) == 2


@pytest.mark.parametrize("name", PLANNERS)
def test_speed_two_robot_crosses_a_slow_one(name):
    text = """
@@@.@@@
.......
@@@.@@@
"""
    fast, slow = ascii_graph(text, speed=2), ascii_graph(text)
    agents = [agent("fast", fast, (0, 1), (6, 1)), agent("slow", slow, (3, 0), (3, 2))]
    paths = plan_and_check(name, agents)
    assert arrival(paths[0], (6, 1)) <= 4 and arrival(paths[1], (3, 2)) <= 3
    assert lower_bound(agents[0]) == 3


@pytest.mark.parametrize("name", PLANNERS)
def test_diagonal_crossing_on_8_connected_grid(name):
    graph = ascii_graph("""
..
..
""", connectivity=8)
    # Alone, both would take the diagonal and cross at the centre of the square.
    agents = [agent("a", graph, (0, 0), (1, 1)), agent("b", graph, (1, 0), (0, 1))]
    independent = [plan_single(a, 10).cells for a in agents]
    crossing = validate_paths(agents, independent)
    assert [(v.kind, v.t) for v in crossing] == [("collision", 0)]
    paths = plan_and_check(name, agents)
    assert sum(arrival(p, a.goals[-1]) for p, a in zip(paths, agents)) == 3


@pytest.mark.parametrize("name", PLANNERS)
def test_parked_agent_steps_aside_and_comes_back(name):
    graph = ascii_graph("""
.....
@@.@@
""")
    agents = [agent("a", graph, (0, 0), (4, 0)), agent("parked", graph, (2, 0))]
    paths = plan_and_check(name, agents)
    assert (2, 1) in paths[1] and paths[1][-1] == (2, 0)
    assert arrival(paths[0], (4, 0)) == 4


def test_low_level_is_exact_without_restrictions_and_visits_goals_in_order():
    graph = ascii_graph("""
......
.@@@@.
......
""")
    a = agent("a", graph, (0, 0), (5, 2), (0, 2), (5, 0))
    found = plan_single(a, 10)
    assert found.cost == lower_bound(a) == 7 + 5 + 7
    assert validate_paths([a], [found.cells]) == []
    stay = plan_single(agent("p", graph, (3, 0)), 10)
    assert stay.cost == 0 and set(stay.cells) == {(3, 0)}


def test_cell_constraint_moves_a_finished_agent_off_its_goal_and_back():
    graph = ascii_graph("""
...
...
""")
    a = agent("a", graph, (0, 0), (1, 0))
    index = graph.grid.width * 0 + 1
    found = plan_single(a, 6, MoveConstraints(cells={4: frozenset({index})}))
    assert found.cells[4] != (1, 0) and found.cells[-1] == (1, 0) and found.cost == 5


def test_low_level_stops_at_max_cost():
    graph = ascii_graph("""
...
...
""")
    a = agent("a", graph, (0, 0), (1, 0))
    # Kept off its goal at t = 4, the agent's best path costs 5: no path costs at most 4.
    constraints = MoveConstraints(cells={4: frozenset({1})})
    assert plan_single(a, 6, constraints, max_cost=4) is None
    found = plan_single(a, 6, constraints, max_cost=5)
    assert found.cost == 5 and validate_paths([a], [found.cells]) == []


@pytest.mark.parametrize("planner", [CBSPlanner(time_limit_s=0.0), PBSPlanner(time_limit_s=0.0)])
def test_out_of_budget_falls_back_without_raising(planner):
    graph = ascii_graph("""
.......
@@@.@@@
""")
    agents = [agent("a", graph, (0, 0), (6, 0)), agent("b", graph, (6, 0), (0, 0))]
    paths = planner.plan(agents, 10)
    assert planner.last_method in ("prioritized", "pibt")
    assert validate_paths(agents, paths, upto=10) == []


@pytest.mark.parametrize("name", PLANNERS)
def test_same_input_same_output(name):
    graph = ascii_graph("""
........
.@@..@@.
........
.@@..@@.
........
""")
    agents = [agent("a", graph, (0, 0), (7, 4), (0, 2)), agent("b", graph, (7, 4), (0, 0)),
              agent("c", graph, (0, 4), (7, 0)), agent("d", graph, (7, 0), (0, 4)), agent("e", graph, (3, 2))]
    runs = [run_windowed(agents, make_planner(name, rng=np.random.default_rng(3)), 10, 5).paths for _ in range(2)]
    assert runs[0] == runs[1]
    assert validate_paths(agents, runs[0]) == []


def test_a_search_that_runs_out_of_time_sits_out_the_next_windows(monkeypatch):
    from tsotan_dist.paths import cbs, planner as chain

    # The chain's clock jumps to the deadline when the stand-in search gives up: it ran out of time without
    # spending any, and PBS after it gets a budget no busy machine exhausts (a verdict free of load).
    skipped = {"s": 0.0}

    class Clock:
        @staticmethod
        def perf_counter() -> float:
            return time.perf_counter() + skipped["s"]

    monkeypatch.setattr(chain, "time", Clock)

    graph = ascii_graph("""
.....
.....
""")
    agents = [agent("a", graph, (0, 0), (4, 1)), agent("b", graph, (4, 1), (0, 0))]
    calls = []

    def out_of_time(agents, window, deadline, node_limit):
        calls.append(len(calls))
        skipped["s"] = deadline - time.perf_counter()
        return None

    monkeypatch.setattr(cbs, "conflict_search", out_of_time)
    planner = CBSPlanner(time_limit_s=60.0)
    for _ in range(7):
        paths = planner.plan(agents, 6)
        assert planner.last_method == "pbs" and validate_paths(agents, paths, upto=6) == []
    # Tried in windows 1, 3 and 6: after each timeout it sits out 1, then 2 windows (then 4).
    assert len(calls) == 3
