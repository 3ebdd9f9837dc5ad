"""The independent replay: the shipped best-known files pass; one negative test per violation kind."""

import copy
import json
import subprocess
import sys
import zipfile

import pytest

from tsotan_dist.lorr.check import check_output
from tsotan_dist.lorr.problem import LorrError, load_problem

from .helpers import LORR, needs_lorr, write_problem

# Tiny map (4x4): obstacles at cells 5 and 14; robots at 0 and 3 facing east.
# Tasks: 0 = (15, 12), 1 = (2,), 2 = (8, 11, 4); pool of 3. Robot 0 takes task 1 at t=1 and reaches cell 2 at t=2.
BASE = {
    "actionModel": "MAPF_T", "version": "2024 LoRR", "teamSize": 2, "numTaskFinished": 1, "makespan": 2,
    "numPlannerErrors": 0, "numScheduleErrors": 0, "numEntryTimeouts": 0,
    "start": [[0, 0, "E"], [0, 3, "E"]],
    "actualPaths": ["F,F,W", "W,W,W"], "plannerPaths": ["F,F,W", "W,W,W"], "plannerTimes": [0.0, 0.0, 0.0],
    "errors": [], "actualSchedule": ["1:1", ""], "plannerSchedule": ["1:1", ""], "scheduleErrors": [],
    "events": [[2, 0, 1, 1]],
    "tasks": [[0, 0, [3, 3, 3, 0]], [1, 0, [0, 2]], [2, 0, [2, 0, 2, 3, 1, 0]], [3, 2, [3, 3, 3, 0]]],
}


@pytest.fixture
def problem(tmp_path):
    return load_problem(write_problem(tmp_path))


def variant(**changes):
    data = copy.deepcopy(BASE)
    data.update(changes)
    return data


def test_valid_output_passes_and_is_recounted(problem):
    report = check_output(problem, BASE)
    assert report.ok, report.errors
    assert report.recount == 1 == report.claimed


@pytest.mark.parametrize("changes, message", [
    ({"actualPaths": ["F,F,W", "F,W,W"], "plannerPaths": ["F,F,W", "F,W,W"]}, "unallowed move"),          # off grid
    ({"actualPaths": ["F,R,F", "W,W,W"], "plannerPaths": ["F,R,F", "W,W,W"]}, "unallowed move"),          # obstacle
    ({"actualPaths": ["F,F,W", "C,C,F"], "plannerPaths": ["F,F,W", "C,C,F"]}, "vertex conflict"),
    ({"actualPaths": ["F,F,W", "X,W,W"], "plannerPaths": ["F,F,W", "X,W,W"]}, "unknown action"),
    ({"start": [[0, 1, "E"], [0, 3, "E"]]}, "starts at"),
    ({"numEntryTimeouts": 1}, "numEntryTimeouts is 1"),
    ({"actualPaths": ["T,F,F,W", "T,W,W,W"], "plannerPaths": ["T,F,F,W", "T,W,W,W"]}, "numEntryTimeouts is 0"),
    ({"plannerPaths": ["F,F,W", "R,W,W"]}, "planned actions are valid but were not executed"),
    ({"plannerPaths": ["F,F,W", "F,W,W"]}, "did not all wait"),
    ({"actualPaths": ["W,F,F", "W,W,W"], "plannerPaths": ["F,F,W", "F,W,W"], "actualSchedule": ["", ""],
      "numTaskFinished": 0, "events": []}, "numPlannerErrors is 0"),
    ({"actualSchedule": ["1:7", ""]}, "task 7, not revealed yet"),
    ({"actualSchedule": ["1:1", "3:1"]}, "task 1, already finished"),
    ({"actualSchedule": ["1:1", "1:1"]}, "given to robots 0 and 1"),
    ({"actualPaths": ["R,F,F,W", "W,W,W,W"], "plannerPaths": ["R,F,F,W", "W,W,W,W"],
      "actualSchedule": ["1:2,4:1", ""], "numTaskFinished": 0}, "leaves task 2, which it has opened"),
    ({"numTaskFinished": 2}, "the replay counts 1"),
    ({"events": []}, "events differ"),
    ({"tasks": BASE["tasks"][:3]}, "tasks differ"),
    ({"actualSchedule": ["9:1", ""]}, "outside 1..3"),
])
def test_each_violation_kind_is_reported(problem, changes, message):
    report = check_output(problem, variant(**changes))
    assert not report.ok
    assert any(message in line for line in report.errors), report.errors


def test_edge_conflict(tmp_path):
    problem = load_problem(write_problem(tmp_path, starts=(0, 1)))
    data = variant(start=[[0, 0, "E"], [0, 1, "W"]], actualPaths=["F,W,W", "F,W,W"], plannerPaths=None,
                   actualSchedule=["", ""], numTaskFinished=0, events=[])
    del data["plannerPaths"]
    assert any("edge conflict" in line for line in check_output(problem, data).errors)


@pytest.mark.parametrize("changes, message", [
    ({"teamSize": 3}, "teamSize is 3"),
    ({"actualPaths": ["F,F", "W,W,W"]}, "same number of actions"),
    ({"start": [[0, 0, "Q"], [0, 3, "E"]]}, "not \\[row, col, heading\\]"),
    ({"actualSchedule": ["1-1", ""]}, "not timestep:task"),
])
def test_malformed_files_are_one_line_errors(problem, changes, message):
    with pytest.raises(LorrError, match=message):
        check_output(problem, variant(**changes))


@needs_lorr
@pytest.mark.parametrize("number", [1, 2, 3, 4, 5])
def test_best_known_solutions_pass(number):
    problem = load_problem(LORR / "random.domain" / f"RANDOM-0{number}.json")
    with zipfile.ZipFile(LORR / "best_solutions" / f"MR24-RANDOM-0{number}.json.zip") as archive:
        data = json.loads(archive.read(archive.namelist()[0]))
    report = check_output(problem, data)
    assert report.ok, report.errors
    if "actualSchedule" in data:               # only RANDOM-02's file carries its schedule
        assert report.recount == data["numTaskFinished"]
    else:
        assert report.recount is None


def test_cli_reports_and_exits(tmp_path, problem):
    path = write_problem(tmp_path)
    good, bad = tmp_path / "good.json", tmp_path / "bad.json"
    good.write_text(json.dumps(BASE))
    bad.write_text(json.dumps(variant(numTaskFinished=5)))
    run = lambda out: subprocess.run([sys.executable, "-m", "tsotan_dist", "lorr-check", str(path), str(out)],
                                     capture_output=True, text=True, timeout=60)
    ok, fail = run(good), run(bad)
    assert ok.returncode == 0 and "0 errors" in ok.stdout and "recounted 1" in ok.stdout
    assert fail.returncode == 1 and "the replay counts 1" in fail.stdout
    missing = run(tmp_path / "nope.json")
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1 and "cannot read" in missing.stderr
