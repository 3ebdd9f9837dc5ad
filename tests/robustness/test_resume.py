"""Coordinator crash recovery: the journal gives back the exact policy, and a SIGKILLed coordinator
started again with ``--resume`` finishes the mission with every accepted task completed exactly once."""

from __future__ import annotations

import json
import os
import re
import signal
import sqlite3
import subprocess
import time

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from agents.robot import agent_command
from coordinator.journal import Journal, JournalError, default_journal_path
from tsotan_dist.cli import main as cli_main
from tsotan_dist.config import load_config, spec_from_dict
from tsotan_dist.cost_source import LocalCostSource
from tsotan_dist.graphs import RobotGraph
from tsotan_dist.mission import build_mission
from tsotan_dist.policy import TsotanPolicy
from tsotan_dist.runner import ResumePoint, mission_result, run_mission
from tsotan_dist.simulator import SimulatedWorld, simulate

from launching import wait_for_line
from robustness_support import check_result, mission_toml

SMALL = {"seed": 5, "map": {"generator": "random", "width": 14, "height": 14, "seed": 2},
         "robots": {"count": 3}, "tasks": {"initial": 4, "queued": 6, "probability": 0.3},
         "faults": [{"robot": "r1", "t": 9}]}


class StoppingWorld(SimulatedWorld):
    """The simulator's world, interrupted once timestep `stop_at` is done (a crash, as far as the journal knows)."""

    def __init__(self, setup, stop_at: int) -> None:
        super().__init__(setup)
        self.stop_at = stop_at
        self.t = 0

    def step(self, t, planned, policy):
        self.t = t
        return planned

    def interrupted(self):
        return "crash" if self.t >= self.stop_at else None


class CrashingJournal(Journal):
    """Dies in the middle of the window-end checkpoint at `crash_at`, as a SIGKILL would."""

    crash_at = -1

    def record_window(self, policy, t):
        if t == self.crash_at:
            raise KeyboardInterrupt("killed")
        super().record_window(policy, t)


def fresh_policy(setup):
    graphs = {robot.id: RobotGraph.for_robot(setup.grid, robot) for robot in setup.robots}
    return TsotanPolicy(setup.params, setup.grid, setup.robots, LocalCostSource(graphs))


DEPENDENCIES = {"params", "grid", "cost_source", "planner", "clock"}     # given to the policy, not its state
TIMINGS = {"runtime_s", "initial_runtime_s"}


def full_state(policy):
    """Every attribute of the policy and of its robots and deadlock detector (a new one is compared too)."""
    state = {key: value for key, value in vars(policy).items() if key not in DEPENDENCIES | TIMINGS}
    state["detector"] = vars(policy.detector)
    state["robots"] = {robot.id: {**{k: v for k, v in vars(robot).items() if k != "graph"},
                                  "occupied": robot.graph.occupied} for robot in policy.robots.values()}
    state["tasks"] = {task_id: vars(task) for task_id, task in policy.tasks.items()}
    state["events"] = [event.to_json() for event in policy.events]
    return state


def resume_simulation(setup, journal):
    """Continue a journaled simulated mission: the robots stood still where the journal left them."""
    policy = fresh_policy(setup)
    restored = journal.restore(policy)
    world = SimulatedWorld(setup)
    world.releases(restored.last_t)      # what was already released and failed is not released again
    world.failures(restored.last_t)
    cells = {robot.id: robot.cell for robot in policy.live_robots()}
    outcome = run_mission(setup, policy, world, journal=journal, resume=ResumePoint(restored.last_t + 1, cells))
    return restored, outcome


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(stop_at=st.integers(min_value=1, max_value=30))
def test_the_journal_gives_back_the_exact_policy(tmp_path, stop_at):
    setup = build_mission(spec_from_dict(SMALL))
    journal = Journal.create(tmp_path / f"j{stop_at}.sqlite", setup)
    policy = fresh_policy(setup)
    outcome = run_mission(setup, policy, StoppingWorld(setup, stop_at), journal=journal)
    journal.close()
    restored_policy = fresh_policy(setup)
    reopened = Journal.open(tmp_path / f"j{stop_at}.sqlite", setup)
    restored = reopened.restore(restored_policy)
    reopened.close()
    assert restored.last_t == outcome.end_t
    assert full_state(restored_policy) == full_state(policy)


@pytest.mark.parametrize("crash_at", [5, 9, 14])   # window ends (9: r1 fails)
def test_a_crash_mid_checkpoint_loses_no_task(tmp_path, crash_at):
    setup = build_mission(spec_from_dict(SMALL))
    journal = CrashingJournal.create(tmp_path / "j.sqlite", setup)
    journal.crash_at = crash_at
    with pytest.raises(KeyboardInterrupt):
        run_mission(setup, fresh_policy(setup), SimulatedWorld(setup), journal=journal)
    journal.close()
    journal = Journal.open(tmp_path / "j.sqlite", setup)
    restored, outcome = resume_simulation(setup, journal)
    assert restored.last_t == crash_at            # the step was journaled, its checkpoint was not
    assert outcome.stopped is None
    result = mission_result(outcome)
    ids = [task["id"] for task in result["tasks"]]
    assert sorted(ids) == sorted(r.id for r in setup.releases)     # each scheduled task once, none lost
    assert all(task["status"] == "completed" for task in result["tasks"])
    completions = [e for e in result["events"] if e["type"] == "task_completed"]
    assert sorted(e["task"] for e in completions) == sorted(ids)   # completed exactly once
    journal.close()


def test_a_resumed_simulation_completes_the_whole_mission(tmp_path):
    setup = build_mission(spec_from_dict(SMALL))
    journal = Journal.create(tmp_path / "j.sqlite", setup)
    run_mission(setup, fresh_policy(setup), StoppingWorld(setup, 12), journal=journal)
    restored, outcome = resume_simulation(setup, journal)
    journal.close()
    result = mission_result(outcome)
    uninterrupted = mission_result(simulate(spec_from_dict(SMALL)))
    assert result["completed"] and restored.last_t == 12
    assert {t["id"] for t in result["tasks"]} == {t["id"] for t in uninterrupted["tasks"]}
    assert all(t["status"] == "completed" for t in result["tasks"])
    # The whole mission's paths: the part before the crash is the uninterrupted run's.
    for robot, reference in zip(result["robots"], uninterrupted["robots"]):
        assert robot["path"][:13] == reference["path"][:13] or robot["failed_at"] is not None
    check_result(result)


def test_journal_tables_hold_the_mission(tmp_path):
    setup = build_mission(spec_from_dict(SMALL))
    journal = Journal.create(tmp_path / "j.sqlite", setup)
    outcome = run_mission(setup, fresh_policy(setup), SimulatedWorld(setup), journal=journal)
    journal.close()
    db = sqlite3.connect(tmp_path / "j.sqlite")
    assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    completed = db.execute("SELECT id, completed_by, completed_at FROM tasks WHERE status = 'completed'").fetchall()
    assert len(completed) == len(setup.releases)
    assert db.execute("SELECT MAX(t) FROM steps").fetchone()[0] == outcome.end_t
    assert db.execute("SELECT failed_at FROM robots WHERE id = 'r1'").fetchone()[0] == 9
    routes = [json.loads(d) for (d,) in db.execute("SELECT detail FROM events WHERE kind = 'assignment'")]
    assert routes and all("routes" in d for d in routes)
    assert db.execute("SELECT COUNT(*) FROM bounds").fetchone()[0] == len(outcome.policy.bounds)
    db.close()


def test_the_journal_keeps_the_last_refused_submissions_in_a_ring_and_their_count(tmp_path):
    from coordinator.rejected import RejectedLog
    setup = build_mission(spec_from_dict(SMALL))
    journal = Journal.create(tmp_path / "j.sqlite", setup)
    log = RejectedLog(keep=4)
    for batch in range(5):
        for _ in range(3):
            log.add(lambda n: {"id": f"rejected.{n}", "reason": "flood"})
        log.flush(lambda count, entries: journal.record_refused(log.keep, count, entries))
    count, entries = journal.refused()
    journal.close()
    assert count == 15 and [n for n, _ in entries] == [11, 12, 13, 14]    # 4 rows, whatever the flood
    assert entries[-1][1] == {"id": "rejected.14", "reason": "flood"}
    restored = RejectedLog(keep=4)
    restored.restore(count, entries)
    assert restored.to_json() == {"count": 15, "kept": 4, "limit": 4}
    restored.add(lambda n: {"id": f"rejected.{n}"})
    assert restored.entries[-1] == {"id": "rejected.15"}                   # numbering goes on after a resume


def test_a_journal_resumes_only_its_own_mission(tmp_path):
    setup = build_mission(spec_from_dict(SMALL))
    Journal.create(tmp_path / "j.sqlite", setup).close()
    other = build_mission(spec_from_dict({**SMALL, "seed": 6}))
    with pytest.raises(JournalError, match="not for this config"):
        Journal.open(tmp_path / "j.sqlite", other)
    with pytest.raises(JournalError, match="no journal"):
        Journal.open(tmp_path / "missing.sqlite", setup)
    assert default_journal_path("m", tmp_path / "out.json") == tmp_path / "out.journal.sqlite"


# -- over Zenoh: a real coordinator process, SIGKILLed mid-mission --------------------------------
def mission_processes(mission: str) -> list[str]:
    """Command lines of the processes running for this mission (``--`` keeps pgrep from reading the
    pattern as an option)."""
    found = subprocess.run(["pgrep", "-af", "--", f"--mission {mission}"], capture_output=True, text=True).stdout
    return [line for line in found.splitlines() if "pgrep" not in line]


def coordinator_progress(process, timestep: int) -> None:
    """Read the coordinator's stderr until its progress passes `timestep`."""
    deadline = time.monotonic() + 40
    while time.monotonic() < deadline:
        line = process.stderr.readline()
        if not line:
            raise AssertionError("the coordinator ended early")
        progress = re.match(r"t=\s*(\d+)", line)
        if progress and int(progress.group(1)) >= timestep:
            return
    raise AssertionError(f"the coordinator never reached t={timestep}")


def hand_started(tmp_path, endpoint: str, mission: str, config_text: str):
    """A mission for a coordinator started by hand: its setup, result path and coordinator arguments."""
    config = tmp_path / "mission.toml"
    config.write_text(config_text)
    out, journal = tmp_path / "result.json", tmp_path / "mission.journal.sqlite"
    return build_mission(load_config(config)), out, [
        "coordinator", str(config), "--listen", endpoint, "--mission", mission, "--out", str(out),
        "--journal", str(journal), "--agent-wait", "30", "--insecure"]


def start_agents(launcher, setup, endpoint: str, mission: str) -> None:
    for robot in setup.robots:
        launcher("agent", *agent_command(mission, robot, [endpoint], generator={
            "family": "random", "width": 14, "height": 14, "obstacle_density": 0.15, "seed": 2})[3:])


@pytest.mark.zenoh
def test_a_sigkilled_coordinator_resumes_and_loses_no_task(launcher, endpoint, mission, tmp_path):
    setup, out, coordinator = hand_started(tmp_path, endpoint, mission, mission_toml(
        robots=3, initial=4, queued=6, probability=0.25, tick_s=0.08))
    first = launcher(*coordinator)
    wait_for_line(first.stdout, "waiting for")
    start_agents(launcher, setup, endpoint, mission)
    wait_for_line(first.stdout, "robots are up")
    coordinator_progress(first, 10)
    # An outside task, accepted just before the crash, must survive it.
    free = setup.grid.free_cells()[-1]
    submit = launcher("submit", "--mission", mission, "--connect", endpoint, "--id", "ext-1", *map(str, free))
    assert json.loads(submit.communicate(timeout=30)[0])["status"] == "accepted"
    first.send_signal(signal.SIGKILL)
    first.communicate(timeout=10)
    assert first.returncode == -signal.SIGKILL and not out.exists()
    time.sleep(0.5)                                           # the agents notice the hub is gone
    second = launcher(*coordinator, "--resume")
    stdout, stderr = second.communicate(timeout=60)
    assert second.returncode == 0, stderr
    assert "resumes at t=" in stdout
    assert ", planned " not in stderr          # after the resume every robot follows its plans again
    result = json.loads(out.read_text())
    assert result["completed"] and len(result["recovery"]["resumed_at"]) == 1
    ids = [task["id"] for task in result["tasks"]]
    assert sorted(ids) == sorted([r.id for r in setup.releases] + ["ext-1"])     # none lost, none twice
    assert all(task["status"] == "completed" for task in result["tasks"]), result["tasks"]
    completions = [e["task"] for e in result["events"] if e["type"] == "task_completed"]
    assert sorted(completions) == sorted(ids)                                     # each completed once
    # The result covers the whole mission: every robot's path starts at its start, one cell per timestep.
    for robot, spec in zip(result["robots"], setup.robots):
        assert tuple(robot["path"][0]) == spec.start
    check_result(result, {"ext-1"})
    deadline = time.monotonic() + 10
    while mission_processes(mission) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert mission_processes(mission) == []


@pytest.mark.zenoh
def test_launch_restarts_a_killed_coordinator(launcher, mission, endpoint, tmp_path):
    config = tmp_path / "mission.toml"
    config.write_text(mission_toml(robots=3, initial=4, queued=4, probability=0.3, tick_s=0.1))
    out = tmp_path / "launched.json"
    process = launcher("launch", str(config), "--listen", endpoint, "--mission", mission, "--out", str(out))
    wait_for_line(process.stdout, "robots are up")
    time.sleep(1.0)
    running = mission_processes(mission)
    coordinators = [line for line in running if " coordinator " in line]
    assert len(coordinators) == 1, running
    os.kill(int(coordinators[0].split()[0]), signal.SIGKILL)
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == 0, stderr
    assert "restarting it with --resume" in stderr and "resumes at t=" in stdout
    assert ", planned " not in stderr
    result = json.loads(out.read_text())
    assert result["completed"] and len(result["recovery"]["resumed_at"]) == 1
    assert all(task["status"] == "completed" for task in result["tasks"])
    completions = [e["task"] for e in result["events"] if e["type"] == "task_completed"]
    assert sorted(completions) == sorted(task["id"] for task in result["tasks"])
    check_result(result)
    assert mission_processes(mission) == []


def test_the_command_line_refuses_a_journal_it_cannot_resume(tmp_path, capsys):
    assert cli_main(["coordinator", "--no-journal", "--resume"]) == 2
    assert "--no-journal cannot go with --resume" in capsys.readouterr().err
    setup = build_mission(spec_from_dict(SMALL))
    Journal.create(tmp_path / "j.sqlite", setup).close()
    # The built-in mission is not the journal's: refused before any hub is opened.
    assert cli_main(["coordinator", "--journal", str(tmp_path / "j.sqlite"), "--resume", "--quiet", "--insecure"]) == 2
    error = capsys.readouterr().err
    errors = [line for line in error.strip().splitlines() if "warning: --insecure" not in line]
    assert "not for this config and seed" in error and len(errors) == 1


@pytest.mark.zenoh
def test_tasks_accepted_before_the_first_checkpoint_survive_a_kill(launcher, endpoint, mission, tmp_path):
    setup, out, coordinator = hand_started(tmp_path, endpoint, mission, mission_toml(
        robots=2, initial=2, queued=1, probability=0.3, tick_s=0.02))
    first = launcher(*coordinator)
    wait_for_line(first.stdout, "waiting for")                 # no robot yet: nothing checkpointed
    early = setup.grid.free_cells()[-1]
    submit = launcher("submit", "--mission", mission, "--connect", endpoint, "--id", "early-1", *map(str, early))
    assert json.loads(submit.communicate(timeout=30)[0])["status"] == "accepted"
    first.send_signal(signal.SIGKILL)
    first.communicate(timeout=10)
    second = launcher(*coordinator, "--resume")
    wait_for_line(second.stdout, "waiting for")
    start_agents(launcher, setup, endpoint, mission)
    stdout, stderr = second.communicate(timeout=60)
    assert second.returncode == 0, stderr
    result = json.loads(out.read_text())
    task = next(t for t in result["tasks"] if t["id"] == "early-1")
    assert result["completed"] and task["status"] == "completed" and task["cell"] == list(early)
    check_result(result, {"early-1"})
