"""A launched mission survives a planner that raises: the coordinator service counts it and goes on."""

from __future__ import annotations

import subprocess

from agents.robot import agent_command
from coordinator.service import HUB_READY, CoordinatorOptions, run_coordinator, with_mission_name
from launching import REPO, end_processes, python_env
from tsotan_dist import policy as policy_module
from tsotan_dist.commands.coordinator import agent_map_source
from tsotan_dist.config import load_config
from tsotan_dist.mission import build_mission
from tsotan_dist.paths import UnreachableGoal
from tsotan_dist.result_validation import executed_path_violations


class UnreachableOnCalls:
    """The configured planner, except that calls 2 and 3 find the first robot with goals cut off."""

    def __init__(self, inner) -> None:
        self.inner, self.calls = inner, 0

    def plan(self, agents, window):
        self.calls += 1
        if self.calls in (2, 3):
            agent = next((a for a in agents if a.goals), None)
            if agent is not None:
                raise UnreachableGoal(f"agent {agent.id}: goal sequence unreachable on its graph", agent.id)
        return self.inner.plan(agents, window)


def test_an_unreachable_goal_in_the_coordinator_hands_the_task_back(endpoint, mission, small_config, monkeypatch):
    real = policy_module.make_planner
    monkeypatch.setattr(policy_module, "make_planner", lambda *args, **kwargs: UnreachableOnCalls(real(*args, **kwargs)))
    spec = load_config(small_config())
    setup = with_mission_name(build_mission(spec), mission)
    agents: list[subprocess.Popen] = []

    def announce(line: str) -> None:
        if HUB_READY in line and not agents:   # the hub listens: start the robots, as tsotan launch does
            for robot in setup.robots:
                agents.append(subprocess.Popen(agent_command(mission, robot, [endpoint], **agent_map_source(spec)),
                                               cwd=REPO, env=python_env(), stdout=subprocess.DEVNULL,
                                               stderr=subprocess.DEVNULL))
    try:
        result = run_coordinator(setup, CoordinatorOptions(listen=(endpoint,), progress=False, agent_wait_s=60),
                                 announce=announce)
    finally:
        end_processes(agents)
    assert result["completed"], result["stopped_reason"]
    assert all(task["status"] == "completed" for task in result["tasks"])
    assert result["incidents"]["count"] >= 1
    assert {i["phase"] for i in result["incidents"]["list"]} == {"planning"}
    assert executed_path_violations(result) == []
