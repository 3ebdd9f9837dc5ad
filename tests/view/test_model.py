"""The view's model: what the page is told, from the bus's messages alone (no Zenoh)."""

import math

from tsotan_dist.protocol import (ClockTick, MissionInfo, MissionStatus, OccupiedCells, Plan, RobotHello, RobotState,
                                  Shutdown, TaskEvent)
from tsotan_view.model import MissionView, natural_key


def _view(*robots: str) -> MissionView:
    view = MissionView("m")
    view.apply(MissionInfo("m", ("....", "...."), 1.5, "tsotan", 10, 5))
    for index, robot_id in enumerate(robots):
        view.apply(RobotHello(robot_id, (index, 0), (index, 0), 0.4))
        view.set_alive(robot_id, True)
    return view


def _robots(view: MissionView) -> dict:
    return {robot["id"]: robot for robot in view.frame()["robots"]}


def test_robot_states_are_read_off_tokens_occupied_cells_and_task_events():
    view = _view("r0", "r1", "r2", "r3")
    view.apply(TaskEvent("assigned", "t0", (3, 1), 0, robot="r0"))
    view.apply(OccupiedCells(2, [(1, 0)]))     # r1 stands there: parked as an obstacle by the coordinator
    view.set_alive("r2", False)
    states = {robot_id: robot["state"] for robot_id, robot in _robots(view).items()}
    assert states == {"r0": "moving", "r1": "deadlocked", "r2": "failed", "r3": "parked"}
    view.apply(TaskEvent("completed", "t0", (3, 1), 4, robot="r0"))
    assert _robots(view)["r0"]["state"] == "parked"


def test_robots_are_listed_in_natural_order_with_their_radius_and_reported_cell():
    view = _view("r10", "r2", "r1")
    view.apply(RobotState("r2", 1, (2, 1)))
    robots = view.frame()["robots"]
    assert [r["id"] for r in robots] == ["r1", "r2", "r10"] == sorted(["r10", "r2", "r1"], key=natural_key)
    assert robots[1]["cell"] == [2, 1] and robots[1]["radius"] == 0.4


def test_a_plan_is_shown_from_the_current_timestep_and_an_older_round_never_replaces_it():
    view = _view("r0")
    view.apply(Plan("r0", 2, 3, [(0, 0), (1, 0), (2, 0), (3, 0)]))
    view.apply(Plan("r0", 1, 3, [(0, 0), (0, 1)]))
    view.apply(ClockTick(4))
    assert _robots(view)["r0"]["plan"] == [[1, 0], [2, 0], [3, 0]]
    view.apply(ClockTick(9))
    assert _robots(view)["r0"]["plan"] == []


def test_a_task_goes_pending_assigned_done_and_done_is_final():
    view = _view("r0")
    view.apply(TaskEvent("accepted", "t0", (2, 1), 0))
    assert view.frame()["tasks"] == [{"id": "t0", "cell": [2, 1], "state": "pending", "robot": None,
                                      "released_at": 0, "ended_at": None, "reason": None}]
    view.apply(TaskEvent("assigned", "t0", (2, 1), 0, robot="r0"))
    view.apply(TaskEvent("completed", "t0", (2, 1), 3, robot="r0"))
    view.apply(TaskEvent("assigned", "t0", (2, 1), 2, robot="r0"))   # arrived late
    assert {k: v for k, v in view.frame()["tasks"][0].items() if k in ("id", "cell", "state", "robot")} == {
        "id": "t0", "cell": [2, 1], "state": "done", "robot": "r0"}


def test_the_chart_history_has_one_point_per_status_timestep_and_no_infinity():
    view = _view("r0")
    view.apply(MissionStatus(0, 0, 3, 0, math.inf, 4.0))
    view.apply(MissionStatus(5, 1, 2, 0, 9.0, 6.0))
    view.apply(MissionStatus(5, 1, 2, 0, 8.0, 6.0))
    assert view.history == [{"t": 0, "J": None, "omega": 4.0}, {"t": 5, "J": 8.0, "omega": 6.0}]
    assert view.frame()["status"]["J"] == 8.0 and view.t == 5


def test_agents_leaving_after_the_shutdown_are_not_failures():
    view = _view("r0", "r1")
    view.set_alive("r1", False)
    view.apply(Shutdown("mission over"))
    view.set_alive("r0", False)
    frame = view.frame()
    assert frame["over"] == "mission over"
    assert {r["id"]: r["state"] for r in frame["robots"]} == {"r0": "parked", "r1": "failed"}


def test_every_change_moves_the_version_so_a_server_knows_to_send():
    view = MissionView("m")
    versions = [view.version]
    for message in (ClockTick(1), RobotState("r0", 1, (0, 0)), OccupiedCells(1, [])):
        view.apply(message)
        versions.append(view.version)
    assert versions == sorted(set(versions))


def _snapshot(t, robots, tasks, occupied=(), history=()):
    from tsotan_dist.protocol import MissionSnapshot
    counts = [task.state for task in tasks]
    status = MissionStatus(t, counts.count("done"), counts.count("pending") + counts.count("assigned"),
                           counts.count("rejected"), 9.0, 7.0, sum(r.state != "failed" for r in robots))
    return MissionSnapshot(t, status, tuple(robots), tuple(tasks), tuple(occupied), tuple(history),
                           counts.count("cancelled"))


def test_a_late_view_takes_the_snapshot_under_what_the_stream_brought_newer():
    from tsotan_dist.protocol import SnapshotRobot, SnapshotTask
    view = _view("r0", "r1")
    view.apply(TaskEvent("completed", "a", (1, 1), 31, robot="r0"))     # newer than the snapshot: kept
    view.apply(RobotState("r0", 32, (3, 1)))
    view.apply(_snapshot(30, [SnapshotRobot("r0", (2, 1), "moving", ("a",)), SnapshotRobot("r1", (1, 0), "failed",
                                                                                             failed_at=12)],
                         [SnapshotTask("a", (1, 1), "assigned", 0, "r0"), SnapshotTask("b", (0, 1), "done", 0, "r1", 9),
                          SnapshotTask("c", (2, 0), "cancelled", 3, ended_at=20),
                          SnapshotTask("x.rejected0", None, "rejected", 4, reason="outside")],
                         occupied=[(1, 0)], history=[(0, 20.0, 18.0), (25, 10.0, 8.0)]))
    robots = _robots(view)
    assert robots["r1"]["state"] == "failed" and robots["r0"]["cell"] == [3, 1]
    states = {task["id"]: task["state"] for task in view.task_rows()}
    assert states == {"a": "done", "b": "done", "c": "cancelled", "x.rejected0": "rejected"}
    assert [point["t"] for point in view.history] == [0, 25] and view.joined_at == 30
    view.apply(TaskEvent("assigned", "c", (2, 0), 33, robot="r0"))      # cancelled is final
    assert {task["id"]: task["state"] for task in view.task_rows()}["c"] == "cancelled"


def test_a_failed_robot_is_back_once_its_token_is_up_and_it_reported_since():
    view = _view("r0")
    view.apply(ClockTick(10))
    view.set_alive("r0", False)
    view.set_alive("r0", True)                    # token back, no report yet: still failed, as for the coordinator
    assert _robots(view)["r0"]["state"] == "failed"
    view.apply(RobotState("r0", 11, (0, 0)))
    assert _robots(view)["r0"]["state"] == "parked"
    assert [e["type"] for e in view.events] == ["robot_failed", "robot_rejoined"]


def test_the_coordinators_word_on_a_robot_is_final_and_every_event_is_listed():
    from tsotan_dist.protocol import MissionEvent
    view = _view("r0", "r1")
    view.apply(MissionEvent(7, "robot_failed", "r1", "stopped reporting"))     # hung: its token is still up
    assert _robots(view)["r1"]["state"] == "failed"
    view.apply(MissionEvent(9, "complete_reassignment", text="O = 12 > gamma*Omega = 9"))
    view.apply(MissionEvent(11, "robot_rejoined", "r1"))
    assert _robots(view)["r1"]["state"] == "parked"
    view.set_alive("r0", False)
    view.apply(MissionEvent(12, "robot_failed", "r0", "lost"))                # seen already: listed once
    assert [(e["type"], e.get("robot")) for e in view.events] == [
        ("robot_failed", "r1"), ("complete_reassignment", None), ("robot_rejoined", "r1"), ("robot_failed", "r0")]


def test_an_assigned_tasks_estimated_finish_is_read_off_its_robots_plan_or_bounded_past_its_end():
    view = MissionView("m")
    view.apply(MissionInfo("m", ("......",) * 4, 1.5, "tsotan", 10, 5))
    view.apply(RobotHello("r0", (0, 0), (0, 0), 0.4, speed=1, connectivity=4))
    view.apply(Plan("r0", 1, 2, [(0, 0), (1, 0), (2, 0), (3, 0)]))
    view.apply(TaskEvent("assigned", "on", (2, 0), 2, robot="r0"))
    view.apply(TaskEvent("assigned", "past", (5, 3), 2, robot="r0"))
    view.apply(TaskEvent("accepted", "open", (1, 1), 2))
    view.apply(TaskEvent("accepted", "chain", (1, 0), 2, errands=((1, 0), (3, 0), (3, 2))))
    view.apply(TaskEvent("assigned", "chain", (1, 0), 2, robot="r0"))
    rows = {row["id"]: row for row in view.task_list()}
    assert (rows["on"]["estimated_finish"], rows["on"]["estimate"]) == (4, "plan")
    # The plan ends at (3, 0) at t = 5; (5, 3) is at least 2 + 3 steps further.
    assert (rows["past"]["estimated_finish"], rows["past"]["estimate"]) == (10, "at_least")
    assert (rows["open"]["estimated_finish"], rows["open"]["estimate"]) == (None, None)
    # Errands in order: (1, 0) at 3, (3, 0) at 5, then (3, 2) two steps past the plan's end.
    assert (rows["chain"]["estimated_finish"], rows["chain"]["estimate"]) == (7, "at_least")
    view.apply(ClockTick(5))   # (2, 0) is behind the robot now: only a later pass could reach it
    assert view.task_list()[0]["estimate"] == "at_least"


def test_a_partial_frame_has_every_robot_but_only_the_tasks_changed_since_a_version():
    view = _view("r0", "r1")
    view.apply(TaskEvent("accepted", "t0", (1, 1), 0))
    view.apply(TaskEvent("accepted", "t1", (2, 1), 0))
    sent = view.version
    assert view.frame(tasks_since=sent)["tasks"] == [] and len(view.frame(tasks_since=sent)["robots"]) == 2
    view.apply(TaskEvent("assigned", "t1", (2, 1), 1, robot="r1"))
    view.apply(TaskEvent("completed", "t0", (1, 1), 1, robot="r0"))   # done before assigned was seen
    partial = view.frame(tasks_since=sent)
    assert partial["tasks_partial"] and [(t["id"], t["state"]) for t in partial["tasks"]] == [("t0", "done"),
                                                                                             ("t1", "assigned")]
    view.apply(TaskEvent("assigned", "t0", (1, 1), 0, robot="r0"))   # late: done is final, nothing changes
    assert view.frame(tasks_since=view.version - 1)["tasks"] == []
    assert "tasks_partial" not in view.frame() and len(view.frame()["tasks"]) == 2


def test_a_robots_route_orders_its_tasks_by_their_estimated_finish_and_a_rejoin_is_dated():
    view = _view("r0")
    view.apply(Plan("r0", 1, 0, [(0, 0), (1, 0), (2, 0), (3, 0)]))
    for task_id, cell in (("far", (3, 1)), ("near", (1, 0)), ("mid", (3, 0))):
        view.apply(TaskEvent("assigned", task_id, cell, 0, robot="r0"))
    robot = view.robot_list()[0]
    assert robot["route"] == ["near", "mid", "far"] and robot["current_task"] == "near"
    assert robot["rejoined_at"] is None
    view.set_alive("r0", False)
    view.apply(ClockTick(3))
    view.apply(RobotState("r0", 3, (0, 0)))
    view.set_alive("r0", True)
    assert view.robot_list()[0]["rejoined_at"] == 3
