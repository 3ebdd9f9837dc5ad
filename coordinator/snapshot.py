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
                     notice: str | None = None, refused: tuple[int, Sequence[dict]] = (0, ())) -> MissionSnapshot:
    """`refused`: the refused submissions the world counts beside the policy (coordinator/rejected.py),
    their number and the entries it keeps, listed as rejected tasks as the result lists them."""
    counts = progress_snapshot(policy, t)
    refused_count, refused_entries = refused
    # Refusals of a later timestep (they came in while this one was answered) are not part of t yet.
    later = [entry for entry in refused_entries if entry["released_at"] > t]
    refused_entries = [entry for entry in refused_entries if entry["released_at"] <= t]
    refused_count -= len(later)
    status = MissionStatus(t, counts["done"], counts["pending"], counts["rejected"] + refused_count, counts["J"],
                           counts["omega"], len(policy.live_robots()), notice)
    robots = [SnapshotRobot(robot.id, robot.cell, robot_state(policy, robot), tuple(robot.route), robot.failed_at,
                            robot.plan_t if robot.alive else 0, tuple(robot.plan) if robot.alive else ())
              for robot in policy.robots.values()]
    tasks = []
    for task in policy.tasks.values():
        ended = task.completed_at if task.status == "completed" else task.cancelled_at
        robot = task.completed_by if task.status == "completed" else task.robot
        tasks.append(SnapshotTask(task.id, task.cell, TASK_STATE[task.status], task.released_at, robot, ended,
                                  task.reason if task.status == "rejected" else None))
    for entry in refused_entries:
        cell = tuple(entry["cell"]) if entry.get("cell") is not None else None
        tasks.append(SnapshotTask(entry["id"], cell, "rejected", entry["released_at"], None, None, entry["reason"]))
    return MissionSnapshot(t, status, tuple(robots), tuple(tasks), policy.occupied, tuple(history),
                           counts["cancelled"])
