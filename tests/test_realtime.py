"""Decisions made ahead, beside execution (tsotan_dist/realtime.py), in the simulator's charged model."""

import itertools

import pytest
from hypothesis import given, settings, strategies as st

from tsotan_dist.config import ConfigError, spec_from_dict
from tsotan_dist.cost_source import LocalCostSource
from tsotan_dist.graphs import RobotGraph
from tsotan_dist.mission import build_mission
from tsotan_dist.policy import TsotanPolicy
from tsotan_dist.realtime import ChargedDecisions, ThreadedDecisions
from tsotan_dist.result_validation import executed_path_violations
from tsotan_dist.runner import mission_result, run_mission
from tsotan_dist.simulator import SimulatedWorld, simulate

from policy_support import assert_sound, optimum_now, tiny_mission

SMALL = {"map": {"generator": "random", "width": 16, "height": 16, "seed": 2, "obstacle_density": 0.1},
         "robots": {"count": 4}, "tasks": {"initial": 5, "queued": 8, "probability": 0.4},
         "tsotan": {"execution_horizon": 5, "planning_window": 10}}


class TickingClock:
    """A policy clock on which every reading is `step` seconds after the previous one."""

    def __init__(self, step: float) -> None:
        self.readings = itertools.count()
        self.step = step

    def __call__(self) -> float:
        return next(self.readings) * self.step


def run_ahead(spec: dict, seed: int, clock=None, world=None, step_s: float = 0.1):
    setup = build_mission(spec_from_dict(spec), seed)
    graphs = {r.id: RobotGraph.for_robot(setup.grid, r) for r in setup.robots}
    policy = TsotanPolicy(setup.params, setup.grid, setup.robots, LocalCostSource(graphs),
                          **({"clock": clock} if clock else {}))
    outcome = run_mission(setup, policy, world or SimulatedWorld(setup), ahead=ChargedDecisions(step_s))
    return mission_result(outcome)


def test_fast_decisions_are_never_late_and_cost_little_makespan():
    lockstep = mission_result(simulate(spec_from_dict(SMALL), seed=1))
    ahead = run_ahead(SMALL, 1, clock=TickingClock(1e-4))
    assert_sound(ahead)
    assert ahead["clock"]["late_ticks"] == 0 and ahead["clock"]["ticks"] == ahead["makespan"]
    # Tasks released after a decision started wait for the next one: a little later, never much.
    assert lockstep["makespan"] <= ahead["makespan"] <= 1.3 * lockstep["makespan"]


def test_slow_decisions_hold_the_fleet_and_count_late_ticks():
    """Every clock reading 0.2 s apart: each decision costs several ticks of 0.1 s, more than T_e allows
    when the lead is still unknown, so some ticks are late; robots stand still then, safely."""
    result = run_ahead(SMALL, 1, clock=TickingClock(0.2))
    assert_sound(result)
    assert result["clock"]["late_ticks"] > 0


def test_a_failure_during_a_decision_holds_everyone_and_the_mission_goes_on():
    spec = {**SMALL, "faults": [{"robot": "r1", "t": 7}, {"robot": "r2", "t": 13}]}
    result = run_ahead(spec, 3, clock=TickingClock(0.05))
    assert result["completed"]
    assert executed_path_violations(result) == []
    failed = {r["id"]: r["failed_at"] for r in result["robots"] if r["failed_at"] is not None}
    assert failed == {"r1": 7, "r2": 13}
    assert all(t["status"] == "completed" or t.get("reason", "").startswith("unreachable") for t in result["tasks"])


class StrayingWorld(SimulatedWorld):
    """Robot r0 does not move at timestep `stray_at` (it stays where it was), the timestep a decision
    made ahead is for: that decision assumed it moved and must not be used."""

    def __init__(self, setup, stray_at: int) -> None:
        super().__init__(setup)
        self.stray_at = stray_at

    def step(self, t, planned, policy):
        cells = dict(planned)
        if t == self.stray_at:
            cells["r0"] = policy.robots["r0"].cell
        return cells


def test_a_robot_off_its_plan_makes_the_decision_start_over_from_where_it_is():
    setup = build_mission(spec_from_dict(SMALL), 1)
    graphs = {r.id: RobotGraph.for_robot(setup.grid, r) for r in setup.robots}
    policy = TsotanPolicy(setup.params, setup.grid, setup.robots, LocalCostSource(graphs), clock=TickingClock(1e-4))
    result = mission_result(run_mission(setup, policy, StrayingWorld(setup, stray_at=5),
                                        ahead=ChargedDecisions(0.1)))
    assert result["completed"]
    assert executed_path_violations(result) == []
    r0 = next(r for r in result["robots"] if r["id"] == "r0")
    assert r0["path"][4] == r0["path"][5] == r0["path"][6]     # it stayed, and the fleet stood still a tick
    # The decision for t = 5 assumed r0 moved; it was dropped and made again from the real state.
    assert result["clock"]["late_ticks"] >= 1


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), slowness=st.sampled_from([1e-4, 0.03, 0.2]),
       method=st.sampled_from(["tsotan", "complete"]))
def test_omega_decided_ahead_never_exceeds_the_optimum(seed, slowness, method):
    """Brute force over the real state whenever a decision is spliced in: Ω is never above it."""
    setup, graphs = tiny_mission(seed, method, queued=3, probability=0.4)
    policy = TsotanPolicy(setup.params, setup.grid, setup.robots, LocalCostSource(graphs),
                          clock=TickingClock(slowness))
    checks = []

    def check(snapshot):
        optimum = optimum_now(policy, setup.grid, snapshot["t"])
        if optimum is not None:
            checks.append((policy.omega, optimum))

    run_mission(setup, policy, SimulatedWorld(setup), check, ahead=ChargedDecisions(0.1))
    for omega, optimum in checks:
        assert omega <= optimum + 1e-9


def test_ahead_and_planning_costs_time_do_not_go_together():
    with pytest.raises(ConfigError, match="planning_costs_time"):
        spec_from_dict({**SMALL, "mission": {"decisions": "ahead", "planning_costs_time": True}})
    with pytest.raises(ConfigError, match="decisions"):
        spec_from_dict({**SMALL, "mission": {"decisions": "sometimes"}})


def test_simulate_decides_ahead_when_asked():
    result = mission_result(simulate(spec_from_dict({**SMALL, "mission": {"decisions": "ahead", "step_s": 0.05}}),
                                     seed=2))
    assert_sound(result)
    assert result["clock"]["ticks"] == result["makespan"]


def test_threaded_decisions_run_beside_the_caller_and_pass_errors_on():
    import threading
    gate = threading.Event()
    runner = ThreadedDecisions(0.1)
    runner.start(0, lambda: gate.wait(5) and 0.0)
    assert not runner.ready(1)
    gate.set()
    runner.wait()
    assert runner.ready(2)

    def broken():
        raise RuntimeError("solver died")
    runner.start(3, broken)
    with pytest.raises(RuntimeError, match="solver died"):
        runner.wait()
    with pytest.raises(ValueError):
        ThreadedDecisions(0.0)
