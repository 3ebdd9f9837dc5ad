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
    world.presence.alive = frozenset({"r0", "r1"})
    world.bus.reports = {"r2": RobotState("r2", 4, (3, 3))}
    assert world.failures(5) == ["r2"]
    world.presence.alive = frozenset({"r0", "r1", "r2"})  # token back, but its last report is from before
    assert world.rejoins(6) == {}
    world.bus.reports = {"r2": RobotState("r2", 9, (3, 4))}
    assert world.rejoins(9) == {"r2": (3, 4)}
    assert world.rejoins(10) == {}


def test_refused_submissions_become_rejected_tasks_with_ids_no_submission_can_take(world):
    policy = FakePolicy({})
    for request in (TaskSubmit(999, 0, "a"), TaskSubmit(999, 0)):
        assert not world.submissions.submit(request).accepted
    world.submissions.handle(b"\xc1", None)
    world.sync(policy, 3)
    assert sorted(policy.tasks) == ["a.rejected0", "rejected.1", "rejected.2"]
    assert policy.tasks["rejected.2"][0] is None and "malformed" in policy.tasks["rejected.2"][1]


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
