"""The state graphs of the flat core (`states`): cells, and cells x headings for motion "rotate";
LaCAM over headings: a single robot's path as short as a search over (cell, heading), crowds valid."""

import re
from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tsotan_dist.graphs import RobotGraph
from tsotan_dist.maps import GridMap
from tsotan_dist.paths import PlanningAgent
from tsotan_dist.paths.heading import HeadingDistances, HeadingGrid
from tsotan_dist.paths.lacam import LaCAMPlanner
from tsotan_dist.paths.states import FAR, CellStates, HeadingStates, state_graph
from tsotan_dist.paths.validator import validate_headings

from .helpers import ascii_graph

ROOM = ascii_graph("""
.....
.@.@.
.....
.@...
""")
AHEAD = ((1, 0), (0, 1), (-1, 0), (0, -1))


def test_cell_states_are_the_graphs_moves():
    states = CellStates(ROOM)
    width = ROOM.grid.width
    for s, cell in enumerate(states.cells.tolist()):
        here = (cell % width, cell // width)
        nbrs = {int(states.cells[t]) for t in states.nbr[s, :states.deg[s]]}
        assert nbrs == {y * width + x for x, y in ROOM.neighbors(here)}
    assert states.cell_of.tolist() == list(range(len(states.cells)))


def test_heading_states_follow_the_motion():
    states = HeadingStates(ROOM)
    grid = HeadingGrid(ROOM.mask.ravel(), ROOM.grid.height, ROOM.grid.width)
    for s in range(4 * len(states.cells)):
        cell, heading = int(states.cells[s // 4]), s % 4
        found = {(int(states.cells[t // 4]), int(t % 4)) for t in states.nbr[s, :states.deg[s]]}
        assert found == {(c, h) for action, c, h in grid.successors(cell, heading) if action != "W"}
        assert states.cell_of[s] == s // 4
    goal = (4, 3)
    row = states.rows([goal])[0]
    table = HeadingDistances(grid).table(goal[1] * ROOM.grid.width + goal[0])
    assert row.tolist() == [int(table[int(states.cells[s // 4]) * 4 + s % 4]) for s in range(row.size)]
    assert FAR not in row.tolist()             # the room is connected


def test_state_graph_is_cached_per_motion():
    assert state_graph(ROOM, "rotate") is state_graph(ROOM, "rotate")
    assert state_graph(ROOM) is not state_graph(ROOM, "rotate")
    with pytest.raises(ValueError, match="unknown motion"):
        state_graph(ROOM, "hover")


def bfs(grid, start, heading, goal):
    """Fewest actions to stand on goal (own search: forward in the heading, or a quarter turn)."""
    passable = grid.passable()
    seen, queue = {(start, heading)}, deque([(start, heading, 0)])
    while queue:
        cell, h, d = queue.popleft()
        if cell == goal:
            return d
        ahead = (cell[0] + AHEAD[h][0], cell[1] + AHEAD[h][1])
        for state in ((cell, (h + 1) % 4), (cell, (h + 3) % 4),
                      *([(ahead, h)] if grid.in_bounds(ahead) and passable[ahead[1], ahead[0]] else [])):
            if state not in seen:
                seen.add(state)
                queue.append((*state, d + 1))
    return None


def arrival(path, goal):
    t = len(path) - 1
    while t > 0 and path[t - 1] == goal:
        t -= 1
    return t


@settings(max_examples=25, deadline=None)
@given(st.integers(2, 6), st.integers(2, 6), st.data())
def test_single_robot_path_is_a_shortest_one(rows, cols, data):
    cells = data.draw(st.lists(st.booleans(), min_size=rows * cols, max_size=rows * cols))
    text = "\n".join("".join("." if cells[r * cols + c] else "@" for c in range(cols)) for r in range(rows))
    grid = GridMap.from_ascii(text)
    free = [(c, r) for r in range(rows) for c in range(cols) if cells[r * cols + c]]
    if len(free) < 2:
        return
    start, goal = data.draw(st.sampled_from(free)), data.draw(st.sampled_from(free))
    heading = data.draw(st.integers(0, 3))
    best = bfs(grid, start, heading, goal)
    if best is None or start == goal:
        return
    agent = PlanningAgent("a", RobotGraph(grid), start, (goal,), 0.3, heading)
    planner = LaCAMPlanner(time_limit_s=30.0)
    paths = planner.plan([agent], 1)
    assert planner.last_method == "lacam"
    assert validate_headings([agent], paths, planner.last_headings, [heading]) == []
    assert arrival(paths[0], goal) == best


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_crowd_with_headings_is_valid(seed):
    rng = np.random.default_rng(seed)
    free = [(x, y) for y in range(4) for x in range(5) if ROOM.is_traversable((x, y))]
    picks = rng.choice(len(free), size=8, replace=False)
    agents = [PlanningAgent(f"r{k}", ROOM, free[int(picks[k])], (free[int(picks[4 + k])],), 0.3, int(rng.integers(4)))
              for k in range(4)]
    planner = LaCAMPlanner(time_limit_s=30.0, rng=np.random.default_rng(seed))
    paths = planner.plan(agents, 4)
    assert planner.last_method == "lacam"
    assert validate_headings(agents, paths, planner.last_headings, [a.heading for a in agents]) == []
    assert [path[-1] for path in paths] == [a.goals[0] for a in agents]


def test_rotate_needs_every_heading():
    agents = [PlanningAgent("a", ROOM, (0, 0), ((4, 0),), 0.3, 0), PlanningAgent("b", ROOM, (0, 2), ((4, 2),), 0.3)]
    with pytest.raises(ValueError, match="heading for every agent"):
        LaCAMPlanner().plan(agents, 2)
    with pytest.raises(ValueError, match="heading must be"):
        PlanningAgent("c", ROOM, (0, 0), (), 0.3, 4)


def test_planners_without_headings_refuse_rotate_robots_and_auto_picks_lacam():
    from tsotan_dist.paths import make_planner
    agents = [PlanningAgent("a", ROOM, (0, 0), ((4, 0),), 0.3, 0), PlanningAgent("b", ROOM, (0, 2), ((4, 2),), 0.3, 2)]
    for name in ("pbs", "cbs", "pibt", "lacam+pbs"):
        with pytest.raises(ValueError, match=re.escape(f"planner '{name}' does not plan headings")):
            make_planner(name, time_limit_s=1.0).plan(agents, 3)
    auto = make_planner("auto", time_limit_s=5.0)
    paths = auto.plan(agents, 3)
    assert auto.name == "lacam"
    assert validate_headings(agents, paths, auto.chosen.last_headings, [0, 2]) == []


def test_windowed_run_executes_headings():
    from tsotan_dist.paths import run_windowed
    agents = [PlanningAgent("a", ROOM, (0, 0), ((4, 3), (0, 2)), 0.3, 2),
              PlanningAgent("b", ROOM, (4, 3), ((0, 0),), 0.3, 1)]
    result = run_windowed(agents, LaCAMPlanner(time_limit_s=30.0), window=6, horizon=3)
    assert result.completed
    assert validate_headings(agents, result.paths, result.headings, [2, 1]) == []
    assert [len(h) for h in result.headings] == [len(p) for p in result.paths]
