import json

import pytest

from tsotan_dist.lorr.problem import LorrError, load_problem, read_map

from .helpers import RANDOM_01, needs_lorr, write_problem


def test_tiny_problem_is_read(tmp_path):
    problem = load_problem(write_problem(tmp_path, horizon=40))
    assert (problem.map.rows, problem.map.cols) == (4, 4)
    assert not problem.map.free[5] and not problem.map.free[14] and problem.map.free[0]
    assert problem.starts == (0, 3)
    assert problem.tasks == ((15, 12), (2,), (8, 11, 4))
    assert problem.pool_size == 3 and problem.horizon == 40
    assert problem.task_line(4) == (2,)          # task k is line k mod m


def test_one_errand_2023_tasks_and_comments(tmp_path):
    problem = load_problem(write_problem(tmp_path, tasks=((2,), (7,)), version_line=False))
    assert problem.tasks == ((2,), (7,)) and problem.horizon is None


def test_first_team_size_agents_are_used(tmp_path):
    assert load_problem(write_problem(tmp_path, starts=(0, 3, 6), team_size=2)).starts == (0, 3)


def test_pool_size_truncates_like_the_start_kit(tmp_path):
    assert load_problem(write_problem(tmp_path, starts=(0, 3, 6), reveal=1.5)).pool_size == 4   # int(4.5)


def test_map_symbols(tmp_path):
    path = tmp_path / "m.map"
    path.write_text("type octile\nheight 1\nwidth 5\nmap\n@T.ES\n")
    assert read_map(path).free.tolist() == [False, False, True, True, True]


@pytest.mark.parametrize("change, message", [
    (lambda d: d / "tiny.domain" / "tiny.agents" and (d / "tiny.domain" / "tiny.agents").write_text("2\n0\n5\n"),
     "is an obstacle"),
    (lambda d: (d / "tiny.domain" / "tiny.agents").write_text("2\n0\n0\n"), "start on cell 0"),
    (lambda d: (d / "tiny.domain" / "tiny.agents").write_text("1\n0\n"), "teamSize asks for 2"),
    (lambda d: (d / "tiny.domain" / "tiny.tasks").write_text("2\n1,2\n"), "2 tasks announced, 1 found"),
    (lambda d: (d / "tiny.domain" / "tiny.tasks").write_text("1\n1,x\n"), "comma-separated"),
    (lambda d: (d / "tiny.domain" / "tiny.tasks").write_text("1\n99\n"), "outside the 4x4 map"),
    (lambda d: (d / "tiny.domain" / "maps" / "tiny.map").write_text("type octile\nheight 2\nwidth 2\nmap\n..\n"),
     "2 map rows announced, 1 found"),
    (lambda d: (d / "tiny.domain" / "maps" / "tiny.map").write_text("type octile\nheight 1\nwidth 2\nmap\n.x\n"),
     "unknown map symbol"),
    (lambda d: (d / "tiny.domain" / "TINY.json").write_text("{"), "not valid JSON"),
    (lambda d: (d / "tiny.domain" / "TINY.json").write_text(json.dumps({"teamSize": 2})), "missing property 'mapFile'"),
    (lambda d: (d / "tiny.domain" / "tiny.tasks").unlink(), "cannot read"),
])
def test_bad_input_is_one_line(tmp_path, change, message):
    path = write_problem(tmp_path)
    change(tmp_path)
    with pytest.raises(LorrError, match=message) as caught:
        load_problem(path)
    assert "\n" not in str(caught.value)


@needs_lorr
def test_random_01_is_read():
    problem = load_problem(RANDOM_01)
    assert problem.team_size == 100 and problem.pool_size == 150 and problem.horizon == 600
    assert len(problem.tasks) == 100_000 and problem.tasks[0] == (566, 822, 422, 356)
    assert (problem.map.rows, problem.map.cols) == (32, 32)
