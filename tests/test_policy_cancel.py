"""Cancelling tasks in the policy: outcomes, routes, the result, and Ω kept a proof."""

import numpy as np
from hypothesis import given, settings, strategies as st

from tsotan_dist.config import spec_from_dict
from tsotan_dist.cost_source import LocalCostSource
from tsotan_dist.graphs import RobotGraph
from tsotan_dist.mission import build_mission
from tsotan_dist.policy import TsotanPolicy
from tsotan_dist.runner import mission_result, run_mission
from tsotan_dist.simulator import SimulatedWorld

from policy_support import RecordingSource, brute_force_makespan, optimum_now, tiny_mission

CORRIDOR = "." * 22   # one row, x = 0..21


def corridor(tmp_path, tasks, method="tsotan"):
    (tmp_path / "corridor.map").write_text(f"type octile\nheight 1\nwidth 22\nmap\n{CORRIDOR}\n")
    return build_mission(spec_from_dict({
        "map": {"file": "corridor.map"},
        "robots": {"radius": 0.3, "list": [{"id": "r0", "start": [0, 0]}, {"id": "r1", "start": [21, 0]}]},
        "tasks": {"list": [{"id": task_id, "cell": [x, 0], "release": release} for task_id, x, release in tasks]},
        "tsotan": {"method": method, "gamma": 1.5, "mu": 1.0, "execution_horizon": 5, "planning_window": 10},
    }, tmp_path))


def policy_for(setup, source=None):
    graphs = {r.id: RobotGraph.for_robot(setup.grid, r) for r in setup.robots}
    return TsotanPolicy(setup.params, setup.grid, setup.robots, source or LocalCostSource(graphs))


def test_cancel_outcomes(tmp_path):
    setup = corridor(tmp_path, [])
    policy = policy_for(setup)
    policy.add_task("a", (10, 0), 0)
    policy.add_task("b", (1, 0), 0)
    policy.add_task("wall", (30, 0), 0)              # outside the map: rejected
    policy.begin(0)
    policy.observe(1, {"r0": (1, 0), "r1": (20, 0)})   # r0 completes b
    assert policy.tasks["b"].status == "completed"
    assert policy.cancel("b", 1) == "done"
    assert policy.cancel("nope", 1) == "unknown"
    assert policy.cancel("wall", 1) == "unknown"
    assert policy.cancel("a", 1) == "cancelled"
    assert policy.cancel("a", 2) == "cancelled"      # asking again is harmless
    assert [e.kind for e in policy.events].count("task_cancelled") == 1
    assert policy.tasks["a"].cancelled_at == 1 and policy.tasks["a"].robot is None
    assert all("a" not in robot.route for robot in policy.robots.values())
    assert "a" not in policy.unassigned


def test_a_cancelled_pending_task_leaves_the_pool(tmp_path):
    setup = corridor(tmp_path, [])
    policy = policy_for(setup)
    policy.add_task("a", (10, 0), 0)
    policy.begin(0)
    policy.add_task("late", (5, 0), 1)
    assert policy.cancel("late", 1) == "cancelled"
    policy.end_window(1)
    assert all("late" not in robot.route for robot in policy.robots.values())
    assert policy.tasks["late"].status == "cancelled"


def test_omega_restarts_when_a_cancellation_lowers_the_optimum(tmp_path):
    """r0 -> x=10 (10 moves), r1 -> x=20 (1 move): Ω = 10. Without task a the optimum is 1, so an
    Ω kept at 10 (or 10 - elapsed) would no longer be a lower bound."""
    setup = corridor(tmp_path, [])
    policy = policy_for(setup)
    policy.add_task("a", (10, 0), 0)
    policy.add_task("b", (20, 0), 0)
    policy.begin(0)
    assert policy.omega == 10
    policy.observe(1, {"r0": (1, 0), "r1": (21, 0)})
    policy.cancel("a", 1)
    policy.end_window(1)
    assert policy.omega <= optimum_now(policy, setup.grid, 1) + 1e-9
    kinds = [e.kind for e in policy.events]
    assert "omega_reset" in kinds and "invariant_violated" not in kinds   # no repair was needed


def test_an_assigned_task_cancelled_is_never_reached_and_is_cancelled_in_the_result(tmp_path):
    # r0 is sent to x=10 then x=14 (r1, at 21, takes x=18); x=10 is cancelled while r0 is on its way.
    setup = corridor(tmp_path, [("a", 10, 0), ("b", 14, 0), ("c", 18, 0)])
    policy = policy_for(setup)
    outcome = run_mission(setup, policy, SimulatedWorld(setup, cancellations={3: ["a"]}))
    result = mission_result(outcome)
    tasks = {task["id"]: task for task in result["tasks"]}
    assert tasks["a"] == {"id": "a", "cell": [10, 0], "released_at": 0, "status": "cancelled", "cancelled_at": 3}
    assert tasks["b"]["status"] == tasks["c"]["status"] == "completed"
    assert result["completed"]
    assert not [e for e in result["events"] if e["type"] == "task_completed" and e["task"] == "a"]
    cancelled = [e for e in result["events"] if e["type"] == "task_cancelled"]
    assert cancelled == [{"t": 3, "type": "task_cancelled", "task": "a", "robot": "r0"}]
    # The cancellation was urgent: a decision at t=3 re-planned r0 without a.
    assert any(bound["t"] == 3 for bound in result["bounds"])


def test_the_single_robot_step_reorders_a_route_a_cancellation_shortened(tmp_path):
    """r0 at x=0 holds [far, near-left...]: once `mid` goes, visiting the rest in the old order is
    worse than the best order, which the next round takes."""
    setup = corridor(tmp_path, [])
    policy = policy_for(setup)
    robot = policy.robots["r0"]
    policy.fail("r1", 0)
    for task_id, x in (("p", 8, ), ("q", 2), ("mid", 5)):
        policy.add_task(task_id, (x, 0), 0)
    policy.begin(0)
    robot.route = ["p", "mid", "q"]                # a poor order kept from before (x=8, then 5, then 2)
    for task_id in robot.route:
        policy.tasks[task_id].status, policy.tasks[task_id].robot = "assigned", "r0"
    policy.unassigned = []
    policy.cancel("mid", 0)
    policy.end_window(0)
    assert robot.route == ["q", "p"]


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000), method=st.sampled_from(["tsotan", "complete", "greedy"]),
       picks=st.lists(st.tuples(st.integers(1, 30), st.integers(0, 9)), min_size=1, max_size=4))
def test_omega_never_exceeds_the_optimum_after_random_cancellations(seed, method, picks):
    setup, graphs = tiny_mission(seed, method, queued=3)
    ids = [release.id for release in setup.releases]
    cancels: dict[int, list[str]] = {}
    for t, k in picks:
        cancels.setdefault(t, []).append(ids[k % len(ids)])
    source = RecordingSource(LocalCostSource(graphs))
    policy = TsotanPolicy(setup.params, setup.grid, setup.robots, source)
    checks = []
    original_reassign, original_cancel = policy._reassign, policy.cancel

    def checked(t, initial):
        before = len(source.rounds)
        original_reassign(t, initial)
        if len(source.rounds) > before:
            request, matrices = source.rounds[-1]
            costs = [np.asarray(matrices[r]) for r in request.starts if r in matrices]
            if all(np.isfinite(c[0, 1:]).any() for c in costs):
                checks.append((t, policy.omega, brute_force_makespan(costs)))

    def cancel(task_id, t):
        outcome = original_cancel(task_id, t)
        optimum = optimum_now(policy, setup.grid, t)
        if optimum is not None:
            # Mid-window, Ω bounds the makespan from the window's start: t - window_start of it are gone.
            checks.append((t, policy.omega - (t - policy.window_start), optimum))
        return outcome

    policy._reassign, policy.cancel = checked, cancel
    outcome = run_mission(setup, policy, SimulatedWorld(setup, cancellations=cancels))
    assert outcome.stopped is None
    for t, omega, optimum in checks:
        assert omega <= optimum + 1e-9, (t, omega, optimum)
    for task in policy.tasks.values():
        assert task.status in ("completed", "cancelled", "rejected")
        if task.status == "cancelled":
            assert not [e for e in policy.events if e.kind == "task_completed" and e.detail["task"] == task.id]
