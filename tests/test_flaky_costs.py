"""The policy against a cost source that loses replies: the mission completes, paths stay safe,
each open task stays on at most one route, and Ω stays a proof (tsotan_dist/flaky_costs.py)."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from tsotan_dist.config import spec_from_dict
from tsotan_dist.cost_source import LocalCostSource
from tsotan_dist.flaky_costs import FlakyCostSource
from tsotan_dist.graphs import RobotGraph
from tsotan_dist.mission import build_mission
from tsotan_dist.policy import TsotanPolicy
from tsotan_dist.runner import mission_result, run_mission
from tsotan_dist.simulator import SimulatedWorld, simulate

from policy_support import RecordingSource, assert_sound, brute_force_makespan, tiny_mission

# Map side and task counts per team size: small enough for a test, dense enough to interact.
SIZES = {6: (16, 6, 6), 12: (20, 10, 10), 25: (26, 20, 20), 50: (34, 40, 30)}


def fleet_spec(robots: int, method: str = "tsotan") -> dict:
    side, initial, queued = SIZES[robots]
    return {"map": {"generator": "random", "width": side, "height": side, "obstacle_density": 0.1, "seed": 5},
            "robots": {"count": robots}, "tasks": {"initial": initial, "queued": queued, "probability": 0.5},
            "tsotan": {"method": method, "execution_horizon": 5, "planning_window": 10}}


def flaky_mission(spec: dict, seed: int, loss: float, stall: float):
    setup = build_mission(spec_from_dict(spec), seed)
    graphs = {r.id: RobotGraph.for_robot(setup.grid, r) for r in setup.robots}
    source = FlakyCostSource(LocalCostSource(graphs), np.random.default_rng(seed), loss=loss, stall=stall)
    policy = TsotanPolicy(setup.params, setup.grid, setup.robots, source)
    return mission_result(run_mission(setup, policy, SimulatedWorld(setup))), source


def test_flaky_source_is_seeded_and_loses_about_its_share():
    setup = build_mission(spec_from_dict(fleet_spec(12)), 1)
    graphs = {r.id: RobotGraph.for_robot(setup.grid, r) for r in setup.robots}
    policy = TsotanPolicy(setup.params, setup.grid, setup.robots, LocalCostSource(graphs))
    from tsotan_dist.cost_source import CostRequest, RouteStart
    request = CostRequest(1, (setup.releases[0].cell,), {r.id: RouteStart(r.start) for r in setup.robots})
    runs = []
    for _ in range(2):
        source = FlakyCostSource(policy.cost_source, np.random.default_rng(7), loss=0.3)
        runs.append([sorted(source.gather(request)) for _ in range(50)])
    assert runs[0] == runs[1]
    answered = sum(len(r) for r in runs[0])
    assert 0.6 * 600 < answered < 0.8 * 600     # 12 robots x 50 gathers, 30 % lost


def test_flaky_source_refuses_bad_parameters():
    with pytest.raises(ValueError, match="loss"):
        FlakyCostSource(LocalCostSource({}), np.random.default_rng(0), loss=1.5)
    with pytest.raises(ValueError, match="stall_rounds"):
        FlakyCostSource(LocalCostSource({}), np.random.default_rng(0), stall_rounds=0)


@settings(max_examples=16, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robots=st.sampled_from(sorted(SIZES)), seed=st.integers(0, 10_000),
       loss=st.floats(0.0, 0.6), stall=st.floats(0.0, 0.3), method=st.sampled_from(["tsotan", "complete"]))
def test_lost_replies_never_break_the_mission(robots, seed, loss, stall, method):
    result, _ = flaky_mission(fleet_spec(robots, method), seed, loss, stall)
    assert_sound(result)
    gathers = result["gathers"]
    assert gathers["count"] >= len(result["bounds"]) and gathers["missing_replies"] <= gathers["asked"]


def test_a_missing_reply_keeps_the_route_and_defers_the_complete_reassignment():
    """12 robots, half their replies lost: missing robots keep their tasks, Ω is never raised from a
    part of the team, and the complete reassignments that ran had every robot's costs."""
    result, source = flaky_mission(fleet_spec(12), seed=3, loss=0.5, stall=0.0)
    assert source.lost > 0 and result["gathers"]["with_missing"] > 0
    partly = [b for b in result["bounds"] if b["missing"]]
    assert partly
    assert all(b["decision"] != "complete" for b in partly)
    assert any("deferred" in b["reason"] or b["decision"] == "initial" for b in partly)
    assert [e for e in result["events"] if e["type"] == "costs_missing"]


def test_with_every_reply_the_flaky_source_changes_nothing():
    spec = fleet_spec(6)
    clean = mission_result(simulate(spec_from_dict(spec), seed=2))
    flaky, _ = flaky_mission(spec, seed=2, loss=0.0, stall=0.0)
    assert flaky["robots"] == clean["robots"] and flaky["tasks"] == clean["tasks"]
    assert flaky["gathers"]["missing_replies"] == 0


@settings(max_examples=16, deadline=None)
@given(seed=st.integers(0, 10_000), loss=st.floats(0.0, 0.7), method=st.sampled_from(["tsotan", "complete"]))
def test_omega_never_exceeds_the_whole_teams_optimum_when_replies_are_lost(seed, loss, method):
    """Brute force over every robot's matrix (the lost ones too): Ω is never above that optimum."""
    setup, graphs = tiny_mission(seed, method, robots=3)
    full = RecordingSource(LocalCostSource(graphs))
    policy = TsotanPolicy(setup.params, setup.grid, setup.robots,
                          FlakyCostSource(full, np.random.default_rng(seed), loss=loss))
    checks = []
    original = policy._reassign

    def checked(t, initial):
        before = len(full.rounds)
        entry = original(t, initial)
        if len(full.rounds) > before:
            request, matrices = full.rounds[-1]
            checks.append((policy.omega, brute_force_makespan([np.asarray(matrices[r]) for r in request.starts])))
        return entry

    policy._reassign = checked
    result = mission_result(run_mission(setup, policy, SimulatedWorld(setup)))
    assert result["completed"]
    assert checks
    for omega, optimum in checks:
        assert omega <= optimum + 1e-9
