"""What the robustness tests share: mission configs, running ``tsotan``, and an independent result validator."""

from __future__ import annotations

import contextlib


import numpy as np

from tsotan_dist.graphs import RobotGraph, RobotSpec
from tsotan_dist.keys import MissionKeys
from tsotan_dist.maps import GridMap
from tsotan_dist.transport.sessions import SessionOptions, client_config, open_session

from launching import client_file, mission_toml, wait_for_line  # noqa: F401 - mission_toml is shared from here too



# -- the validator ------------------------------------------------------------------------------------
def cell_at(path: list, t: int) -> tuple[int, int]:
    """Where a robot is at t: a robot that stopped keeps its last cell."""
    return tuple(path[min(t, len(path) - 1)])


def down_intervals(result: dict) -> dict[str, list[tuple[int, int, tuple[int, int]]]]:
    """Per robot, each (failed at, back at or end, cell) from the result's events."""
    end = max(len(r["path"]) for r in result["robots"]) + 1
    intervals: dict[str, list] = {}
    for event in result["events"]:
        if event["type"] == "robot_failed":
            intervals.setdefault(event["robot"], []).append([event["t"], end, tuple(event["cell"])])
        elif event["type"] == "robot_rejoined":
            intervals[event["robot"]][-1][1] = event["t"]
    return {robot: [tuple(i) for i in spans] for robot, spans in intervals.items()}


def refused_submission(task: dict) -> bool:
    """A submission the coordinator refused: recorded under ``<id>.rejected<n>`` or ``rejected.<n>``."""
    return task["status"] == "rejected" and (".rejected" in task["id"] or task["id"].startswith("rejected."))


def check_result(result: dict, accepted_ids: set[str] = frozenset()) -> None:
    """Every invariant of a mission with failures; raises AssertionError with the first broken one."""
    grid = GridMap.from_ascii("\n".join(result["map"]["rows"]))
    tasks = {task["id"]: task for task in result["tasks"]}
    missing = set(accepted_ids) - tasks.keys()
    assert not missing, f"accepted tasks missing from the result: {sorted(missing)}"
    for task in tasks.values():
        assert task["status"] in ("completed", "rejected", "unfinished"), task
        if task["status"] != "completed":
            assert task.get("reason"), task
        if task["status"] == "unfinished":         # only a mission that stopped early leaves tasks open
            assert not result["completed"] and result["makespan"] is None, task
    robots = {robot["id"]: robot for robot in result["robots"]}
    horizon = max(len(r["path"]) for r in robots.values())
    # Paths move at most one 4-connected step per timestep, on free cells.
    for robot in robots.values():
        for before, after in zip(robot["path"], robot["path"][1:]):
            assert abs(before[0] - after[0]) + abs(before[1] - after[1]) <= robot["speed"], (robot["id"], before, after)
            assert grid.is_free(tuple(after)), (robot["id"], after)
    # Failed robots' paths end at the failure, where the failure event says they stood.
    spans = down_intervals(result)
    for robot_id, robot in robots.items():
        if robot["failed_at"] is not None:
            assert len(robot["path"]) <= robot["failed_at"] + 1, (robot_id, len(robot["path"]), robot["failed_at"])
            assert spans[robot_id][-1][0] == robot["failed_at"]
            assert tuple(robot["path"][-1]) == spans[robot_id][-1][2]
    # Nobody enters a failed robot's cell after its failure (until it is back).
    for robot_id, intervals in spans.items():
        for failed, back, cell in intervals:
            for other_id, other in robots.items():
                if other_id == robot_id:
                    continue
                for t in range(failed + 1, min(back, horizon + 1)):
                    assert cell_at(other["path"], t) != cell, (other_id, "entered", robot_id, cell, t)
    # No two robots share a cell at the same timestep (failed ones included: they are obstacles).
    for t in range(horizon):
        cells = [cell_at(r["path"], t) for r in robots.values()]
        assert len(set(cells)) == len(cells), (t, cells)
    # Every task some surviving robot can reach (around the failed robots) was completed.
    blocked = [tuple(r["path"][-1]) for r in robots.values() if r["failed_at"] is not None]
    for task in tasks.values():
        if task["status"] == "completed" or refused_submission(task):
            continue
        cell = tuple(task["cell"])
        if not grid.in_bounds(cell) or not grid.is_free(cell):
            continue
        for robot in robots.values():
            if robot["failed_at"] is not None:
                continue
            graph = RobotGraph.for_robot(grid, RobotSpec(robot["id"], tuple(robot["path"][0])))
            graph.set_occupied(c for c in blocked if c != tuple(robot["path"][-1]))
            start = tuple(robot["path"][-1])
            assert not (graph.is_traversable(cell) and np.isfinite(graph.moves_between(start, cell))), \
                f"task {task['id']} at {cell} was reachable by {robot['id']} but not completed: {task}"


def role_options(out, role: str, *flags: str) -> SessionOptions:
    """How a test client reaches a launched mission's hub: open (``--insecure``), or as `role`."""
    return SessionOptions() if "--insecure" in flags else SessionOptions(config_file=str(client_file(out, role)))


@contextlib.contextmanager
def running_mission(launcher, endpoint: str, mission: str, config, out, *flags: str):
    """A launched mission (stderr to a file) and a submitter's session on its hub (any client's with
    ``--insecure``), once every robot is up."""
    process = launcher("launch", str(config), "--listen", endpoint, "--mission", mission, "--out", str(out),
                       *flags, stderr_to_file=True)
    wait_for_line(process.stdout, "robots are up")
    with open_session(client_config([endpoint], role_options(out, "submitter", *flags))) as session:
        yield session, MissionKeys(mission), process
