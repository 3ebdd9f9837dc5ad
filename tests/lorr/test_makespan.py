"""Makespan mode: only the first N tasks, the run ends with the last one, its makespan beside Omega_0."""

import json
import subprocess
import sys

import pytest

from tsotan_dist.lorr.check import check_output
from tsotan_dist.lorr.output import to_json
from tsotan_dist.lorr.problem import LorrError, load_problem, makespan_problem
from tsotan_dist.lorr.run import LorrSettings, run_lorr
from tsotan_dist.lorr.schedulers import TaskCosts
from tsotan_dist.lorr.tsotan_scheduler import omega_zero
from tsotan_dist.paths.heading import HeadingDistances

from .helpers import write_problem
from .test_run import OPEN_MAP, TASKS


@pytest.fixture
def problem(tmp_path):
    return load_problem(write_problem(tmp_path, rows=OPEN_MAP, starts=(1, 4, 19, 34), tasks=TASKS, horizon=60))


@pytest.mark.parametrize("reveal", [False, True])
@pytest.mark.parametrize("method", ["greedy", "minsum", "tsotan"])
def test_the_run_ends_with_its_last_task_and_replays_clean(problem, method, reveal):
    n = 11                                          # more than the 8 task lines: lines are taken cyclically
    limited = makespan_problem(problem, n, reveal)
    run = run_lorr(limited, LorrSettings(steps=500, method=method))
    world = run.world
    assert world.log.finished == n and world.t == max(world.finished_at) < 500
    assert [task for task, _, _ in world.log.tasks] == list(range(n))      # no task past the first N
    if not reveal:
        assert {revealed for _, revealed, _ in world.log.tasks} == {0}
    report = check_output(limited, to_json(limited, world.log))
    assert report.ok, report.errors
    assert report.recount == n
    omega = omega_zero(TaskCosts(HeadingDistances(world.grid)), limited)
    assert 0 < omega <= world.t                     # a proven lower bound of the makespan


def test_reveal_keeps_lorr_pool(problem):
    limited = makespan_problem(problem, 11, reveal=True)
    assert limited.pool_size == problem.pool_size and makespan_problem(problem, 11, False).pool_size == 11


def test_omega_zero_of_one_robot_is_its_route(tmp_path):
    # One robot at cell 0 facing east, one task (3,): 3 forward moves on an open row; Omega_0 = 3.
    one = load_problem(write_problem(tmp_path, rows=["....", "....", "....", "...."], starts=(0,), tasks=((3,),)))
    limited = makespan_problem(one, 1, False)
    assert omega_zero(TaskCosts(HeadingDistances(run_lorr(limited, LorrSettings(steps=10)).world.grid)), limited) == 3
    assert run_lorr(limited, LorrSettings(steps=10)).world.t == 3


def test_bad_task_count_is_refused(problem):
    with pytest.raises(LorrError, match="positive"):
        makespan_problem(problem, 0, False)


def test_cli_reports_makespan_and_the_check_replays_it(tmp_path):
    path = write_problem(tmp_path, rows=OPEN_MAP, starts=(1, 4, 19, 34), tasks=TASKS)
    out = tmp_path / "out.json"
    run = subprocess.run([sys.executable, "-m", "tsotan_dist", "lorr", str(path), "--tasks", "8", "--quiet",
                          "--out", str(out)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout)
    assert summary["all_done"] and summary["makespan"] == summary["steps"]
    assert summary["makespan_over_omega_0"] == pytest.approx(summary["makespan"] / summary["omega_0"], abs=1e-3)
    check = subprocess.run([sys.executable, "-m", "tsotan_dist", "lorr-check", str(path), str(out), "--tasks", "8",
                            "--json"], capture_output=True, text=True)
    assert json.loads(check.stdout)["recount"] == 8
    bad = subprocess.run([sys.executable, "-m", "tsotan_dist", "lorr", str(path), "--reveal", "--quiet"],
                         capture_output=True, text=True)
    assert bad.returncode != 0 and len(bad.stderr.strip().splitlines()) == 1 and "--tasks" in bad.stderr
