"""Whole runs: the output replays with 0 errors and its recount; same seed, same run; the CLI."""

import json
import subprocess
import sys

import pytest

from tsotan_dist.lorr.check import check_output
from tsotan_dist.lorr.output import to_json
from tsotan_dist.lorr.problem import load_problem
from tsotan_dist.lorr.run import LorrSettings, run_lorr

from .helpers import RANDOM_01, needs_lorr, write_problem

OPEN_MAP = ["......", "..@...", "......", "...@..", "......", "......"]
TASKS = ((0, 35), (5,), (30, 7, 20), (14, 22), (33, 2), (11, 24, 6), (18,), (29, 3))


@pytest.fixture
def problem(tmp_path):
    return load_problem(write_problem(tmp_path, rows=OPEN_MAP, starts=(1, 4, 19, 34), tasks=TASKS, horizon=60))


@pytest.mark.parametrize("method", ["greedy", "minsum", "tsotan"])
def test_run_replays_clean(problem, method):
    run = run_lorr(problem, LorrSettings(steps=60, method=method))
    data = to_json(problem, run.world.log)
    report = check_output(problem, data)
    assert report.ok, report.errors
    assert report.recount == data["numTaskFinished"] == run.world.log.finished > 0
    assert len(data["actualPaths"][0].split(",")) == 60 and data["numPlannerErrors"] == 0


def test_same_seed_same_run(problem):
    first, second = (to_json(problem, run_lorr(problem, LorrSettings(steps=40)).world.log) for _ in range(2))
    for data in (first, second):
        del data["plannerTimes"]
    assert first == second


def test_progress_reports_the_run_as_it_goes(problem):
    seen = []
    run_lorr(problem, LorrSettings(steps=20), progress=lambda r: seen.append((r.world.t, r.world.log.finished)),
             progress_every_s=0)
    assert [t for t, _ in seen] == list(range(1, 21))
    assert [f for _, f in seen] == sorted(f for _, f in seen)


def test_settings_validate_themselves():
    for bad in ({"steps": 0}, {"steps": 5, "step_budget_ms": 0}, {"steps": 5, "method": "best"}):
        with pytest.raises(ValueError):
            LorrSettings(**bad)


def test_tiny_budget_times_out_like_the_start_kit(problem):
    run = run_lorr(problem, LorrSettings(steps=30, step_budget_ms=1e-6))
    log = run.world.log
    assert log.timeouts > 0 and len(log.actual[0]) == 30
    assert check_output(problem, to_json(problem, log)).ok


def tsotan(*args):
    return subprocess.run([sys.executable, "-m", "tsotan_dist", *map(str, args)], capture_output=True, text=True,
                          timeout=300)


def test_cli_writes_a_checked_output(tmp_path, problem):
    path = tmp_path / "tiny.domain" / "TINY.json"
    out = tmp_path / "out.json"
    done = tsotan("lorr", path, "--method", "greedy", "--out", out)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["steps"] == 60 and summary["planner_errors"] == 0     # T from simulation_time.json
    assert "t=60/60 tasks finished" in done.stderr                        # live progress, last line
    checked = tsotan("lorr-check", path, out)
    assert checked.returncode == 0 and f"recounted {summary['tasks_finished']}" in checked.stdout


def test_cli_errors_are_one_line(tmp_path, capsys):
    from tsotan_dist.cli import main

    path = write_problem(tmp_path)                    # no simulation_time.json
    for args, message in (((path,), "give --steps"), ((path, "--steps", "0"), "steps must be a positive"),
                          ((tmp_path / "none.json",), "cannot read")):
        assert main(["lorr", *map(str, args)]) == 2     # refused before a step runs: in this process
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1 and "Traceback" not in err, err


@needs_lorr
def test_random_01_short_run_is_clean():
    problem = load_problem(RANDOM_01)
    run = run_lorr(problem, LorrSettings(steps=40))
    report = check_output(problem, to_json(problem, run.world.log))
    assert report.ok and report.recount == run.world.log.finished
