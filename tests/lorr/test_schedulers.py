"""The schedulers follow LoRR's schedule rules and their own: nearest task (greedy), least total (minsum)."""

import pytest

from tsotan_dist.lorr.rules import LorrWorld
from tsotan_dist.lorr.problem import load_problem
from tsotan_dist.lorr.schedulers import GreedyScheduler, MinSumScheduler, TaskCosts
from tsotan_dist.lorr.tsotan_scheduler import TsotanScheduler
from tsotan_dist.paths.heading import HeadingDistances

from .helpers import write_problem

# 4x4, obstacles 5 and 14. Robot 0 at 0, robot 1 at 3, both facing east.
# Tasks: 0 = (15, 12), 1 = (2,), 2 = (8, 11, 4): pool of 3.


@pytest.fixture
def world(tmp_path):
    return LorrWorld(load_problem(write_problem(tmp_path)))


def costs_of(world):
    return TaskCosts(HeadingDistances(world.grid))


def test_greedy_gives_each_free_robot_its_nearest_task_in_robot_order(world):
    costs = costs_of(world)
    proposed = GreedyScheduler(costs).schedule(world, *world.take_news())
    # robot 0 (first) takes the task it finishes soonest; robot 1 the best of the rest
    totals = {t: costs.to_finish(world.pool[t], 0, 0) for t in world.pool}
    assert proposed[0] == min(totals, key=lambda t: (totals[t], t))
    rest = {t: costs.to_finish(world.pool[t], 3, 0) for t in world.pool if t != proposed[0]}
    assert proposed[1] == min(rest, key=lambda t: (rest[t], t))
    assert world.schedule_fault(proposed) is None


@pytest.mark.parametrize("make", [lambda c, w: MinSumScheduler(c), lambda c, w: TsotanScheduler(c, w.problem, 1000)])
def test_opened_task_is_kept_and_schedules_are_valid(world, make):
    scheduler = make(costs_of(world), world)
    world.step(["R", "W"], [2, -1], 0.0)
    world.step(["F", "W"], [2, -1], 0.0)
    world.step(["F", "W"], [2, -1], 0.0)                 # robot 0 opens task 2 at cell 8
    assert world.pool[2].done == 1
    proposed = scheduler.schedule(world, *world.take_news())
    assert proposed[0] == 2 and world.schedule_fault(proposed) is None
    assert proposed[1] in world.pool and proposed[1] != 2


def test_minsum_matches_at_least_total_cost(world):
    costs = costs_of(world)
    proposed = MinSumScheduler(costs).schedule(world, *world.take_news())
    chosen = sum(costs.to_finish(world.pool[proposed[r]], world.cells[r], 0) for r in (0, 1))
    every = min(costs.to_finish(world.pool[a], 0, 0) + costs.to_finish(world.pool[b], 3, 0)
                for a in world.pool for b in world.pool if a != b)
    assert chosen == every
