"""No exception in planning, assignment or cost handling ends a mission: it falls back and is counted."""

from __future__ import annotations

from tsotan_dist import fields
from tsotan_dist.config import spec_from_dict
from tsotan_dist.cost_source import LocalCostSource
from tsotan_dist.graphs import RobotGraph
from tsotan_dist.incidents import IncidentLog
from tsotan_dist.mission import build_mission
from tsotan_dist.paths import UnreachableGoal, make_planner
from tsotan_dist.policy import TsotanPolicy
from tsotan_dist.result_validation import executed_path_violations
from tsotan_dist.runner import mission_result, run_mission
from tsotan_dist.simulator import SimulatedWorld

SMALL = {"map": {"generator": "random", "width": 16, "height": 16, "seed": 2},
         "robots": {"count": 4}, "tasks": {"initial": 5, "queued": 5, "probability": 0.3}}


class FailingPlanner:
    """The configured planner, except on the calls named in `failures` (call number -> what to raise)."""

    def __init__(self, inner, failures) -> None:
        self.inner, self.failures, self.calls = inner, failures, 0

    def plan(self, agents, window):
        self.calls += 1
        failure = self.failures.get(self.calls)
        if failure == "unreachable":
            agent = next(a for a in agents if a.goals)
            raise UnreachableGoal(f"agent {agent.id}: goal sequence unreachable on its graph", agent.id)
        if failure == "crash":
            raise RuntimeError("planner bug")
        return self.inner.plan(agents, window)


class FailingCosts(LocalCostSource):
    """Local costs, except that the gathers named in `failures` raise."""

    def __init__(self, graphs, failures) -> None:
        super().__init__(graphs)
        self.failures, self.calls = failures, 0

    def gather(self, request):
        self.calls += 1
        if self.calls in self.failures:
            raise ValueError("cost matrix of the wrong shape")
        return super().gather(request)


def _run(planner_failures=None, cost_failures=()):
    setup = build_mission(spec_from_dict(SMALL), 4)
    fields.set_budget(setup.params.field_cache_mib)
    graphs = {robot.id: RobotGraph.for_robot(setup.grid, robot) for robot in setup.robots}
    planner = FailingPlanner(make_planner(setup.params.planner, time_limit_s=setup.params.planner_time_limit_s),
                             planner_failures or {})
    policy = TsotanPolicy(setup.params, setup.grid, setup.robots, FailingCosts(graphs, set(cost_failures)),
                          planner=planner)
    return mission_result(run_mission(setup, policy, SimulatedWorld(setup)))


def _assert_complete_and_safe(result):
    assert result["completed"], result["stopped_reason"]
    assert all(task["status"] == "completed" for task in result["tasks"])
    assert executed_path_violations(result) == []


def test_an_unreachable_goal_hands_the_task_back_and_the_mission_completes():
    result = _run({1: "unreachable", 4: "unreachable"})
    _assert_complete_and_safe(result)
    incidents = result["incidents"]
    assert incidents["count"] == 2
    assert all(i["phase"] == "planning" and i["error"].startswith("UnreachableGoal") for i in incidents["list"])
    handed = incidents["list"][0]
    # The robot's tasks went back to the pool: the decision log shows them unassigned at that timestep.
    back = [e for e in result["events"] if e["type"] == "assigned" and e["robot"] is None and e["t"] == handed["t"]]
    assert {e["task"] for e in back} == set(handed["tasks"]) and handed["tasks"]


def test_a_crashing_planner_leaves_the_fleet_standing_still_for_a_window():
    result = _run({2: "crash"})
    _assert_complete_and_safe(result)
    assert result["incidents"]["count"] == 1
    incident = result["incidents"]["list"][0]
    assert incident["phase"] == "planning" and incident["fallback"].startswith("every robot stands still")
    assert any(e["type"] == "incident" for e in result["events"])


def test_a_failing_cost_gather_keeps_the_routes_in_force():
    result = _run(cost_failures=(2, 3))
    _assert_complete_and_safe(result)
    assert result["incidents"]["count"] == 2
    assert {i["phase"] for i in result["incidents"]["list"]} == {"assignment"}


def test_a_mission_without_failures_has_no_incidents():
    result = _run()
    _assert_complete_and_safe(result)
    assert result["incidents"] == {"count": 0, "list": []}


def test_the_incident_log_round_trips_and_logs_each_kind_once(caplog):
    incidents = IncidentLog()
    with caplog.at_level("ERROR", logger="tsotan.incidents"):
        for t in range(3):
            incidents.record(t, "planning", RuntimeError("boom"), "stand still")
        incidents.record(3, "assignment", RuntimeError("boom"), "keep routes")
    assert incidents.count == 4 and len(caplog.records) == 2
    assert IncidentLog.from_json(incidents.to_json()).to_json() == incidents.to_json()
