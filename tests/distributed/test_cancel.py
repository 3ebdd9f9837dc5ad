"""`tsotan cancel` against a launched mission: the submitter may cancel, the viewer may not, and the
reply is the mission's own (cancelled tasks are cancelled in the result, never completed)."""

import json

import pytest

from tsotan_dist.config import load_config
from tsotan_dist.mission import build_mission

from launching import client_file, mission_processes, wait_for_line

pytestmark = pytest.mark.zenoh


def test_tasks_are_cancelled_by_the_submitter_only(launcher, endpoint, mission, small_config, tmp_path):
    out = tmp_path / "cancelled.json"
    config = small_config(tick_s=0.3)
    process = launcher("launch", str(config), "--listen", endpoint, "--mission", mission, "--out", str(out))
    wait_for_line(process.stdout, "robots are up")
    grid = build_mission(load_config(config)).grid
    free = grid.free_cells()

    def run(*args):
        command = launcher(*args)
        stdout, stderr = command.communicate(timeout=30)
        return command.returncode, (json.loads(stdout) if stdout.strip() else None), stderr

    submitter, viewer = str(client_file(out, "submitter")), str(client_file(out, "viewer"))
    for task_id, cell in (("far-a", free[-1]), ("far-b", free[-2])):
        code, reply, _ = run("submit", "--mission", mission, "--config", submitter, "--id", task_id, *map(str, cell))
        assert code == 0 and reply["status"] == "accepted"
    code, reply, stderr = run("cancel", "--mission", mission, "--config", viewer, "--timeout", "2", "far-b")
    assert code == 2 and "no coordinator" in stderr            # the viewer's query is dropped by the hub
    code, reply, _ = run("cancel", "--mission", mission, "--config", submitter, "far-a")
    assert code == 0 and reply["status"] == "cancelled" and reply["id"] == "far-a"
    code, again, _ = run("cancel", "--mission", mission, "--config", submitter, "far-a")
    assert code == 0 and again["status"] == "cancelled" and again["t"] == reply["t"]
    code, reply, stderr = run("cancel", "--mission", mission, "--config", submitter, "no-such-task")
    assert code == 1 and reply["status"] == "unknown" and "no-such-task" in stderr
    process.communicate(timeout=120)
    assert process.returncode == 0
    result = json.loads(out.read_text())
    tasks = {task["id"]: task for task in result["tasks"]}
    assert tasks["far-a"]["status"] == "cancelled" and tasks["far-a"]["cancelled_at"] == reply_t(result)
    assert tasks["far-b"]["status"] == "completed"
    assert not [e for e in result["events"] if e["type"] == "task_completed" and e["task"] == "far-a"]
    assert mission_processes(mission) == []


def reply_t(result):
    return next(e["t"] for e in result["events"] if e["type"] == "task_cancelled" and e["task"] == "far-a")
