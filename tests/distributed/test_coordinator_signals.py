"""SIGTERM and SIGINT on a real coordinator process always leave the result of the mission so far."""

from __future__ import annotations

import json
import signal

import pytest

from launching import wait_for_line
from tsotan_dist.result_validation import executed_path_violations


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_while_waiting_for_the_robots_writes_a_valid_empty_result(launcher, endpoint, mission,
                                                                          small_config, tmp_path, signum):
    out = tmp_path / "stopped.json"
    # No agent ever comes: the coordinator would wait 120 s for them and then fail without a result.
    process = launcher("coordinator", str(small_config()), "--listen", endpoint, "--mission", mission,
                       "--agent-wait", "120", "--no-journal", "--out", str(out), "--insecure")
    wait_for_line(process.stdout, "waiting for")
    process.send_signal(signum)
    stdout, stderr = process.communicate(timeout=30)
    assert process.returncode == 1, stderr
    result = json.loads(out.read_text())
    assert not result["completed"] and signal.Signals(signum).name in result["stopped_reason"]
    assert "before the mission started" in result["stopped_reason"]
    assert result["tasks"] and all(task["status"] == "unfinished" for task in result["tasks"])
    assert all(len(robot["path"]) == 1 for robot in result["robots"])
    assert executed_path_violations(result) == []


def test_a_sigterm_during_the_mission_writes_a_valid_partial_result(launcher, endpoint, mission, small_config,
                                                                    tmp_path):
    out = tmp_path / "partial.json"
    process = launcher("launch", str(small_config(tick_s=0.3)), "--listen", endpoint, "--mission", mission,
                       "--out", str(out))
    wait_for_line(process.stdout, "robots are up")
    wait_for_line(process.stderr, "t=   5")       # the mission is under way
    process.send_signal(signal.SIGTERM)
    stdout, stderr = process.communicate(timeout=30)
    assert process.returncode == 1, stderr
    result = json.loads(out.read_text())
    assert not result["completed"] and "SIGTERM" in result["stopped_reason"]
    assert max(len(robot["path"]) for robot in result["robots"]) > 1
    assert all(task["status"] in ("completed", "unfinished") for task in result["tasks"])
    assert result["incidents"]["count"] == 0
    assert executed_path_violations(result) == []
