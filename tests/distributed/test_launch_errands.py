"""`tsotan launch` with tasks of two errands: the launched mission decides exactly as the simulator does,
and a task of three errands submitted from outside is seen done in order in the result."""

import json

import pytest

from tsotan_dist.config import load_config
from tsotan_dist.mission import build_mission
from tsotan_dist.result_validation import executed_path_violations
from tsotan_dist.runner import mission_result
from tsotan_dist.simulator import simulate

from launching import mission_processes, wait_for_line
from test_launch import comparable

pytestmark = pytest.mark.zenoh


def _errand_config(small_config, tick_s=0.0, errands="2"):
    """The small launch mission (tests/distributed/conftest.py) with tasks of ``errands`` errands."""
    path = small_config(tick_s=tick_s)
    path.write_text(path.read_text().replace("probability = 0.3", f"probability = 0.3\nerrands = {errands}"))
    return path


def test_a_launched_errand_mission_gives_the_simulators_result(launcher, endpoint, mission, small_config, tmp_path):
    config = _errand_config(small_config)
    out = tmp_path / "launched.json"
    process = launcher("launch", str(config), "--listen", endpoint, "--mission", mission, "--out", str(out))
    stdout, stderr = process.communicate(timeout=180)
    assert process.returncode == 0, stderr
    launched = json.loads(out.read_text())
    assert launched["completed"] and executed_path_violations(launched) == []
    assert all(len(task["errands"]) == 2 for task in launched["tasks"])
    assert comparable(launched) == comparable(mission_result(simulate(load_config(config))))
    assert mission_processes(mission) == []


def test_a_submitted_task_of_three_errands_is_done_in_order(launcher, endpoint, mission, small_config, tmp_path):
    config = _errand_config(small_config, tick_s=0.3, errands="1")
    out = tmp_path / "submitted.json"
    process = launcher("launch", str(config), "--listen", endpoint, "--mission", mission, "--out", str(out))
    wait_for_line(process.stdout, "robots are up")
    free = build_mission(load_config(config)).grid.free_cells()
    cells = [free[-1], free[0], free[len(free) // 2]]
    submit = launcher("submit", "--mission", mission, "--config", str(out.with_name("submitted.submitter.json5")),
                      "--id", "three", *[str(v) for c in cells for v in c])
    stdout, stderr = submit.communicate(timeout=30)
    assert submit.returncode == 0, stderr
    assert json.loads(stdout)["errands"] == [list(c) for c in cells]
    process.communicate(timeout=180)
    result = json.loads(out.read_text())
    (task,) = [t for t in result["tasks"] if t["id"] == "three"]
    assert task["status"] == "completed", task
    assert [e["cell"] for e in task["errands"]] == [list(c) for c in cells]
    times = [e["reached_at"] for e in task["errands"]]
    assert times == sorted(times) and times[-1] == task["completed_at"]
    assert executed_path_violations(result) == []
    assert mission_processes(mission) == []
