import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tsotan_dist.cli import main

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _run(capsys, *argv):
    code = main(["assign", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def test_small_example(capsys):
    code, out, err = _run(capsys, EXAMPLES / "assign-small.json")
    assert code == 0, err
    answer = json.loads(out)
    assert answer["assignment"] == [[1], [2]]
    assert (answer["makespan"], answer["sum_of_costs"], answer["lower_bound"], answer["optimal"]) == (5, 8, 5, True)
    assert answer["runtime_s"] >= 0


def test_partial_example_keeps_previous_tasks(capsys):
    code, out, err = _run(capsys, EXAMPLES / "assign-partial.json", "--time-limit", "5")
    assert code == 0, err
    answer = json.loads(out)
    assert 1 in answer["assignment"][0] and 2 in answer["assignment"][2]


def test_greedy_and_mu(capsys):
    code, out, _ = _run(capsys, EXAMPLES / "assign-small.json", "--method", "greedy")
    assert code == 0 and json.loads(out)["assignment"] == [[1], [2]]
    code, out, _ = _run(capsys, EXAMPLES / "assign-small.json", "--mu", "1.5")
    assert code == 0 and json.loads(out)["makespan"] <= 1.5 * 5


def _instance(tmp_path, data, raw=False):
    path = tmp_path / "instance.json"
    path.write_text(data if raw else json.dumps(data))
    return path


GOOD = [[[0, 5, 9], [0, 0, 4], [0, 4, 0]], [[0, 7, 3], [0, 0, 4], [0, 4, 0]]]


@pytest.mark.parametrize("data, message", [
    ("{not json", "invalid JSON"),
    ({"tasks": []}, '"costs"'),
    ({"costs": []}, "non-empty"),
    ({"costs": [[[0, 1], [0]]]}, "ragged"),
    ({"costs": [[[0, 1, 2], [0, 0, 1]]]}, "square"),
    ({"costs": [[[0, -1], [0, 0]]]}, ">= 0"),
    ({"costs": [[[0, "x"], [0, 0]]]}, "numbers"),
    ({"costs": [[[0, 1], [0, 0]], [[0, 1, 2], [0, 0, 1], [0, 1, 0]]]}, "same size"),
    ({"costs": GOOD, "previous": [[1]]}, "one list per robot"),
    ({"costs": GOOD, "previous": [[3], []]}, "not in 1..2"),
    ({"costs": GOOD, "previous": [[1], [1]]}, "twice"),
    ({"costs": GOOD, "previous": "no"}, "list of task lists"),
    ({"costs": [[[0, None], [0, 0]]]}, "cannot be reached"),
])
def test_malformed_instances_fail_with_one_line(tmp_path, capsys, data, message):
    path = _instance(tmp_path, data, raw=isinstance(data, str))
    code, out, err = _run(capsys, path)
    assert code == 2 and out == ""
    assert message in err and err.count("\n") == 1


def test_missing_file_and_bad_options(tmp_path, capsys):
    code, _, err = _run(capsys, tmp_path / "nope.json")
    assert code == 2 and "no such file" in err
    code, _, err = _run(capsys, EXAMPLES / "assign-small.json", "--mu", "0.9")
    assert code == 2 and "--mu" in err


def test_console_script_end_to_end():
    env = dict(os.environ, PYTHONPATH=str(EXAMPLES.parent))
    done = subprocess.run([sys.executable, "-c", "import sys; from tsotan_dist.cli import main; sys.exit(main())",
                           "assign", str(EXAMPLES / "assign-small.json")], capture_output=True, text=True, env=env,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["makespan"] == 5


def test_numpy_reading_and_the_item_by_item_check_agree(tmp_path, monkeypatch):
    from tsotan_dist.commands import assign
    data = {"costs": [[[0, 5, None], [0, 0, 4.5], [0, "inf", 0]], [[0, 7, 3], [0, 0, 4], [0, 4, 0]]]}
    path = _instance(tmp_path, data)
    fast, _ = assign.load_instance(str(path))
    monkeypatch.setattr(assign, "_fast_matrices", lambda text, costs: None)
    slow, _ = assign.load_instance(str(path))
    assert all((a == b).all() for a, b in zip(fast.costs, slow.costs)) and len(fast.costs) == 2
    assert fast.costs[0][0, 2] == float("inf") and fast.costs[0][2, 1] == float("inf")


@pytest.mark.parametrize("text", ['{"costs": [[[0, true], [0, 0]]]}', '{"costs": [[[0, NaN], [0, 0]]]}',
                                  '{"costs": [[[0, "nan"], [0, 0]]]}'])
def test_what_numpy_would_misread_is_still_refused(tmp_path, capsys, text):
    code, out, err = _run(capsys, _instance(tmp_path, text, raw=True))
    assert code == 2 and out == "" and err.count("\n") == 1


def test_the_solve_gets_what_reading_left_of_the_budget(capsys, monkeypatch):
    import tsotan_dist.assignment as assignment
    given = []
    real = assignment.solve

    def solve(problem, **options):
        given.append(options["time_limit_s"])
        return real(problem, **options)
    monkeypatch.setattr(assignment, "solve", solve)
    code, _, err = _run(capsys, EXAMPLES / "assign-small.json", "--time-limit", "5")
    assert code == 0, err
    # Reading the instance (and starting the process) came out of the 5 s: the solve was given less.
    assert len(given) == 1 and 0 < given[0] < 5.0
