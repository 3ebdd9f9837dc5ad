"""A finished mission's result, checked by the independent path validator.

Every robot's executed path is checked against its own motion model and
radius (continuous-space collisions included), with the tasks it completed,
in completion order, as its goals (a task of several errands: each of its
errands, in order). A failed robot's path ends where it failed; a live robot
waits at its last cell until the longest path ends.

A task of several errands counts as done only when one robot reached its
errands in order: the robot that completed it must stand on each errand at
the timestep the result says it reached it, those timesteps in order, the
last one the completion (a `goal_order` violation otherwise).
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
        # The robot's goals are its completed tasks' errands in the order it reached them: by
        # task completion alone, a one-errand task done at the cell where another task's last
        # errand was reached in the same step could sort before that task's earlier errands.
        # Ties (a fast robot reaching two errands in one step) go by task completion, then errand order.
        reached = sorted((time, t["completed_at"], k, cell) for t in result["tasks"]
                         if t.get("completed_by") == robot["id"] for k, (time, cell) in enumerate(_reached_errands(t)))
        graph = RobotGraph(grid, robot["connectivity"], robot["speed"])
        agents.append(PlanningAgent(robot["id"], graph, tuple(robot["path"][0]),
                                    tuple(entry[-1] for entry in reached), robot["radius"]))
        path = [tuple(c) for c in robot["path"]]
        paths.append(path if robot["failed_at"] is not None else path + [path[-1]] * (horizon - len(path)))
    paths_by_id = {robot["id"]: [tuple(c) for c in robot["path"]] for robot in result["robots"]}
    return validate_paths(agents, paths) + _errand_violations(result["tasks"], paths_by_id)


def _reached_errands(task: dict) -> list[tuple[int, tuple[int, int]]]:
    """(time reached, cell) of a completed task's errands; an errand with no time counts at the task's
    completion (`_errand_violations` reports it)."""
    if "errands" in task:
        return [(task["completed_at"] if errand["reached_at"] is None else errand["reached_at"], tuple(errand["cell"]))
                for errand in task["errands"]]
    return [(task["completed_at"], tuple(task["cell"]))]


def _errand_violations(tasks: list[dict], paths: dict[str, list[tuple[int, int]]]) -> list[Violation]:
    """Completed tasks of several errands whose errands the completing robot did not reach in order."""
    found = []
    for task in tasks:
        if task.get("status") != "completed" or "errands" not in task:
            continue
        robot, errands = task["completed_by"], task["errands"]
        times = [errand["reached_at"] for errand in errands]
        path = paths.get(robot, [])
        why = None
        if any(t is None for t in times) or times != sorted(times) or times[-1] != task["completed_at"]:
            why = f"errand times {times} are not in order up to its completion at t={task['completed_at']}"
        else:
            for k, (errand, t) in enumerate(zip(errands, times)):
                at = path[min(t, len(path) - 1)] if path else None
                if at != tuple(errand["cell"]):
                    why = f"errand {k + 1} {errand['cell']} said reached at t={t}, but {robot} was at {list(at or ())}"
                    break
        if why is not None:
            found.append(Violation("goal_order", (robot,), task["completed_at"], f"task {task['id']}: {why}"))
    return found
