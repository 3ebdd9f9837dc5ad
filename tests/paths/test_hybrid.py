import math

import numpy as np

from tsotan_dist.paths import hybrid, make_planner, run_windowed, validate_paths
from tsotan_dist.paths.hybrid import LaCAMPBSPlanner

from .helpers import agent, ascii_graph


def test_pbs_plans_the_windows_it_can():
    graph = ascii_graph("""
.....
.....
.....
""")
    agents = [agent("a", graph, (0, 1), (4, 1)), agent("b", graph, (4, 1), (0, 1))]
    result = run_windowed(agents, make_planner("lacam+pbs", rng=np.random.default_rng(0)), window=10, horizon=5)
    assert result.completed and validate_paths(agents, result.paths) == []
    assert set(result.methods) == {"pbs"} and result.makespan == 6


def test_where_pbs_fails_the_lacam_solution_is_followed_and_pbs_backs_off(monkeypatch):
    attempts = []
    search = hybrid.priority_search

    def recorded(*args, **kwargs):
        found = search(*args, **kwargs)
        attempts.append(found is not None)
        return found

    monkeypatch.setattr(hybrid, "priority_search", recorded)
    graph = ascii_graph("""
.......
@@@.@@@
""")
    # PBS is incomplete on this corridor swap (see test_planners); LaCAM solves it.
    agents = [agent("a", graph, (0, 0), (6, 0)), agent("b", graph, (6, 0), (0, 0))]
    planner = LaCAMPBSPlanner(time_limit_s=math.inf, rng=np.random.default_rng(0), lacam_time_limit_s=math.inf)
    result = run_windowed(agents, planner, window=4, horizon=2)
    assert result.completed and validate_paths(agents, result.paths) == []
    assert result.methods["lacam"] >= 1 and result.methods["pbs"] == sum(attempts)
    # Each failure makes PBS sit out the next window (one failure here: one window without an attempt).
    failures = attempts.count(False)
    assert failures >= 1 and len(attempts) == len(result.window_times_s) - failures


def test_pbs_windows_that_make_no_progress_hand_over_to_lacam(monkeypatch):
    graph = ascii_graph("""
.....
.....
""")
    agents = [agent("a", graph, (0, 0), (4, 1)), agent("b", graph, (4, 1), (0, 0))]

    def standing_still(agents, window, deadline, node_limit):
        return [[a.start] * (window + 1) for a in agents]   # collision-free, and no progress at all

    monkeypatch.setattr(hybrid, "priority_search", standing_still)
    result = run_windowed(agents, LaCAMPBSPlanner(rng=np.random.default_rng(0)), window=4, horizon=2,
                          max_timesteps=100)
    assert result.completed and validate_paths(agents, result.paths) == []
    # One idle PBS window (the first), then its lack of progress benches PBS and LaCAM finishes.
    assert result.methods["pbs"] == 1 and result.methods["lacam"] >= 1


def test_goals_added_between_windows_do_not_count_as_a_stall(monkeypatch):
    graph = ascii_graph("""
.....
.....
""")

    def standing_still(agents, window, deadline, node_limit):
        return [[a.start] * (window + 1) for a in agents]

    monkeypatch.setattr(hybrid, "priority_search", standing_still)
    planner = LaCAMPBSPlanner(rng=np.random.default_rng(0))
    planner.plan([agent("a", graph, (0, 0), (4, 1))], 4)
    # A mission assigned robot a another task meanwhile: more work is not a stall of PBS.
    planner.plan([agent("a", graph, (0, 0), (4, 1), (4, 0))], 4)
    assert planner.last_method == "pbs"
    planner.plan([agent("a", graph, (0, 0), (4, 1), (4, 0))], 4)
    assert planner.last_method == "lacam"
