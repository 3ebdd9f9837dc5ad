"""LoRR's timestep order on the tiny map, checked against the independent replay."""

import pytest

from tsotan_dist.lorr.check import check_output
from tsotan_dist.lorr.output import to_json
from tsotan_dist.lorr.problem import load_problem
from tsotan_dist.lorr.rules import LorrWorld

from .helpers import write_problem


@pytest.fixture
def problem(tmp_path):
    # 4x4, obstacles 5 and 14; robots at 0 and 3 facing east; tasks 0=(15,12) 1=(2,) 2=(8,11,4); pool 3
    return load_problem(write_problem(tmp_path))


def replayed(problem, world):
    report = check_output(problem, to_json(problem, world.log))
    assert report.ok, report.errors
    assert report.recount == world.log.finished
    return report


def test_reveal_and_finish_in_order(problem):
    world = LorrWorld(problem)
    assert sorted(world.pool) == [0, 1, 2]
    assert world.step(["F", "W"], [1, -1], 0.0)        # schedule applied at t=1, robot 0 at cell 1
    assert world.schedule == [1, -1] and world.log.finished == 0
    assert world.step(["F", "W"], [1, -1], 0.0)        # at cell 2: task 1 finished, task 3 revealed at t=2
    assert world.log.finished == 1 and world.schedule == [-1, -1]
    assert sorted(world.pool) == [0, 2, 3] and world.pool[3].cells == (15, 12) and world.pool[3].revealed == 2
    assert world.log.events == [(2, 0, 1, 1)]
    replayed(problem, world)


def test_one_errand_per_timestep_and_opened_task_stays(problem):
    world = LorrWorld(problem)
    world.step(["R", "W"], [2, -1], 0.0)                # robot 0 faces south, task 2 = (8, 11, 4)
    world.step(["F", "W"], [2, -1], 0.0)
    world.step(["F", "W"], [2, -1], 0.0)                # cell 8: task 2 opened
    assert world.pool[2].done == 1
    world.step(["W", "W"], [-1, 2], 0.0)                # taking an opened task away is refused
    assert world.log.schedule_errors[-1][4] == "task is already opened by the second agent"
    assert world.schedule == [2, -1]
    replayed(problem, world)


@pytest.mark.parametrize("proposed, what", [
    ([7, -1], "task already finished"),                 # not in the pool
    ([1, 1], "task is already assigned by the second agent at the same time"),
    ([1], "Invalid schedule size"),
])
def test_bad_schedule_is_refused_and_kept(problem, proposed, what):
    world = LorrWorld(problem)
    world.step(["W", "W"], proposed, 0.0)
    assert world.log.schedule_errors[0][4] == what and world.schedule == [-1, -1]
    replayed(problem, world)


@pytest.mark.parametrize("actions, what", [
    (["F", "F"], "unallowed move"),                     # robot 1 forward off the east edge
    (["X", "W"], "unallowed move"),
    (["F"], "incorrect vector size"),
])
def test_invalid_actions_make_everyone_wait(problem, actions, what):
    world = LorrWorld(problem)
    assert not world.step(actions, [-1, -1], 0.0)
    assert world.log.errors[0][3] == what and world.cells == [0, 3]
    assert [p[-1] for p in world.log.actual] == ["W", "W"]
    replayed(problem, world)


def test_vertex_and_edge_conflicts(tmp_path):
    problem = load_problem(write_problem(tmp_path, starts=(0, 2)))
    world = LorrWorld(problem)
    world.step(["W", "R"], [-1, -1], 0.0)
    world.step(["W", "R"], [-1, -1], 0.0)               # robot 1 now faces west at cell 2
    assert not world.step(["F", "F"], [-1, -1], 0.0)    # both into cell 1
    assert world.log.errors[-1][3] == "vertex conflict"
    replayed(problem, world)


def test_swap_is_an_edge_conflict(tmp_path):
    problem = load_problem(write_problem(tmp_path, starts=(0, 1)))
    world = LorrWorld(problem)
    world.headings[1] = 2                               # robot 1 faces west (set directly for the test)
    assert not world.step(["F", "F"], [-1, -1], 0.0)
    assert world.log.errors[-1][3] == "edge conflict" and world.cells == [0, 1]


def test_timeout_updates_no_task(problem):
    world = LorrWorld(problem)
    world.step(["F", "W"], [1, -1], 0.0)
    world.timeout()
    assert world.t == 2 and world.log.timeouts == 1 and world.log.finished == 0
    world.step(["F", "W"], [1, -1], 0.0)
    assert world.log.finished == 1 and world.log.events == [(3, 0, 1, 1)]
    replayed(problem, world)
