"""The policy with errand tasks: opened tasks stay with their robot, a failed robot's opened task restarts
at its first errand, and Ω stays below the brute-force optimum after every decision."""

import numpy as np
from hypothesis import example, given, settings, strategies as st

from errand_brute import Walker, errand_optimum
from policy_support import assert_sound
from tsotan_dist import simulator
from tsotan_dist.config import spec_from_dict
from tsotan_dist.cost_source import LocalCostSource
from tsotan_dist.graphs import RobotGraph
from tsotan_dist.mission import build_mission
from tsotan_dist.policy import TsotanPolicy
from tsotan_dist.result_validation import executed_path_violations
from tsotan_dist.runner import mission_result


def _spec(map_seed, method="tsotan", robots=3, errands=(1, 3), faults=(), tasks=None):
    data = {"map": {"generator": "random", "width": 10, "height": 10, "seed": map_seed},
            "robots": {"count": robots},
            "tasks": tasks or {"initial": 3, "queued": 2, "probability": 0.3, "errands": list(errands)},
            "tsotan": {"method": method, "execution_horizon": 3, "planning_window": 6},
            "faults": [{"robot": robot, "t": t} for robot, t in faults]}
    return spec_from_dict(data)


def _optimum_now(policy, t):
    """Brute-force optimum of the policy's state at t: the robots that can take tasks, from where they
    stand, each first finishing its opened task, the other open tasks anywhere in any order."""
    robots = [r for r in policy.live_robots() if r.parked_until <= t]
    opened = {task.robot: task for task in policy.open_tasks if task.opened}
    free = [task for task in policy.open_tasks if not task.opened]
    if not robots or not (free or opened):
        return None
    walkers = []
    for robot in robots:
        graph = RobotGraph.for_robot(policy.grid, robot.spec)
        graph.set_occupied(c for c in policy.occupied if c != robot.cell)
        walkers.append(Walker(graph))
    fixed = {i: opened[r.id].remaining for i, r in enumerate(robots) if r.id in opened}
    assert set(opened) <= {r.id for r in robots}     # only a robot that can go on keeps an opened task
    return errand_optimum(walkers, [r.cell for r in robots], [task.remaining for task in free], fixed)


@settings(max_examples=14, deadline=None)
@given(seed=st.integers(0, 10_000), method=st.sampled_from(["tsotan", "complete", "greedy"]),
       fail=st.booleans())
# Found by this test: r0 fails where it blocks the only way to its handed-back task, which is then
# rejected as unreachable, and Ω kept the bound that task had raised (12 against an optimum of 3).
@example(seed=1622, method="tsotan", fail=True)
# And a one-errand task done in the step and cell of another task's last errand (the check's goal order).
@example(seed=447, method="tsotan", fail=False)
def test_omega_never_exceeds_the_brute_force_optimum_with_errands(seed, method, fail):
    setup = build_mission(_spec(seed % 7, method, faults=[("r0", 4 + seed % 9)] if fail else ()), seed)
    graphs = {r.id: RobotGraph.for_robot(setup.grid, r) for r in setup.robots}
    policy = TsotanPolicy(setup.params, setup.grid, setup.robots, LocalCostSource(graphs))
    checks, original = [], policy._reassign

    def checked(t, initial):
        entry = original(t, initial)
        optimum = _optimum_now(policy, t)
        if optimum is not None and np.isfinite(optimum):
            checks.append((t, policy.omega, optimum))
        return entry

    policy._reassign = checked
    outcome = simulator.run_mission(setup, policy, simulator.SimulatedWorld(setup))
    assert checks
    for t, omega, optimum in checks:
        assert omega <= optimum + 1e-9, (t, omega, optimum)
    result = mission_result(outcome)
    assert executed_path_violations(result) == []


def _corridor_setup(tmp_path, faults=(), method="tsotan", later=()):
    """A 12x2 corridor: r0 at (0, 0), r1 at (11, 1); one task from (2, 0) to (9, 0) then (5, 0)."""
    from tsotan_dist.config import load_config

    (tmp_path / "corridor.map").write_text("type octile\nheight 2\nwidth 12\nmap\n" + ("." * 12 + "\n") * 2)
    lines = ['[map]', 'file = "corridor.map"', '[robots]',
             '[[robots.list]]', 'id = "r0"', 'start = [0, 0]', '[[robots.list]]', 'id = "r1"', 'start = [11, 1]',
             '[tasks]', '[[tasks.list]]', 'errands = [[2, 0], [9, 0], [5, 0]]',
             *[f'[[tasks.list]]\ncell = {list(cell)}\nrelease = {t}' for cell, t in later],
             '[tsotan]', f'method = "{method}"', 'execution_horizon = 3', 'planning_window = 6']
    lines += [f'[[faults]]\nrobot = "{robot}"\nt = {t}' for robot, t in faults]
    (tmp_path / "corridor.toml").write_text("\n".join(lines) + "\n")
    return build_mission(load_config(tmp_path / "corridor.toml"), 0)


def _run(setup):
    graphs = {r.id: RobotGraph.for_robot(setup.grid, r) for r in setup.robots}
    policy = TsotanPolicy(setup.params, setup.grid, setup.robots, LocalCostSource(graphs))
    return mission_result(simulator.run_mission(setup, policy, simulator.SimulatedWorld(setup))), policy


def test_a_task_is_done_when_its_errands_are_reached_in_order(tmp_path):
    result, _ = _run(_corridor_setup(tmp_path))
    (task,) = result["tasks"]
    # r0 is 2 from the first errand (r1 is 9 away): 2, then 7 to (9, 0), then 4 back to (5, 0).
    assert task["completed_by"] == "r0" and task["completed_at"] == 13
    assert task["errands"] == [{"cell": [2, 0], "reached_at": 2}, {"cell": [9, 0], "reached_at": 9},
                               {"cell": [5, 0], "reached_at": 13}]
    assert executed_path_violations(result) == []
    assert [e["errand"] for e in result["events"] if e["type"] == "errand_reached"] == [1, 2]


def test_an_opened_task_stays_with_its_robot(tmp_path):
    # From (2, 0) on, r1 is nearer (9, 0) than r0 is, yet the opened task stays with r0 through the
    # complete reassignment a second task brings at t=3.
    _, policy = _run(_corridor_setup(tmp_path, method="complete", later=[((11, 0), 3)]))
    later = [e for e in policy.events if e.kind == "assignment" and 2 < e.t < 13]
    assert later and all(e.detail["routes"]["r0"][:1] == ["t0"] for e in later)
    assert [e.detail["robot"] for e in policy.events if e.kind == "assigned" and e.detail["task"] == "t0"] == ["r0"]
    assert policy.tasks["t0"].completed_by == "r0"


def test_a_failed_robot_hands_its_opened_task_back_restarting_at_the_first_errand(tmp_path):
    # r0 opened the task at t=2 and fails at t=4 on (4, 0), on its way to (9, 0).
    result, policy = _run(_corridor_setup(tmp_path, faults=[("r0", 4)]))
    (task,) = result["tasks"]
    assert task["restarted_at"] == [4] and task["completed_by"] == "r1"
    # r1 visits every errand again from the first, in order.
    times = [errand["reached_at"] for errand in task["errands"]]
    assert times == sorted(times) and times[0] > 4
    kinds = [e["type"] for e in result["events"]]
    assert "task_reopened" in kinds and "omega_reset" in kinds
    assert executed_path_violations(result) == []


def test_generated_errand_missions_are_sound():
    for seed in range(3):
        outcome = simulator.simulate(_spec(seed, errands=(2, 3)), seed)
        result = mission_result(outcome)
        assert_sound(result)
        assert all(len(task["errands"]) in (2, 3) for task in result["tasks"])


def test_the_check_refuses_errands_out_of_order(tmp_path):
    result, _ = _run(_corridor_setup(tmp_path))
    task = result["tasks"][0]
    task["errands"][1]["reached_at"], task["errands"][0]["reached_at"] = 2, 9
    # Twice: the errand times are out of order, and the path does not pass the errands in the order
    # of those times.
    violations = executed_path_violations(result)
    assert len(violations) == 2 and all(v.kind == "goal_order" for v in violations)
    assert any("not in order" in v.detail for v in violations)
    result, _ = _run(_corridor_setup(tmp_path))
    result["tasks"][0]["errands"][1]["reached_at"] = 8
    (violation,) = executed_path_violations(result)
    assert "was at [8, 0]" in violation.detail


def test_the_check_orders_a_robots_goals_by_when_it_reached_them(tmp_path):
    # A one-errand task done in the step and on the cell where another task's last errand is reached
    # (seed 447 of the property above) is listed first: the robot's goals still follow its path.
    result, _ = _run(_corridor_setup(tmp_path))
    (task,) = result["tasks"]
    same_step = {"id": "t9", "cell": [5, 0], "status": "completed", "completed_by": "r0",
                 "completed_at": task["completed_at"]}
    result["tasks"].insert(0, same_step)
    assert executed_path_violations(result) == []
