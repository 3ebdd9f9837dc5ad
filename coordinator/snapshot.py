"""The mission as the coordinator holds it after one timestep, as a `MissionSnapshot` (the reply on
``snapshot``, tsotan_dist/transport/snapshots.py): what a display joining late applies first.

Robot states are the coordinator's own, so a late page never guesses them:
``failed`` (not alive for the mission), ``deadlocked`` (parked as an obstacle
after a deadlock), ``moving`` (tasks on its route), ``parked`` (none).
Task states are the page's names: ``done`` for completed.
"""

from __future__ import annotations

from typing import Sequence

from tsotan_dist.policy import TsotanPolicy
from tsotan_dist.protocol import MissionSnapshot, MissionStatus, SnapshotRobot, SnapshotTask
from tsotan_dist.runner import progress_snapshot

TASK_STATE = {"pending": "pending", "assigned": "assigned", "completed": "done", "rejected": "rejected",
              "cancelled": "cancelled"}


def robot_state(policy: TsotanPolicy, robot) -> str:
    if not robot.alive:
        return "failed"
    if robot.parked_until > policy.window_start:
        return "deadlocked"
    return "moving" if robot.route else "parked"


def mission_snapshot(policy: TsotanPolicy, t: int, history: Sequence[tuple[int, float, float]],
                     notice: str | None = None) -> MissionSnapshot:
    counts = progress_snapshot(policy, t)
    status = MissionStatus(t, counts["done"], counts["pending"], counts["rejected"], counts["J"], counts["omega"],
                           len(policy.live_robots()), notice)
    robots = [SnapshotRobot(robot.id, robot.cell, robot_state(policy, robot), tuple(robot.route), robot.failed_at,
                            robot.plan_t if robot.alive else 0, tuple(robot.plan) if robot.alive else ())
              for robot in policy.robots.values()]
    tasks = []
    for task in policy.tasks.values():
        ended = task.completed_at if task.status == "completed" else task.cancelled_at
        robot = task.completed_by if task.status == "completed" else task.robot
        tasks.append(SnapshotTask(task.id, task.cell, TASK_STATE[task.status], task.released_at, robot, ended,
                                  task.reason if task.status == "rejected" else None))
    return MissionSnapshot(t, status, tuple(robots), tuple(tasks), policy.occupied, tuple(history),
                           counts["cancelled"])
