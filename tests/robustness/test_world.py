"""`ZenohWorld`'s failure, rejoin and admission rules, with stand-ins for the bus and the presence (no Zenoh)."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from coordinator.world import ZenohWorld
from tsotan_dist.config import MissionSpec, RobotsConfig, TasksConfig
from tsotan_dist.mission import build_mission
from tsotan_dist.protocol import MAX_TASKS, RobotState, TaskSubmit
from tsotan_dist.transport.submissions import SubmissionService


@dataclass
class FakePresence:
    alive: frozenset[str]


@dataclass
class FakeBus:
    """Reports are whatever the test put in `reports`; `tick` publishes nothing."""

    reports: dict[str, RobotState] = field(default_factory=dict)

    @property
    def states(self) -> dict[str, RobotState]:
        return dict(self.reports)

    def wait_states(self, t, robot_ids, timeout):
        return {r: s for r, s in self.reports.items() if r in set(robot_ids) and s.t >= t}

    def tick(self, t, moves=None):
        pass

    def publish_occupied(self, t, cells):
        pass

    def publish_plan(self, plan):
        pass

    def publish_event(self, event):
        pass

    def publish_mission_event(self, event):
        pass


@dataclass
class FakeRobot:
    cell: tuple[int, int]


@dataclass
class FakePolicy:
    robots: dict[str, FakeRobot]
    events: list = field(default_factory=list)
    open_tasks: list = field(default_factory=list)
    tasks: dict = field(default_factory=dict)
    occupied: tuple = ()

    def live_robots(self):
        return []

    def record_rejected(self, task_id, cell, t, reason):
        self.tasks[task_id] = (cell, reason)


@pytest.fixture
def world():
    setup = build_mission(MissionSpec(robots=RobotsConfig(count=3), tasks=TasksConfig(initial=2, queued=0)), 1)
    submissions = SubmissionService(setup.grid, lambda cell: True)
    presence = FakePresence(frozenset({"r0", "r1", "r2"}))
    made = ZenohWorld(setup, FakeBus(), presence, submissions, step_timeout_s=0.05)
    made.releases(0)
    return made


def test_a_robot_that_does_not_report_stays_where_it_was_and_a_silent_one_fails(world):
    policy = FakePolicy({"r0": FakeRobot((0, 0)), "r1": FakeRobot((1, 0)), "r2": FakeRobot((0, 0))})
    world.bus.reports = {"r0": RobotState("r0", 1, (0, 1))}
    world.presence.alive = frozenset({"r0", "r1"})        # r2's token is gone; r1 is up but silent
    cells = world.step(1, {"r0": (0, 1), "r1": (2, 0), "r2": (5, 5)}, policy)
    assert cells == {"r0": (0, 1), "r1": (1, 0), "r2": (0, 0)}
    assert world.failures(1) == ["r1", "r2"]
    assert world.failures(2) == []


def test_a_failed_robot_rejoins_only_once_it_reported_a_tick_after_its_failure(world):
    world.bus.reports = {"r2": RobotState("r2", 4, (3, 3))}
    world.step(4, {"r2": (3, 3)}, FakePolicy({"r2": FakeRobot((3, 3))}))
    world.presence.alive = frozenset({"r0", "r1"})
    assert world.failures(5) == ["r2"]
    world.presence.alive = frozenset({"r0", "r1", "r2"})  # token back, but its last report is from before
    assert world.rejoins(6) == {}
    world.bus.reports = {"r2": RobotState("r2", 9, (3, 4))}
    assert world.rejoins(9) == {"r2": (3, 4)}
    assert world.rejoins(10) == {}


def test_a_rejoin_is_believed_only_within_one_timesteps_reach_of_where_the_robot_failed(world):
    world.bus.reports = {"r2": RobotState("r2", 4, (3, 3))}
    world.step(4, {"r2": (3, 3)}, FakePolicy({"r2": FakeRobot((3, 3))}))
    world.presence.alive = frozenset({"r0", "r1"})
    assert world.failures(5) == ["r2"]
    world.presence.alive = frozenset({"r0", "r1", "r2"})
    world.bus.reports = {"r2": RobotState("r2", 40, (3, 13))}   # 10 cells away: a teleport, however long it took
    assert world.rejoins(40) == {} and world.rejoins(41) == {}
    [alert] = world.alerts
    assert alert["robot"] == "r2" and alert["alert"] == "rejoin refused" and "failed at [3, 3]" in alert["reason"]
    world.bus.reports = {"r2": RobotState("r2", 42, (3, 3))}    # where it really stands
    assert world.rejoins(42) == {"r2": (3, 3)}


def test_a_robot_two_streams_report_for_is_taken_out_for_good_and_not_waited_for(world):
    from coordinator.reports import ReportCheck
    check = ReportCheck(world.setup.grid, world.setup.robots)
    world.bus.check = check
    start = world.setup.robots[1].start
    near = next(c for c in world.setup.grid.free_cells() if abs(c[0] - start[0]) + abs(c[1] - start[1]) == 1)
    assert check.problem(RobotState("r1", 1, start), clock_t=1) is None
    assert "two reports for t=1" in check.problem(RobotState("r1", 1, near), clock_t=1)
    assert check.problem(RobotState("r1", 2, start), clock_t=2).startswith("taken out")   # nothing believed now
    policy = FakePolicy({"r0": FakeRobot((0, 0)), "r1": FakeRobot(start), "r2": FakeRobot((0, 0))})
    world.bus.reports = {"r0": RobotState("r0", 2, (0, 0)), "r2": RobotState("r2", 2, (0, 0)),
                         "r1": RobotState("r1", 2, near)}
    world.step_timeout_s = 3600.0                                # waiting for r1 would hang the test
    cells = world.step(2, {"r0": (0, 0), "r1": near, "r2": (0, 0)}, policy)
    assert cells["r1"] == start                                  # its last believed cell
    assert world.failures(2) == ["r1"]
    assert [(a["robot"], a["alert"]) for a in world.alerts] == [("r1", "taken out")]
    assert world.rejoins(3) == {} and world.rejoins(9) == {}     # token up, reports coming: still out


def test_refused_submissions_become_rejected_tasks_with_ids_no_submission_can_take(world):
    policy = FakePolicy({})
    saved = []
    world.save_rejected = lambda count, entries: saved.append((count, entries))
    for request in (TaskSubmit(999, 0, "a"), TaskSubmit(999, 0)):
        assert not world.submissions.submit(request).accepted
    world.submissions.handle(b"\xc1", None)
    world.sync(policy, 3)
    entries = {entry["id"]: entry for entry in world.rejected.entries}
    assert sorted(entries) == ["a.rejected0", "rejected.1", "rejected.2"] and policy.tasks == {}
    assert entries["rejected.2"]["cell"] is None and "malformed" in entries["rejected.2"]["reason"]
    assert entries["a.rejected0"]["status"] == "rejected" and entries["a.rejected0"]["cell"] == [999, 0]
    [(count, batch)] = saved                                   # one journal batch per step
    assert count == 3 and [number for number, _ in batch] == [0, 1, 2]


def test_a_flood_of_refused_submissions_is_counted_and_only_the_last_ones_kept(world):
    from coordinator.rejected import RejectedLog
    world.rejected = RejectedLog(keep=5)
    saved = []
    world.save_rejected = lambda count, entries: saved.append((count, [n for n, _ in entries]))
    for k in range(1000):
        world.submissions.handle(b"\xc1", None)
        if k % 100 == 99:
            world.sync(FakePolicy({}), k)
    assert world.rejected.to_json() == {"count": 1000, "kept": 5, "limit": 5}
    assert [e["id"] for e in world.rejected.entries] == [f"rejected.{n}" for n in range(995, 1000)]
    assert len(saved) == 10 and saved[-1] == (1000, [995, 996, 997, 998, 999])   # at most `keep` per batch


def test_submissions_beyond_a_cost_requests_capacity_are_refused(world):
    open_now = 2   # the two initial tasks, taken in at t=0
    replies = [world.submissions.submit(TaskSubmit(1, 1, f"k{i}")) for i in range(MAX_TASKS - open_now + 5)]
    accepted = [r for r in replies if r.accepted]
    assert len(accepted) == MAX_TASKS - open_now
    assert all("the mission is full" in r.reason for r in replies if not r.accepted)


def test_after_the_end_new_submissions_are_refused(world):
    assert not world.more_tasks_expected(1)
    reply = world.submissions.submit(TaskSubmit(1, 1, "late"))
    assert not reply.accepted and reply.reason == "the mission is over"


class FakeTime:
    """`time` for the world: `monotonic` moves only by `sleep` and `jump` (no wall clock in the test)."""

    def __init__(self) -> None:
        self.now = 1000.0

    def monotonic(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += max(0.0, seconds)

    def jump(self, seconds: float) -> None:
        self.now += seconds


def test_every_tick_later_than_its_schedule_beyond_the_tolerance_is_a_late_tick(world, monkeypatch):
    from coordinator import world as world_module
    fake = FakeTime()
    monkeypatch.setattr(world_module, "time", fake)
    world.tick_s = 0.1
    world.bus.reports = {r: RobotState(r, 100, (0, 0)) for r in ("r0", "r1", "r2")}
    policy = FakePolicy({r: FakeRobot((0, 0)) for r in ("r0", "r1", "r2")})
    for t in range(1, 4):
        world.step(t, {}, policy)                       # on schedule
    assert world.late_ticks() == 0
    fake.jump(0.93)                                     # e.g. a burst of queries held the loop: 0.83 s late
    world.step(4, {}, policy)
    fake.jump(0.005)                                    # within the tolerance (10 % of tick_s)
    world.step(5, {}, policy)
    assert world.late_ticks() == 1 and abs(world.tick_lateness_s() - 0.83) < 1e-6
