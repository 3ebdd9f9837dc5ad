"""`tsotan launch`: real coordinator and agent processes over Zenoh on a unix socket."""

import json
import signal
import time

import pytest

from tsotan_dist.config import load_config
from tsotan_dist.result_validation import executed_path_violations
from tsotan_dist.runner import mission_result, without_timings
from tsotan_dist.simulator import simulate

from launching import REPO, mission_processes, wait_for_line

pytestmark = pytest.mark.zenoh



def comparable(result):
    return {k: v for k, v in without_timings(result).items() if k not in {"transport", "mission"}}


def test_launch_gives_the_simulators_result(launcher, endpoint, mission, small_config, tmp_path):
    config = small_config()
    out = tmp_path / "launched.json"
    process = launcher("launch", str(config), "--listen", endpoint, "--mission", mission, "--out", str(out))
    stdout, stderr = process.communicate(timeout=180)
    assert process.returncode == 0, stderr
    launched = json.loads(out.read_text())
    assert launched["completed"] and launched["transport"] == "zenoh" and launched["mission"] == mission
    simulated = mission_result(simulate(load_config(config)))
    assert comparable(launched) == comparable(simulated)
    assert "makespan" in stdout and "t=   5" in stderr       # the summary and live progress
    assert mission_processes(mission) == []


def test_sigint_stops_the_mission_cleanly(launcher, endpoint, mission, small_config, tmp_path):
    out = tmp_path / "stopped.json"
    process = launcher("launch", str(small_config(tick_s=0.5)), "--listen", endpoint, "--mission", mission,
                       "--out", str(out))
    wait_for_line(process.stdout, "robots are up")
    time.sleep(1.0)
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=30)
    assert process.returncode == 1, stderr
    result = json.loads(out.read_text())
    assert not result["completed"] and result["stopped_reason"] == "interrupted by SIGINT (Ctrl-C)"
    assert result["makespan"] is None                      # an unfinished mission has no makespan
    statuses = {task["status"] for task in result["tasks"]}
    assert "unfinished" in statuses and statuses <= {"completed", "unfinished"}, statuses
    assert all(task["reason"].startswith("not completed: the mission stopped (interrupted by SIGINT")
               for task in result["tasks"] if task["status"] == "unfinished")
    assert mission_processes(mission) == []


def test_outside_tasks_are_accepted_or_rejected(launcher, endpoint, mission, small_config, tmp_path):
    out = tmp_path / "submitted.json"
    config = small_config(tick_s=0.3)
    process = launcher("launch", str(config), "--listen", endpoint, "--mission", mission, "--out", str(out))
    wait_for_line(process.stdout, "robots are up")
    grid = __import__("tsotan_dist.mission", fromlist=["build_mission"]).build_mission(load_config(config)).grid
    free = grid.free_cells()[-1]
    blocked = next((x, y) for y in range(grid.height) for x in range(grid.width) if not grid.is_free((x, y)))
    replies = {}
    for label, (x, y) in (("free", free), ("blocked", blocked), ("outside", (99, 0))):
        submit = launcher("submit", "--mission", mission, "--config", str(out.with_name("submitted.submitter.json5")),
                          "--id", f"ext-{label}", str(x), str(y))
        stdout, _ = submit.communicate(timeout=30)
        replies[label] = (submit.returncode, json.loads(stdout))
    assert replies["free"][0] == 0 and replies["free"][1]["status"] == "accepted"
    assert replies["blocked"][0] != 0 and "obstacle" in replies["blocked"][1]["reason"]
    assert replies["outside"][0] != 0 and "outside" in replies["outside"][1]["reason"]
    process.communicate(timeout=120)
    result = json.loads(out.read_text())
    task = next(t for t in result["tasks"] if t["id"] == "ext-free")
    assert task["status"] == "completed" and task["cell"] == list(free)


FLEET = REPO / "configs" / "fleet-50-random-64.toml"


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.skipif(not (REPO.parent / "shared" / "benchmarks" / "movingai").is_dir(),
                    reason="the MovingAI maps are read from ../shared/benchmarks beside the checkout")
def test_a_launched_50_robot_fleet_decides_what_the_simulator_does(launcher, endpoint, mission, tmp_path):
    """Issue 16's fleet (50 robots, 100 + 200 tasks on random-64-64-20) at tick_s = 0: every reply is waited
    for within a budget that grows with the work asked; a reply that still missed it (a starved machine)
    must show in the result. The mission stays complete, safe, and within 5 % of the simulated makespan.
    (Not equal to the letter: at 50 x 100 the assignment solves stop at their time budget, so what they
    find depends on the machine's load; scripts/bench_fleet_launch.py measures how far apart they end.)"""
    config = tmp_path / "fleet.toml"
    config.write_text(FLEET.read_text().replace("../../shared", str(REPO.parent / "shared"))
                      .replace("tick_s = 0.3", "tick_s = 0.0"))
    out = tmp_path / "launched.json"
    process = launcher("launch", str(config), "--listen", endpoint, "--mission", mission, "--out", str(out),
                       stderr_to_file=True)
    process.communicate(timeout=880)
    assert process.returncode == 0, process.stderr_path.read_text()[-3000:]
    launched = json.loads(out.read_text())
    simulated = mission_result(simulate(load_config(config)))
    assert launched["completed"] and all(task["status"] == "completed" for task in launched["tasks"])
    assert executed_path_violations(launched) == []
    assert not [e for e in launched["events"] if e["type"] == "invariant_violated"]
    assert all(b["omega"] <= b["assignment_makespan"] + 1e-6 for b in launched["bounds"])
    missing = [e for e in launched["events"] if e["type"] == "costs_missing"]
    assert len(missing) == launched["gathers"]["with_missing"]
    assert abs(launched["makespan"] / simulated["makespan"] - 1) <= 0.05


def test_on_a_wall_clock_decisions_are_made_while_the_robots_move(launcher, endpoint, mission, small_config,
                                                                  tmp_path):
    """tick_s > 0: the clock ticks on while the next window is decided; late ticks are counted and shown."""
    out = tmp_path / "realtime.json"
    process = launcher("launch", str(small_config(tick_s=0.1)), "--listen", endpoint, "--mission", mission,
                       "--out", str(out))
    _, stderr = process.communicate(timeout=180)
    assert process.returncode == 0, stderr
    result = json.loads(out.read_text())
    assert result["completed"] and executed_path_violations(result) == []
    clock = result["clock"]
    assert clock["tick_s"] == 0.1 and clock["ticks"] == result["makespan"]
    assert 0 <= clock["late_ticks"] < clock["ticks"] and clock["max_tick_lateness_s"] >= 0
    assert "late ticks" in stderr
    assert all("runtime_s" in bound and set(bound["split"]) == {"gather", "solve", "plan"}
               for bound in result["bounds"])
