"""Whole missions in one process: determinism, safety of every executed path, faults."""

import json
import re

import pytest

from tsotan_dist.cli import main
from tsotan_dist.config import spec_from_dict
from tsotan_dist.result_validation import executed_path_violations
from tsotan_dist.runner import mission_result, progress_line, without_timings
from tsotan_dist.simulator import simulate

SMALL = {"map": {"generator": "random", "width": 16, "height": 16, "seed": 2},
         "robots": {"count": 3}, "tasks": {"initial": 4, "queued": 4, "probability": 0.3}}


@pytest.mark.parametrize("method", ["tsotan", "complete", "greedy"])
def test_missions_complete_safely(method):
    result = mission_result(simulate(spec_from_dict({**SMALL, "tsotan": {"method": method}}), seed=4))
    assert result["completed"]
    assert all(task["status"] == "completed" for task in result["tasks"])
    assert executed_path_violations(result) == []
    for task in result["tasks"]:
        robot = next(r for r in result["robots"] if r["id"] == task["completed_by"])
        path = robot["path"]
        assert path[min(task["completed_at"], len(path) - 1)] == task["cell"]


@pytest.mark.parametrize("planner", ["pibt", "lacam", "lacam+pbs"])
def test_missions_with_the_dense_crowd_planners_complete_safely(planner):
    spec = spec_from_dict({**SMALL, "robots": {"count": 8}, "tsotan": {"planner": planner}})
    result = mission_result(simulate(spec, seed=4))
    assert result["completed"] and all(task["status"] == "completed" for task in result["tasks"])
    assert executed_path_violations(result) == []


def test_same_seed_same_result():
    spec = spec_from_dict(SMALL)
    first, second = (without_timings(mission_result(simulate(spec, seed=9))) for _ in range(2))
    assert first == second
    other = without_timings(mission_result(simulate(spec, seed=10)))
    assert other["robots"] != first["robots"]


def test_killed_robot_stops_and_loses_no_task():
    spec = spec_from_dict({**SMALL, "faults": [{"robot": "r1", "t": 6}]})
    result = mission_result(simulate(spec, seed=4))
    failed = next(r for r in result["robots"] if r["id"] == "r1")
    assert failed["failed_at"] == 6 and len(failed["path"]) <= 7
    assert all(task["status"] == "completed" for task in result["tasks"])
    assert all(task["completed_by"] != "r1" or task["completed_at"] <= 6 for task in result["tasks"])
    dead_cell = failed["path"][-1]
    for robot in result["robots"]:
        if robot["id"] != "r1":
            assert dead_cell not in robot["path"][7:]
    assert executed_path_violations(result) == []


def test_planning_time_can_cost_mission_time():
    free = mission_result(simulate(spec_from_dict(SMALL), seed=4))
    charged = mission_result(simulate(spec_from_dict({**SMALL, "mission": {"planning_costs_time": True,
                                                                             "step_s": 0.001}}), seed=4))
    assert charged["completed"] and charged["makespan"] > free["makespan"]


def test_simulate_command_writes_the_contract_result(tmp_path, capsys):
    config = tmp_path / "m.toml"
    config.write_text('seed = 3\n[map]\ngenerator = "forest"\nwidth = 14\nheight = 14\n'
                      '[robots]\ncount = 2\n[tasks]\ninitial = 3\nqueued = 2\n')
    out = tmp_path / "r.json"
    assert main(["simulate", str(config), "--out", str(out), "--quiet"]) == 0
    result = json.loads(out.read_text())
    assert result["schema"] == "tsotan.result/1" and result["seed"] == 3
    assert {"map", "robots", "tasks", "makespan", "runtime_s", "initial_runtime_s", "reassignments",
            "deadlocks", "bounds"} <= set(result)
    assert "makespan" in capsys.readouterr().out


def test_progress_lines_show_where_the_last_decision_s_time_went():
    snapshots = []
    outcome = simulate(spec_from_dict(SMALL), seed=4, on_progress=snapshots.append)
    decided = {entry["t"]: entry for entry in outcome.policy.bounds if "runtime_s" in entry}
    for snapshot in snapshots:
        line = progress_line(snapshot)
        shown = re.search(r"decision t=(\d+) (\d+) ms = gather (\d+) \+ solve (\d+) \+ plan (\d+)$", line)
        entry = decided[int(shown.group(1))]
        assert int(shown.group(1)) <= snapshot["t"]
        assert int(shown.group(2)) == round(1000 * entry["runtime_s"])
        assert [int(shown.group(k)) for k in (3, 4, 5)] == [round(1000 * entry["split"][p])
                                                            for p in ("gather", "solve", "plan")]
        assert int(shown.group(1)) == max(t for t in decided if t <= snapshot["t"])   # the last one so far


def test_simulate_command_rejects_a_bad_config(tmp_path, capsys):
    config = tmp_path / "bad.toml"
    config.write_text("[tsotan]\ngamma = 0.2\n")
    assert main(["simulate", str(config)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "tsotan.gamma" in err


def test_heterogeneous_robots_complete_safely():
    spec = spec_from_dict({
        "seed": 2, "map": {"generator": "forest", "width": 30, "height": 30, "seed": 4},
        "robots": {"list": [{"id": "fast", "speed": 2}, {"id": "diag", "connectivity": 8, "radius": 0.45},
                            {"id": "big", "radius": 0.5}, {"id": "plain"}]},
        "tasks": {"initial": 8, "queued": 8},
    })
    result = mission_result(simulate(spec))
    assert result["completed"]
    assert executed_path_violations(result) == []
    fast = next(r for r in result["robots"] if r["id"] == "fast")
    assert fast["speed"] == 2
