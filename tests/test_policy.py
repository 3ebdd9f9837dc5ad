"""The TSOTAN policy on tiny missions whose decisions can be checked by hand."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tsotan_dist.config import spec_from_dict
from tsotan_dist.simulator import simulate
from tsotan_dist.runner import mission_result
from tsotan_dist.shared_block import SharedBlockMatrix

from policy_support import RecordingSource, brute_force_makespan, tiny_mission

CORRIDOR = "." * 22   # one row, x = 0..21


def corridor_mission(tmp_path, second_task_x, method="tsotan"):
    """Paper Fig. 3 in one dimension: r0 at x=0 takes the task at x=10 (r1 at x=21 is one step
    farther); at t=5 a second task appears either just ahead of r0 (x=12) or behind it (x=0)."""
    (tmp_path / "corridor.map").write_text(f"type octile\nheight 1\nwidth 22\nmap\n{CORRIDOR}\n")
    return spec_from_dict({
        "map": {"file": "corridor.map"},
        "robots": {"radius": 0.3, "list": [{"id": "r0", "start": [0, 0]}, {"id": "r1", "start": [21, 0]}]},
        "tasks": {"list": [{"cell": [10, 0], "release": 0}, {"cell": [second_task_x, 0], "release": 5}]},
        "tsotan": {"method": method, "gamma": 1.5, "mu": 1.0, "execution_horizon": 5, "planning_window": 10},
    }, tmp_path)


def test_partial_within_gamma_omega_is_kept(tmp_path):
    result = mission_result(simulate(corridor_mission(tmp_path, 12)))
    initial, check = result["bounds"][:2]
    assert initial == {**initial, "t": 0, "omega": 10, "assignment_makespan": 10, "decision": "initial"}
    # After 5 steps Ω = 10 - 5 = 5, raised to the reach bound 7 (x=12 is 7 from r0 at x=5);
    # appending x=12 to r0 gives O = 5 + 2 = 7 <= 1.5 * 7.
    assert check["t"] == 5 and check["decision"] == "partial"
    assert check["omega"] == 7 and check["assignment_makespan"] == 7
    assert result["reassignments"] == {"partial": 1, "complete": 0, "greedy": 0}
    done = {t["cell"][0]: (t["completed_by"], t["completed_at"]) for t in result["tasks"]}
    assert done == {10: ("r0", 10), 12: ("r0", 12)}
    assert result["makespan"] == 12


def test_partial_beyond_gamma_omega_triggers_complete(tmp_path):
    result = mission_result(simulate(corridor_mission(tmp_path, 0)))
    check = result["bounds"][1]
    # Appending x=0 to r0 (at x=5, still going to x=10) gives O = 5 + 10 = 15 > 1.5 * 5, so the
    # complete reassignment sends r0 back to x=0 and r1 to x=10: J = 11, proven optimal.
    assert check["t"] == 5 and check["decision"] == "complete"
    assert check["assignment_makespan"] == 11 and check["omega"] == 11
    done = {t["cell"][0]: (t["completed_by"], t["completed_at"]) for t in result["tasks"]}
    assert done == {0: ("r0", 10), 10: ("r1", 16)}
    assert result["reassignments"] == {"partial": 1, "complete": 1, "greedy": 0}


def test_complete_method_always_reoptimizes(tmp_path):
    result = mission_result(simulate(corridor_mission(tmp_path, 12, method="complete")))
    assert [b["decision"] for b in result["bounds"]] == ["initial", "complete"]


def test_greedy_method_appends(tmp_path):
    result = mission_result(simulate(corridor_mission(tmp_path, 0, method="greedy")))
    assert [b["decision"] for b in result["bounds"]] == ["greedy", "greedy"]
    done = {t["cell"][0]: t["completed_by"] for t in result["tasks"]}
    assert done == {10: "r0", 0: "r0"}     # greedy keeps the bad append
    assert result["makespan"] == 20


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10_000), method=st.sampled_from(["tsotan", "complete", "greedy"]))
def test_omega_never_exceeds_the_optimal_remaining_makespan(seed, method):
    from tsotan_dist import simulator
    from tsotan_dist.cost_source import LocalCostSource
    from tsotan_dist.policy import TsotanPolicy

    setup, graphs = tiny_mission(seed, method)
    source = RecordingSource(LocalCostSource(graphs))
    policy = TsotanPolicy(setup.params, setup.grid, setup.robots, source)
    checks = []
    original = policy._reassign

    def checked(t, initial):
        before = len(source.rounds)
        original(t, initial)
        if len(source.rounds) > before:
            request, matrices = source.rounds[-1]
            costs = [np.asarray(matrices[r]) for r in request.starts if r in matrices]
            if all(np.isfinite(c[0, 1:]).any() for c in costs):
                checks.append((policy.omega, brute_force_makespan(costs)))

    policy._reassign = checked
    simulator.run_mission(setup, policy, simulator.SimulatedWorld(setup))
    assert checks
    for omega, optimum in checks:
        assert omega <= optimum + 1e-9


def test_omega_restarts_when_a_robot_rejoins(tmp_path):
    """Losing a robot keeps Ω valid; getting it back can lower the optimum, so Ω must restart."""
    from tsotan_dist.cost_source import LocalCostSource
    from tsotan_dist.graphs import RobotGraph
    from tsotan_dist.mission import build_mission
    from tsotan_dist.policy import TsotanPolicy

    setup = build_mission(corridor_mission(tmp_path, 12))
    graphs = {r.id: RobotGraph.for_robot(setup.grid, r) for r in setup.robots}
    policy = TsotanPolicy(setup.params, setup.grid, setup.robots, LocalCostSource(graphs))
    policy.add_task("a", (10, 0), 0)
    policy.add_task("b", (20, 0), 0)
    policy.begin(0)
    assert policy.omega == 10                        # r0 -> x=10, r1 -> x=20 (1 move)
    policy.fail("r1", 1)
    policy.add_task("c", (19, 0), 1)
    policy.end_window(1)                             # r0 alone: 10 + 10 + 1 to cover a, b, c
    assert policy.omega >= 20
    policy.rejoin("r1", 2, (21, 0))
    policy.add_task("d", (5, 0), 2)
    policy.end_window(2)
    kinds = [e.kind for e in policy.events]
    assert "omega_reset" in kinds
    assert policy.omega <= 10                        # with r1 back, the optimum is about 9, not 20


class DenseSource:
    """The local source's answers as dense arrays, as a robot process sends them."""

    def __init__(self, inner):
        self.inner = inner

    def gather(self, request):
        return {robot_id: np.asarray(m) for robot_id, m in self.inner.gather(request).items()}


@pytest.mark.parametrize("dense", [False, True], ids=["shared", "dense"])
def test_a_round_with_nothing_held_decides_on_the_gathered_matrices_without_copying_them(tmp_path, monkeypatch,
                                                                                         dense):
    from tsotan_dist import policy as policy_module
    from tsotan_dist import simulator
    from tsotan_dist.cost_source import LocalCostSource
    from tsotan_dist.graphs import RobotGraph
    from tsotan_dist.mission import build_mission

    setup = build_mission(corridor_mission(tmp_path, 12))
    graphs = {r.id: RobotGraph.for_robot(setup.grid, r) for r in setup.robots}
    source = RecordingSource(DenseSource(LocalCostSource(graphs)) if dense else LocalCostSource(graphs))
    decided = []
    for name in ("solve", "partial_assign"):
        def recording(problem, *args, _inner=getattr(policy_module, name), **kwargs):
            decided.append((len(source.rounds), problem))
            return _inner(problem, *args, **kwargs)
        monkeypatch.setattr(policy_module, name, recording)
    policy = policy_module.TsotanPolicy(setup.params, setup.grid, setup.robots, source)
    simulator.run_mission(setup, policy, simulator.SimulatedWorld(setup))
    assert [rounds for rounds, _ in decided] == [1, 2]       # the initial solve and the partial one
    for rounds, problem in decided:
        request, matrices = source.rounds[rounds - 1]
        gathered = [matrices[r] for r in request.starts]
        if dense:
            for mine, theirs in zip(problem.costs, gathered):
                assert np.shares_memory(mine, theirs) and np.array_equal(mine, theirs)
            assert all(m.flags.writeable for m in gathered)        # the views are read-only, not the replies
        else:
            # The local source's matrices share their task rows (read-only already): decided on as they are.
            assert all(isinstance(m, SharedBlockMatrix) for m in gathered)
            assert all(mine is theirs for mine, theirs in zip(problem.costs, gathered))


def test_initial_and_complete_decisions_say_whether_mu_is_proven(tmp_path, monkeypatch):
    result = mission_result(simulate(corridor_mission(tmp_path, 0)))
    initial, complete = result["bounds"][:2]
    assert initial["decision"] == "initial" and initial["within_mu"] is True      # both proven optimal
    assert complete["decision"] == "complete" and complete["within_mu"] is True

    # A solve whose budget ran out before its bound met μ: its weaker bound becomes Ω, and the flag says so.
    import dataclasses
    from tsotan_dist import policy as policy_module
    real = policy_module.solve
    monkeypatch.setattr(policy_module, "solve", lambda problem, *args, **kwargs: dataclasses.replace(
        real(problem, *args, **kwargs), lower_bound=1.0, optimal=False))
    result = mission_result(simulate(corridor_mission(tmp_path, 0)))
    initial, complete = result["bounds"][:2]
    assert initial["omega"] == 1.0 and initial["assignment_makespan"] == 10 and initial["within_mu"] is False
    assert complete["decision"] == "complete" and "within_mu" in complete
    partial = mission_result(simulate(corridor_mission(tmp_path, 12)))["bounds"][1]
    assert partial["decision"] == "partial" and "within_mu" not in partial     # μ there is the append's
