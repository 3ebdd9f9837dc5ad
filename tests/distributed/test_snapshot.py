"""A display joining mid-mission: the coordinator's snapshot equals the mission at its timestep, in 20
randomized joins of a launched mission with failures, a rejoin, rejections and cancellations.

The mission at timestep T is rebuilt independently from the result (its event log and paths), so a
snapshot that mixed two timesteps, lost a failed robot or miscounted a task shows."""

import json
import random
import threading
import time

import pytest
import zenoh

from tsotan_dist.keys import MissionKeys
from tsotan_dist.protocol import JSON, MissionSnapshot, TaskCancel, TaskSubmit
from tsotan_dist.transport.sessions import SessionOptions, client_config, open_session
from tsotan_view.model import MissionView

from launching import client_file, mission_processes, wait_for_line

pytestmark = [pytest.mark.zenoh, pytest.mark.timeout(240)]

MISSION = """
seed = 4
[map]
generator = "random"
width = 16
height = 16
obstacle_density = 0.15
seed = 3
[robots]
count = 4
[tasks]
initial = 4
queued = 14
probability = 0.25
[mission]
name = "unused"
tick_s = 0.1
decisions = "lockstep"
[tsotan]
execution_horizon = 5
planning_window = 10
"""

EVENT_STATE = {"task_accepted": "pending", "task_completed": "done", "task_rejected": "rejected",
               "task_cancelled": "cancelled"}


def mission_at(result: dict, t: int) -> dict:
    """Task states, robot failures and cells at timestep t, from the result alone."""
    tasks: dict[str, tuple[str, str | None]] = {}
    failed: dict[str, bool] = {robot["id"]: False for robot in result["robots"]}
    for event in result["events"]:
        if event["t"] > t:
            continue
        kind = event["type"]
        if kind in EVENT_STATE:
            robot = event.get("robot") if kind == "task_completed" else None
            tasks[event["task"]] = (EVENT_STATE[kind], robot)
        elif kind == "assigned":
            if tasks.get(event["task"], ("pending",))[0] in ("pending", "assigned"):
                tasks[event["task"]] = ("assigned", event["robot"]) if event["robot"] else ("pending", None)
        elif kind in ("robot_failed", "robot_rejoined"):
            failed[event["robot"]] = kind == "robot_failed"
    cells = {robot["id"]: tuple(robot["path"][min(t, len(robot["path"]) - 1)]) for robot in result["robots"]}
    return {"tasks": tasks, "failed": failed, "cells": cells}


def test_twenty_late_joins_see_the_coordinators_mission(launcher, endpoint, mission, tmp_path):
    config = tmp_path / "mission.toml"
    config.write_text(MISSION)
    out = tmp_path / "joined.json"
    process = launcher("launch", str(config), "--listen", endpoint, "--mission", mission, "--out", str(out),
                       "--kill", "r2@12", "--hang", "r1@6", "--resume", "r1@24", stderr_to_file=True)
    wait_for_line(process.stdout, "robots are up")
    keys = MissionKeys(mission)
    rng = random.Random(7)
    snapshots: list[MissionSnapshot] = []
    submitter = SessionOptions(config_file=str(client_file(out, "submitter")))
    viewer = SessionOptions(config_file=str(client_file(out, "viewer")))
    with open_session(client_config([endpoint], submitter)) as submit, \
            open_session(client_config([endpoint], viewer)) as view:
        def ask(key, message):
            return [r.ok for r in submit.get(key, payload=message.encode(JSON), encoding=zenoh.Encoding(JSON),
                                             timeout=5) if r.ok is not None]

        def operator():
            # Rejections (a cell outside the map), and tasks submitted then cancelled.
            for k in range(4):
                ask(keys.tasks_submit, TaskSubmit(99, k, f"out-{k}"))
                ask(keys.tasks_submit, TaskSubmit(15, 15 - k, f"late-{k}"))
                time.sleep(0.3)
                ask(keys.tasks_cancel, TaskCancel(f"late-{k}"))

        worker = threading.Thread(target=operator)
        worker.start()
        for _ in range(20):
            time.sleep(rng.uniform(0.05, 0.35))
            replies = [r.ok for r in view.get(keys.snapshot, timeout=5) if r.ok is not None]
            assert len(replies) == 1
            snapshots.append(MissionSnapshot.decode(replies[0].payload.to_bytes()))
        worker.join()
    process.communicate(timeout=180)
    result = json.loads(out.read_text())
    assert result["completed"], result["stopped_reason"]
    kinds = {event["type"] for event in result["events"]}
    assert {"robot_failed", "robot_rejoined", "task_rejected", "task_cancelled"} <= kinds, kinds
    joined_mid_failure = 0
    for snapshot in snapshots:
        expected = mission_at(result, snapshot.t)
        tasks = {task.task_id: (task.state, task.robot) for task in snapshot.tasks}
        assert tasks == expected["tasks"], snapshot.t
        states = {robot.robot_id: robot.state for robot in snapshot.robots}
        assert {r: s == "failed" for r, s in states.items()} == expected["failed"], snapshot.t
        joined_mid_failure += any(expected["failed"].values())
        for robot in snapshot.robots:
            assert robot.cell == expected["cells"][robot.robot_id], (snapshot.t, robot.robot_id)
            busy = any(state == "assigned" and owner == robot.robot_id for state, owner in tasks.values())
            if robot.state in ("moving", "parked"):
                assert (robot.state == "moving") == busy, (snapshot.t, robot.robot_id)
        states_count = [state for state, _ in tasks.values()]
        status = snapshot.status
        assert (status.done, status.rejected, snapshot.cancelled) == (
            states_count.count("done"), states_count.count("rejected"), states_count.count("cancelled"))
        assert status.pending == states_count.count("pending") + states_count.count("assigned")
        assert status.robots_alive == sum(not failed for failed in expected["failed"].values())
        # What a page that joins now shows: the snapshot's robots and tasks, counted alike.
        page = MissionView(mission)
        page.apply(snapshot)
        frame = page.frame()
        assert sorted((r["id"], r["state"]) for r in frame["robots"]) == sorted(states.items())
        assert sorted(t["state"] for t in frame["tasks"]) == sorted(
            state for task_id, (state, _) in tasks.items() if next(
                task for task in snapshot.tasks if task.task_id == task_id).cell is not None)
    assert joined_mid_failure >= 1
    assert len({snapshot.t for snapshot in snapshots}) >= 10      # the joins were spread over the mission
    assert mission_processes(mission) == []
