"""`tsotan launch`: real coordinator and agent processes over Zenoh on a unix socket."""

import json
import signal
import time

import pytest

from tsotan_dist.config import load_config
from tsotan_dist.runner import mission_result
from tsotan_dist.simulator import simulate

from launching import mission_processes, wait_for_line

pytestmark = pytest.mark.zenoh

TIMING = {"runtime_s", "initial_runtime_s", "wall_s"}


def comparable(result):
    return {k: v for k, v in result.items() if k not in TIMING | {"transport", "mission"}}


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
    assert not result["completed"] and "SIGTERM" in result["stopped_reason"]
    assert all(task["status"] in ("completed", "rejected") for task in result["tasks"])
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

