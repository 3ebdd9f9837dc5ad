import math

import numpy as np
import pytest

from tsotan_dist.graphs import RobotGraph
from tsotan_dist.paths import DeadlockDetector, PlanningAgent, lower_bound, make_planner, run_windowed, validate_paths

from .helpers import agent, ascii_graph, movingai_map


def random_agents(grid, count, seed, goals_per_agent=2):
    graph = RobotGraph(grid)
    rng = np.random.default_rng(seed)
    free = grid.free_cells()
    chosen = rng.choice(len(free), size=count * (goals_per_agent + 1), replace=False)
    cells = [free[int(i)] for i in chosen]
    return [PlanningAgent(f"r{k}", graph, cells[k], tuple(cells[count + k * goals_per_agent:
                                                                 count + (k + 1) * goals_per_agent]), 0.3)
            for k in range(count)]


def test_goals_count_at_integer_timesteps_and_finished_agents_stay_plannable():
    graph = ascii_graph("""
......
......
""")
    agents = [agent("a", graph, (0, 0), (0, 0), (5, 0)), agent("b", graph, (5, 1), (0, 1)), agent("idle", graph, (2, 0))]
    result = run_windowed(agents, make_planner("pbs"), window=4, horizon=2)
    assert result.completed and validate_paths(agents, result.paths) == []
    assert result.makespan == max(lower_bound(a) for a in agents) == 5
    assert result.sum_of_costs == 10
    assert len(result.window_times_s) == 3


def test_horizon_must_not_exceed_window():
    graph = ascii_graph("...")
    with pytest.raises(ValueError):
        run_windowed([agent("a", graph, (0, 0), (2, 0))], make_planner("pbs"), window=3, horizon=4)


@pytest.mark.parametrize("name", ("cbs", "pbs"))
def test_movingai_random_32_32_20_with_20_agents(name):
    grid = movingai_map("random-32-32-20.map")
    agents = random_agents(grid, 20, seed=5)
    result = run_windowed(agents, make_planner(name, time_limit_s=math.inf), window=10, horizon=5,
                          deadlock=DeadlockDetector())
    assert result.completed
    assert validate_paths(agents, result.paths) == []
    assert result.makespan >= max(lower_bound(a) for a in agents)


def test_movingai_run_is_deterministic():
    grid = movingai_map("random-32-32-20.map")
    agents = random_agents(grid, 12, seed=9, goals_per_agent=3)
    runs = [run_windowed(agents, make_planner("pbs", rng=np.random.default_rng(1)), 10, 5) for _ in range(2)]
    assert runs[0].paths == runs[1].paths and runs[0].makespan == runs[1].makespan


@pytest.mark.parametrize("name", ("cbs", "pbs"))
def test_mixed_speeds_connectivities_and_radii_on_movingai(name):
    grid = movingai_map("random-32-32-20.map")
    graphs = {(c, s): RobotGraph(grid, c, s) for c in (4, 8) for s in (1, 2)}
    base = random_agents(grid, 16, seed=11)
    agents = [PlanningAgent(a.id, graphs[(4 if k % 2 else 8, 1 + (k // 2) % 2)], a.start, a.goals,
                            0.45 if k % 3 == 0 else 0.3) for k, a in enumerate(base)]
    # Random cells of a MovingAI map may lie in small islands; keep agents whose goals are reachable.
    agents = [a for a in agents if all(a.graph.moves_between(a.start, g) < float("inf") for g in a.goals)]
    assert len(agents) >= 12
    result = run_windowed(agents, make_planner(name, time_limit_s=math.inf, node_limit=500), window=10, horizon=5,
                          deadlock=DeadlockDetector(patience_windows=3))
    assert validate_paths(agents, result.paths, check_goals=result.completed) == []
    assert result.completed


def classic_cost(agent, path):
    """The timestep from which the agent stands on its last goal for good, its goals visited."""
    pending, first_done = list(agent.goals), None
    for t, cell in enumerate(path):
        while pending and pending[0] == cell:
            pending.pop(0)
        if not pending and first_done is None:
            first_done = t
    assert not pending and path[-1] == agent.goals[-1]
    last = len(path) - 1
    while last > first_done and path[last - 1] == agent.goals[-1]:
        last -= 1
    return last


@pytest.mark.parametrize("name", ("cbs", "pbs", "pibt"))
def test_an_agent_pushed_off_its_last_goal_comes_back_and_costs_count_its_last_arrival(name):
    graph = ascii_graph("""
.......
@@@.@@@
""")
    # "early" reaches its goal at t = 1, then must make way for "through" and come back.
    agents = [agent("early", graph, (2, 0), (3, 0)), agent("through", graph, (0, 0), (6, 0))]
    result = run_windowed(agents, make_planner(name, rng=np.random.default_rng(0)), window=10, horizon=5)
    assert result.completed and validate_paths(agents, result.paths) == []
    assert [path[-1] for path in result.paths] == [(3, 0), (6, 0)]
    costs = [classic_cost(a, p) for a, p in zip(agents, result.paths)]
    assert result.sum_of_costs == sum(costs) and result.makespan == max(costs)
    assert result.first_visit_sum_of_costs < result.sum_of_costs and costs[0] > 1
    assert (3, 1) in result.paths[0]


def test_run_stops_only_when_everyone_stands_on_its_last_goal():
    grid = movingai_map("random-32-32-20.map")
    agents = random_agents(grid, 40, seed=3, goals_per_agent=1)
    result = run_windowed(agents, make_planner("pbs", rng=np.random.default_rng(0)), 10, 5,
                          deadlock=DeadlockDetector())
    assert result.completed and validate_paths(agents, result.paths) == []
    assert all(path[-1] == a.goals[-1] for a, path in zip(agents, result.paths))
    costs = [classic_cost(a, p) for a, p in zip(agents, result.paths)]
    assert result.sum_of_costs == sum(costs) >= result.first_visit_sum_of_costs
    assert result.makespan == max(costs) == max(len(p) - 1 for p in result.paths)
