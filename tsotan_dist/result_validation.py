"""A finished mission's result, checked by the independent path validator.

Every robot's executed path is checked against its own motion model and
radius (continuous-space collisions included), with the tasks it completed,
in completion order, as its goals. A failed robot's path ends where it failed;
a live robot waits at its last cell until the longest path ends.
"""

from __future__ import annotations

from .graphs import RobotGraph
from .maps import GridMap
from .paths import PlanningAgent, Violation, validate_paths


def executed_path_violations(result: dict) -> list[Violation]:
    """Every violation in `result`'s executed paths (an empty list: the mission was safe)."""
    grid = GridMap(tuple(result["map"]["rows"]))
    horizon = max(len(r["path"]) for r in result["robots"])
    agents, paths = [], []
    for robot in result["robots"]:
        done = sorted((t for t in result["tasks"] if t.get("completed_by") == robot["id"]),
                      key=lambda t: t["completed_at"])
        graph = RobotGraph(grid, robot["connectivity"], robot["speed"])
        agents.append(PlanningAgent(robot["id"], graph, tuple(robot["path"][0]),
                                    tuple(tuple(t["cell"]) for t in done), robot["radius"]))
        path = [tuple(c) for c in robot["path"]]
        paths.append(path if robot["failed_at"] is not None else path + [path[-1]] * (horizon - len(path)))
    return validate_paths(agents, paths)
