"""Complete reassignments solved in the background (tsotan_dist/background.py) and weighed late by the policy.

A window's budget rarely leaves a small problem unproven, so these tests stand in a solver that needs
longer than any decision-ahead budget: below `NEEDS_S` it returns the routes it was given (or every
task on the first robot) with nothing proven beyond the bound it was told. The background solve
is the real one, with the full `solve_time_limit_s`.
"""

import contextlib
import dataclasses
import io
import math
import time

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import tsotan_dist.policy as policy_module
from tsotan_dist.assignment.problem import make_result
from tsotan_dist.background import BackgroundSolve, SolverProcess, late_bound, read_frame, write_frame
from tsotan_dist.config import spec_from_dict
from tsotan_dist.cost_source import LocalCostSource
from tsotan_dist.graphs import RobotGraph
from tsotan_dist.mission import build_mission
from tsotan_dist.policy import TsotanPolicy
from tsotan_dist.realtime import ChargedDecisions, ThreadedDecisions
from tsotan_dist.runner import StepInputs, apply_step, mission_result, run_mission
from tsotan_dist.simulator import SimulatedWorld, simulate

from policy_support import assert_sound, optimum_now, tiny_mission
from test_realtime import SMALL, TickingClock

NEEDS_S = 1.0
real_solve = policy_module.solve


def slow_solver(problem, mu=1.0, time_limit_s=10.0, lower=None, upper=None, hint=None, **options):
    if time_limit_s >= NEEDS_S:
        return real_solve(problem, mu=mu, time_limit_s=time_limit_s, lower=lower, upper=upper, hint=hint, **options)
    routes = hint if hint is not None else [list(range(1, problem.n_tasks + 1))] + [[]] * (problem.n_robots - 1)
    return make_result(problem, routes, lower or 0.0, time_limit_s, "out of budget")


@contextlib.contextmanager
def needing_longer():
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(policy_module, "solve", slow_solver)
        yield


def test_late_bound_subtracts_the_elapsed_timesteps_and_never_lowers_omega():
    assert late_bound(3.0, 10.0, 4) == 6.0
    assert late_bound(8.0, 10.0, 4) == 8.0
    assert late_bound(2.0, 5.0, 9) == 2.0


def started(seed: int):
    """A mission (method complete: every window is a complete reassignment) after its initial
    assignment, deciding like a fork made ahead: solves get 0.1 s (`needing_longer` leaves them unproven), a
    background solve as long as it needs (no wall-clock cap: its answer does not depend on the machine's load)."""
    setup, graphs = tiny_mission(seed, "complete", robots=3, queued=0)
    policy = TsotanPolicy(setup.params, setup.grid, setup.robots, LocalCostSource(graphs))
    world = SimulatedWorld(setup)
    apply_step(policy, StepInputs(0, {}, tuple(world.releases(0))))
    policy.begin(0)
    policy.background_limit_s = math.inf
    policy.params = dataclasses.replace(policy.params, solve_time_limit_s=0.1)
    return setup, policy, world


def add_far_task(policy, task_id: str, t: int) -> None:
    """A task released at t on the free cell farthest from every robot (so it is open for a while)."""
    robots = [r.cell for r in policy.live_robots()]
    cell = max(policy.grid.free_cells(), key=lambda c: min(abs(c[0] - x) + abs(c[1] - y) for x, y in robots))
    policy.add_task(task_id, cell, t)


def walk(policy, world, frm: int, to: int) -> None:
    """The robots follow their plans from timestep frm + 1 to `to`."""
    for t in range(frm + 1, to + 1):
        policy.observe(t, world.step(t, {r.id: policy.planned_cell(r.id, t) for r in policy.live_robots()}, policy))


def decided_in_the_background(seed: int = 4):
    """The first window's complete reassignment at t = 3 asks for a background solve; it is solved."""
    setup, policy, world = started(seed)
    walk(policy, world, 0, 3)
    add_far_task(policy, "n3", 3)
    with needing_longer():
        policy.end_window(3)
    job = policy.background_request
    assert job is not None and job.t == 3
    return setup, policy, world, job, job.solve()


def test_an_unproven_complete_reassignment_asks_for_a_background_solve_and_a_proven_one_does_not():
    setup, policy, world, job, answer = decided_in_the_background()
    assert set(job.robots) == {r.id for r in policy.live_robots()}
    assert job.upper > job.mu * job.omega           # it was unproven
    assert answer.makespan <= job.upper and answer.lower_bound >= job.omega
    policy.background_request = None
    walk(policy, world, 3, 6)
    add_far_task(policy, "n6", 6)
    # The real solver, with a budget no busy machine exhausts (still below the background's): it proves it.
    policy.params = dataclasses.replace(policy.params, solve_time_limit_s=1e6)
    policy.end_window(6)
    assert policy.bounds[-1]["t"] == 6 and policy.bounds[-1]["decision"] == "complete"
    assert policy.background_request is None


def test_a_better_background_answer_is_adopted_with_its_bound_less_the_elapsed_timesteps():
    setup, policy, world, job, answer = decided_in_the_background()
    walk(policy, world, 3, 6)
    add_far_task(policy, "late", 6)             # a task added meanwhile
    policy.background_answer = (job, answer)
    policy.end_window(6)
    verdict = policy.background_verdict
    assert verdict["adopted"], verdict
    assert verdict["makespan"] < verdict["in_force"]
    assert policy.omega >= answer.lower_bound - 3 - 1e-9
    # The window still decides from the adopted routes: with method complete, a complete reassignment.
    entry = policy.bounds[-1]
    assert entry["decision"] == "complete" and entry["reason"].startswith("background complete reassignment")
    assert entry["background"]["from_t"] == 3
    assert [e for e in policy.events if e.kind == "background_adopted"]
    # Every open task is on exactly one route, the new one too; done ones on none.
    routed = [task_id for robot in policy.live_robots() for task_id in robot.route]
    assert sorted(routed) == sorted(task.id for task in policy.open_tasks)
    assert "late" in routed and not policy.unassigned


def test_an_answer_whose_robot_failed_since_is_discarded_with_its_bound():
    setup, policy, world, job, answer = decided_in_the_background()
    walk(policy, world, 3, 5)
    policy.fail("r1", 5)
    walk(policy, world, 5, 6)
    policy.background_answer = (job, answer)
    policy.end_window(6)
    verdict = policy.background_verdict
    assert not verdict["adopted"] and "r1" in verdict["why_not"], verdict
    assert [e for e in policy.events if e.kind == "background_discarded"]
    # The bound was not taken: Ω is what this window alone proves (never above the brute-force optimum).
    assert policy.omega <= optimum_now(policy, setup.grid, 6) + 1e-9


def test_an_answer_no_better_than_the_plan_in_force_is_discarded_but_its_bound_is_taken():
    setup, policy, world, job, answer = decided_in_the_background()
    # The answer is the plan in force itself: it cannot beat it.
    position = {task_id: k + 1 for k, task_id in enumerate(job.tasks)}
    in_force = [tuple(position[task_id] for task_id in policy.robots[robot].route) for robot in job.robots]
    same = make_result(job.problem, in_force, answer.lower_bound, 0.0, "same")
    walk(policy, world, 3, 6)
    policy.background_answer = (job, same)
    policy.end_window(6)
    verdict = policy.background_verdict
    assert not verdict["adopted"] and "does not beat" in verdict["why_not"], verdict
    assert policy.omega >= same.lower_bound - 3 - 1e-9


def test_the_solver_process_solves_and_reports_failures():
    setup, policy, world, job, answer = decided_in_the_background()
    solver = SolverProcess()
    try:
        solver.submit(job)
        with pytest.raises(RuntimeError, match="already running"):
            solver.submit(job)
        got = None
        while got is None:
            solver._thread.join(30)
            got = solver.answer()
        assert got.makespan == answer.makespan and got.lower_bound == answer.lower_bound
        broken = BackgroundSolve(job.t, job.problem, job.robots, job.tasks, job.omega, job.upper,
                                 ((1,),) + ((),) * (len(job.robots) - 1), job.mu, job.time_limit_s)
        solver.submit(broken)
        solver._thread.join(30)
        with pytest.raises(RuntimeError, match="background solve failed"):
            solver.answer()
    finally:
        solver.close()


def test_simulate_adopts_a_background_answer_and_stays_sound():
    """`simulate` deciding ahead, with its wall clocks replaced by ticking ones (the policy's and the one
    that charges a background solve its ticks), so that when an answer comes back does not depend on the
    machine's load."""
    spec = spec_from_dict({**SMALL, "tsotan": {**SMALL["tsotan"], "gamma": 1.0},
                           "mission": {"decisions": "ahead", "step_s": 0.05}})
    setup = build_mission(spec, 0)
    graphs = {r.id: RobotGraph.for_robot(setup.grid, r) for r in setup.robots}
    policy = TsotanPolicy(setup.params, setup.grid, setup.robots, LocalCostSource(graphs), clock=TickingClock(1e-3))
    with needing_longer():
        result = mission_result(run_mission(setup, policy, SimulatedWorld(setup),
                                            ahead=ChargedDecisions(setup.mission.step_s, clock=TickingClock(0.01))))
    assert_sound(result)
    background = result["clock"]["background"]
    assert background["started"] >= 1 and background["adopted"] >= 1 and background["gained"] > 0, background
    kinds = [e["type"] for e in result["events"]]
    assert "background_started" in kinds and "background_adopted" in kinds
    adopted = [b for b in result["bounds"] if b.get("background", {}).get("adopted")]
    assert adopted and all(b["background"]["makespan"] < b["background"]["in_force"] for b in adopted)
    # Adopted, the routes are the plan the window decides from: kept (decision "background") unless O > γ·Ω.
    assert all(b["decision"] in ("background", "complete") for b in adopted)


def test_lockstep_never_solves_in_the_background():
    with needing_longer():
        result = mission_result(simulate(spec_from_dict({**SMALL, "tsotan": {**SMALL["tsotan"], "gamma": 1.0}}),
                                         seed=0))
    assert result["clock"]["background"] == {"started": 0, "adopted": 0, "discarded": 0, "gained": 0.0}


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), slowness=st.sampled_from([1e-4, 0.03, 0.3]),
       method=st.sampled_from(["tsotan", "complete"]))
def test_omega_with_background_bounds_adopted_late_never_exceeds_the_optimum(seed, slowness, method):
    """Brute force over the real state after every splice, background bounds taken late among them."""
    setup, graphs = tiny_mission(seed, method, robots=2, queued=3, probability=0.4)
    policy = TsotanPolicy(setup.params, setup.grid, setup.robots, LocalCostSource(graphs))
    checks = []

    def check(snapshot):
        optimum = optimum_now(policy, setup.grid, snapshot["t"])
        if optimum is not None:
            checks.append((policy.omega, optimum))

    with needing_longer():
        # The background solve is timed on a clock whose every reading is `slowness` s after the last:
        # its answer comes back 1 or 3 ticks of 0.1 s later, and is weighed at the next window end.
        run_mission(setup, policy, SimulatedWorld(setup), check,
                    ahead=ChargedDecisions(0.1, clock=TickingClock(slowness)))
    for omega, optimum in checks:
        assert omega <= optimum + 1e-9


class PacedWorld(SimulatedWorld):
    """The simulator on a wall clock: timestep t is not taken before t × tick_s seconds have passed."""

    def __init__(self, setup, tick_s: float) -> None:
        super().__init__(setup)
        self.tick_s, self.began = tick_s, time.perf_counter()

    def step(self, t, planned, policy):
        time.sleep(max(0.0, self.began + t * self.tick_s - time.perf_counter()))
        return super().step(t, planned, policy)


class AnsweredWithinAWindow(ThreadedDecisions):
    """The real process, but an answer not back one window (execution horizon) after its solve started is
    awaited then: on a busy machine the child's start-up alone can outlast a short mission, and the test
    would judge the load, not the weighing."""

    def start_solve(self, t, job):
        self.asked_at = t
        super().start_solve(t, job)

    def solved(self, t):
        if self._solver.busy and t >= self.asked_at + SMALL["tsotan"]["execution_horizon"]:
            self._solver._thread.join()
        return super().solved(t)


def test_on_a_wall_clock_the_background_solve_runs_in_its_process_and_is_weighed():
    spec = spec_from_dict({**SMALL, "tasks": {"initial": 5, "queued": 15, "probability": 0.4},
                           "tsotan": {**SMALL["tsotan"], "gamma": 1.0}})
    setup = build_mission(spec, 0)
    graphs = {r.id: RobotGraph.for_robot(setup.grid, r) for r in setup.robots}
    policy = TsotanPolicy(setup.params, setup.grid, setup.robots, LocalCostSource(graphs))
    with needing_longer():
        result = mission_result(run_mission(setup, policy, PacedWorld(setup, 0.05), ahead=AnsweredWithinAWindow(0.05)))
    assert_sound(result)
    background = result["clock"]["background"]
    # The child process starts at the first solve; its answer is back within a window (awaited if late).
    assert background["started"] >= 1 and background["adopted"] + background["discarded"] >= 1, background


def test_a_job_and_its_answer_cross_the_pipe_as_data_not_objects():
    setup, policy, world, job, answer = decided_in_the_background()
    stream = io.BytesIO()
    header, matrices = job.to_frame()
    matrices[0] = matrices[0].copy()
    matrices[0][0, 1] = np.inf        # an unreachable task stays unreachable on the other side
    write_frame(stream, header, matrices)
    stream.seek(0)
    back = BackgroundSolve.from_frame(*read_frame(stream))
    assert (back.t, back.robots, back.tasks, back.hint, back.mu) == (job.t, job.robots, job.tasks, job.hint, job.mu)
    assert all(np.array_equal(a, b) for a, b in zip(back.problem.costs, matrices))
    assert back.problem.idle_cost == job.problem.idle_cost
    truncated = io.BytesIO(stream.getvalue()[:-1])
    with pytest.raises(EOFError):
        read_frame(truncated)
