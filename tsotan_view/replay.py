"""A finished mission (a ``tsotan.result/1`` file) as the frames the live page shows, one per timestep.

The result keeps where each robot was at every timestep, when each task was
released, assigned and done, when robots failed or deadlocked, and the
bounds at each replanning check; it keeps no plans, so a replayed robot's
"plan" is the path it actually took over the next planning window. A result
without ``gamma`` (written before it was recorded) is drawn with the default
γ. Deadlocked means: from its ``deadlock`` event until the robot moves again.
"""

from __future__ import annotations

from tsotan_dist.config import TsotanParams
from tsotan_dist.keys import is_chunk
from tsotan_dist.protocol import MissionInfo
from tsotan_dist.render import Mission, RobotTrack

from .model import history_point, info_json, robot_json, task_json

REPLAY_NAME = "replay"


def _deadlocks(result: dict) -> dict[str, list[int]]:
    """Per robot, the timesteps at which it was found deadlocked."""
    found: dict[str, list[int]] = {}
    for event in result.get("events") or []:
        if isinstance(event, dict) and event.get("type") == "deadlock" and isinstance(event.get("t"), int):
            found.setdefault(str(event.get("robot")), []).append(event["t"])
    return found


def _deadlocked(robot: RobotTrack, since: list[int], t: int) -> bool:
    for start in since:
        if start <= t and all(robot.cell_at(s) == robot.cell_at(start) for s in range(start, t + 1)):
            return True
    return False


def _path_ahead(robot: RobotTrack, t: int, window: int) -> list:
    cells = [robot.cell_at(s) for s in range(t, t + window + 1)]
    while len(cells) > 1 and cells[-1] == cells[-2]:
        cells.pop()
    return cells if len(cells) > 1 else []


def replay_document(result: dict) -> dict:
    """``{"info", "frames", "history"}``: the page's replay of `result` (`RenderError` if it cannot be read)."""
    mission = Mission.from_result(result)
    defaults = TsotanParams()
    name = result.get("mission")
    gamma = result.get("gamma", defaults.gamma)
    info = MissionInfo(name if is_chunk(name) else REPLAY_NAME, mission.grid.rows, gamma, mission.method or "tsotan",
                       defaults.planning_window, defaults.execution_horizon)
    deadlocks = _deadlocks(result)
    frames = []
    for t in range(mission.horizon + 1):
        task_states = [(task, *task.state_at(t)) for task in mission.tasks if task.cell is not None]
        busy = {robot for _, state, robot in task_states if state == "assigned"}
        robots, occupied = [], set()
        for robot in mission.robots:
            cell = robot.cell_at(t)
            if robot.has_failed(t):
                state = "failed"
            elif _deadlocked(robot, deadlocks.get(robot.id, []), t):
                state = "deadlocked"
            else:
                state = "moving" if robot.id in busy else "parked"
            if state in ("failed", "deadlocked"):
                occupied.add(cell)
            plan = [] if state == "failed" else _path_ahead(robot, t, info.planning_window)
            robots.append(robot_json(robot.id, cell, robot.radius, state, plan))
        tasks = [task_json(task.id, task.cell, state, robot, task.errands, task.reached_by(t))
                 for task, state, robot in task_states if state != "hidden"]
        frames.append({"t": t, "over": None, "robots": robots, "tasks": tasks,
                       "occupied": [list(c) for c in sorted(occupied)], "status": None})
    if frames and result.get("completed") is not False:
        frames[-1]["over"] = "mission over"
    history = [history_point(b["t"], b.get("assignment_makespan"), b.get("omega"))
               for b in result.get("bounds") or [] if isinstance(b, dict) and isinstance(b.get("t"), int)]
    return {"info": info_json(info, "replay"), "frames": frames, "history": history}
