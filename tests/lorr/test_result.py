"""`--result`: a LoRR run as the project's own result, read by the view and clean for the path validator."""

import json
import subprocess
import sys

from tsotan_dist.lorr.problem import load_problem, makespan_problem
from tsotan_dist.lorr.result import to_result
from tsotan_dist.lorr.run import LorrSettings, run_lorr
from tsotan_dist.render import Mission
from tsotan_dist.result_validation import executed_path_violations
from tsotan_view.replay import replay_document

from .helpers import write_problem
from .test_run import OPEN_MAP, TASKS


def test_a_lifelong_run_is_a_valid_result(tmp_path):
    problem = load_problem(write_problem(tmp_path, rows=OPEN_MAP, starts=(1, 4, 19, 34), tasks=TASKS, horizon=60))
    run = run_lorr(problem, LorrSettings(steps=60))
    result = to_result(problem, run, "minsum", 0, 1000.0)
    done = [task for task in result["tasks"] if task["status"] == "completed"]
    assert len(done) == run.world.log.finished > 0
    assert result["makespan"] is None and not result["completed"]          # LoRR's horizon stopped it
    assert executed_path_violations(result) == []
    assert len(Mission.from_result(result).robots) == 4
    assert replay_document(result)["frames"]
    assert all(len(robot["path"]) <= 61 for robot in result["robots"])


def test_a_makespan_run_has_its_makespan(tmp_path):
    problem = makespan_problem(load_problem(write_problem(tmp_path, rows=OPEN_MAP, starts=(1, 4, 19, 34),
                                                          tasks=TASKS)), 8, False)
    run = run_lorr(problem, LorrSettings(steps=500))
    result = to_result(problem, run, "minsum", 0, 1000.0)
    assert result["completed"] and result["makespan"] == run.world.t
    assert {task["status"] for task in result["tasks"]} == {"completed"}
    assert executed_path_violations(result) == []


def test_cli_writes_the_result(tmp_path):
    path = write_problem(tmp_path, rows=OPEN_MAP, starts=(1, 4, 19, 34), tasks=TASKS)
    out = tmp_path / "result.json"
    run = subprocess.run([sys.executable, "-m", "tsotan_dist", "lorr", str(path), "--steps", "30", "--quiet",
                          "--result", str(out)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert json.loads(out.read_text())["schema"] == "tsotan.result/1"
