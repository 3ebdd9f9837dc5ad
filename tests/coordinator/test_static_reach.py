"""coordinator/service.py's StaticReach: the cells some robot reaches from its start, decided once at
start, answer exactly as a shortest path from each robot's start on its own graph would."""

import math
from types import SimpleNamespace

from coordinator.service import StaticReach
from tsotan_dist.graphs import RobotGraph, RobotSpec
from tsotan_dist.maps import GridMap

ROWS = ("..@....",
        "..@.SS.",
        "@@@.S@.",
        "...WS@.",
        ".@@@@@.",
        "W......")


def test_a_cell_is_reachable_when_some_robots_own_graph_leads_there_from_its_start():
    grid = GridMap(ROWS)
    robots = [RobotSpec("walled", (0, 0)), RobotSpec("walker", (3, 0)), RobotSpec("second", (6, 5)),
              RobotSpec("wader", (0, 3), terrain=frozenset("W"), connectivity=8)]
    reach = StaticReach(SimpleNamespace(grid=grid, robots=robots))
    expected = {(x, y) for x in range(grid.width) for y in range(grid.height)
                if any(RobotGraph.for_robot(grid, robot).is_traversable((x, y)) and
                       math.isfinite(RobotGraph.for_robot(grid, robot).moves_between(robot.start, (x, y)))
                       for robot in robots)}
    got = {(x, y) for x in range(grid.width) for y in range(grid.height) if reach((x, y))}
    assert got == expected
    assert (0, 5) in got and (3, 3) in got     # water, only for the wader (8-connected, past the wall's corner)
    assert (4, 1) not in got and (1, 1) in got  # swamp: nobody's; the walled corner: its own robot's
    assert not reach((-1, 0)) and not reach((7, 0)) and not reach((0, 6))
