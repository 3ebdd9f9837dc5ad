"""Execution by the action dependency graph (tsotan_dist/execution.py): random valid plans, random
delays; the executed trajectories, checked by the independent validator, never collide with the
dependencies and do collide without them."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from tsotan_dist.config import ExecutionConfig
from tsotan_dist.coords import Coord
from tsotan_dist.delays import DelaySchedule
from tsotan_dist.execution import Execution, footprints_overlap
from tsotan_dist.graphs import RobotGraph, RobotSpec
from tsotan_dist.maps import GridMap
from tsotan_dist.paths import PlanningAgent, make_planner, validate_paths
from tsotan_dist.policy import TsotanPolicy

WINDOW = 12


@dataclass
class FleetRobot:
    """What the executor reads of a policy's robot."""

    spec: RobotSpec
    graph: RobotGraph
    cell: Coord
    plan: list[Coord]
    plan_t: int = 0
    path: list[Coord] = field(default_factory=list)

    @property
    def id(self) -> str:
        return self.spec.id


class Fleet:
    """The policy's side of execution, for plans made once: live robots and their planned cells."""

    planned_cell = TsotanPolicy.planned_cell

    def __init__(self, robots: list[FleetRobot]) -> None:
        self.robots = {robot.id: robot for robot in robots}

    def live_robots(self) -> list[FleetRobot]:
        return list(self.robots.values())


def random_instance(seed: int, count: int, connectivity: int, radius: float):
    """`count` robots on a small open map with one PBS plan of WINDOW steps; None if it is not valid."""
    rng = np.random.default_rng(seed)
    rows = ["".join("@" if rng.random() < 0.1 else "." for _ in range(6)) for _ in range(6)]
    grid = GridMap(tuple(rows))
    free = grid.free_cells(frozenset())
    cells = [free[k] for k in rng.permutation(len(free))[:2 * count]]
    if len(cells) < 2 * count:
        return None
    specs = [RobotSpec(f"r{k}", cells[k], radius=radius, connectivity=connectivity) for k in range(count)]
    graphs = [RobotGraph.for_robot(grid, spec) for spec in specs]
    agents = [PlanningAgent(spec.id, graph, spec.start, (cells[count + k],), radius)
              for k, (spec, graph) in enumerate(zip(specs, graphs))]
    try:
        paths = make_planner("pbs", time_limit_s=5.0).plan(agents, WINDOW)
    except Exception:   # noqa: BLE001 - an instance the planner cannot solve is simply not drawn
        return None
    if validate_paths(agents, paths, check_goals=False):
        return None
    return agents, specs, graphs, [list(path) for path in paths]


def execute(instance, probability: float, seed: int, dependencies: bool, max_ticks: int = 300):
    """Run the plan through the executor with delayed drivers' stalls; the executed paths and the ticks."""
    agents, specs, graphs, paths = instance
    config = ExecutionConfig(driver="delayed", delay_probability=probability, delay_ticks=(1, 5), seed=seed,
                             dependency_graph=dependencies)
    schedule = DelaySchedule(config, len(specs))
    fleet = Fleet([FleetRobot(spec, graph, spec.start, path, 0, [spec.start])
                   for spec, graph, path in zip(specs, graphs, paths)])
    execution = Execution(config, [spec.id for spec in specs])
    ends = {robot.id: len(robot.plan) - 1 for robot in fleet.live_robots()}
    t = 0
    while t < max_ticks and any(execution.progress.get(i, 0) < ends[i] for i in ends):
        t += 1
        stalled = {spec.id: schedule.remaining(k, t) for k, spec in enumerate(specs) if schedule.remaining(k, t)}
        targets = execution.release(t, fleet, stalled)
        for robot_id, target in targets.items():
            robot = fleet.robots[robot_id]
            if robot_id not in stalled:
                robot.cell = target
            robot.path.append(robot.cell)
        execution.observe(t, {robot.id: robot.cell for robot in fleet.live_robots()})
    return agents, [robot.path for robot in fleet.live_robots()], t, execution


def collisions(agents, executed) -> list:
    return [v for v in validate_paths(agents, executed, check_goals=False) if v.kind == "collision"]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(seed=st.integers(0, 10_000), count=st.integers(2, 7), connectivity=st.sampled_from([4, 8]),
       radius=st.sampled_from([0.3, 0.45, 0.5]), probability=st.sampled_from([0.05, 0.2, 0.5]),
       delay_seed=st.integers(0, 1000))
def test_random_valid_plans_never_collide_under_random_delays(seed, count, connectivity, radius, probability,
                                                              delay_seed):
    instance = random_instance(seed, count, connectivity, radius)
    assume(instance is not None)
    agents, executed, ticks, execution = execute(instance, probability, delay_seed, dependencies=True)
    assert collisions(agents, executed) == []
    # No deadlock: every robot got to its plan's end.
    assert all(execution.progress[robot_id] >= len(path) - 1
               for robot_id, path in zip([a.id for a in agents], instance[3]))
    for agent, path, plan in zip(agents, executed, instance[3]):
        # The executed path is the plan with waits put in: the same cells in the same order.
        dedup = [c for k, c in enumerate(path) if k == 0 or c != path[k - 1]]
        assert dedup == [c for k, c in enumerate(plan) if k == 0 or c != plan[k - 1]]


def test_without_dependencies_delays_make_valid_plans_collide():
    found, tried = 0, 0
    for seed in range(40):
        instance = random_instance(seed, 7, 4, 0.45)
        if instance is None:
            continue
        tried += 1
        agents, executed, _, _ = execute(instance, 0.3, seed, dependencies=False)
        found += bool(collisions(agents, executed))
        # The same plans and delays with the dependency graph: safe.
        agents, executed, _, _ = execute(instance, 0.3, seed, dependencies=True)
        assert collisions(agents, executed) == []
    assert tried >= 10 and found >= 1


def test_without_stalls_the_plan_runs_by_the_clock():
    instance = next(i for i in (random_instance(s, 6, 4, 0.3) for s in range(50)) if i is not None)
    agents, executed, ticks, execution = execute(instance, 0.0, 0, dependencies=True)
    plans = instance[3]
    assert ticks == max(len(p) for p in plans) - 1
    assert all(path[:len(plan)] == plan for path, plan in zip(executed, plans))
    assert sum(execution.waited_ticks.values()) == 0


def test_a_follower_waits_for_a_stalled_leader_and_counts_it():
    grid = GridMap(("....",))
    specs = [RobotSpec("lead", (1, 0)), RobotSpec("follow", (0, 0))]
    graphs = [RobotGraph.for_robot(grid, spec) for spec in specs]
    fleet = Fleet([FleetRobot(specs[0], graphs[0], (1, 0), [(1, 0), (2, 0), (3, 0)]),
                   FleetRobot(specs[1], graphs[1], (0, 0), [(0, 0), (1, 0), (2, 0)])])
    execution = Execution(ExecutionConfig(), ["lead", "follow"])
    # The leader is stalled at tick 1: the follower would drive into it; it waits instead.
    assert execution.release(1, fleet, {"lead": 1}) == {"lead": (1, 0), "follow": (0, 0)}
    execution.observe(1, {"lead": (1, 0), "follow": (0, 0)})
    assert execution.waited_ticks == {"lead": 0, "follow": 1} and execution.delay_ticks == {"lead": 1, "follow": 0}
    assert execution.release(2, fleet, {}) == {"lead": (2, 0), "follow": (1, 0)}
    clock = Execution(ExecutionConfig(dependency_graph=False), ["lead", "follow"])
    assert clock.release(1, fleet, {"lead": 1}) == {"lead": (1, 0), "follow": (1, 0)}   # the old way: into it


def test_footprints_overlap_is_static_and_counts_touching_as_apart():
    assert footprints_overlap([(0, 0), (2, 0)], 0.3, [(1, 1), (1, -1)], 0.3)       # crossing segments
    assert not footprints_overlap([(0, 0), (1, 0)], 0.5, [(2, 0)], 0.5)             # touching only
    assert footprints_overlap([(0, 0), (1, 0)], 0.5, [(2, 0)], 0.51)
    assert not footprints_overlap([(0, 0)], 0.3, [(1, 1)], 0.3)


DENSE = {"seed": 0, "map": {"generator": "random", "width": 16, "height": 16, "obstacle_density": 0.1, "seed": 2},
         "robots": {"count": 24}, "tasks": {"initial": 24, "queued": 120, "probability": 1.0},
         "execution": {"driver": "delayed", "delay_probability": 0.1, "delay_ticks": [1, 5]}}


def dense_result(**execution):
    from tsotan_dist.config import spec_from_dict
    from tsotan_dist.runner import mission_result
    from tsotan_dist.simulator import simulate
    data = {**DENSE, "execution": {**DENSE["execution"], **execution}}
    return mission_result(simulate(spec_from_dict(data)))


def test_a_delayed_mission_is_safe_same_seed_same_result_and_says_who_was_late():
    from tsotan_dist.result_validation import executed_path_violations
    from tsotan_dist.runner import without_timings
    result = dense_result()
    assert result["completed"] and executed_path_violations(result) == []
    assert result["execution"]["driver"] == "delayed" and sum(result["execution"]["delay_ticks"].values()) > 0
    assert set(result["execution"]["waited_ticks"]) == {robot["id"] for robot in result["robots"]}
    assert without_timings(dense_result()) == without_timings(result)


def test_the_same_delays_executed_by_the_clock_collide():
    from tsotan_dist.result_validation import executed_path_violations
    result = dense_result(dependency_graph=False)
    assert any(v.kind == "collision" for v in executed_path_violations(result))
