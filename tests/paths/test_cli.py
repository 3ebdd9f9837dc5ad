import json
import subprocess
import sys
from pathlib import Path

import pytest

from tsotan_dist.cli import main
from tsotan_dist.graphs import RobotGraph
from tsotan_dist.maps import GridMap
from tsotan_dist.paths import PlanningAgent, validate_paths

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "paths-small.json"


def agents_of(instance):
    grid = GridMap(tuple(instance["map"]["rows"]))
    return [PlanningAgent(str(i), RobotGraph(grid, a.get("connectivity", 4), a.get("speed", 1)), tuple(a["start"]),
                          tuple(tuple(g) for g in a["goals"]), a["radius"]) for i, a in enumerate(instance["agents"])]


@pytest.mark.parametrize("planner", ("cbs", "pbs", "pibt", "lacam"))
def test_example_instance_end_to_end(planner):
    done = subprocess.run([sys.executable, "-m", "tsotan_dist.cli", "paths", str(EXAMPLE), "--planner", planner],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    answer = json.loads(done.stdout)
    instance = json.loads(EXAMPLE.read_text())
    assert {"paths", "makespan", "sum_of_costs", "runtime_s"} <= set(answer)
    assert answer["completed"] and answer["deadlocked"] == []
    assert validate_paths(agents_of(instance), [[tuple(c) for c in p] for p in answer["paths"]]) == []
    assert answer["makespan"] == max(len(p) - 1 for p, a in zip(answer["paths"], instance["agents"]) if a["goals"])
    # Exit 0 means every agent ends on its last goal (classic semantics); first visits come no later.
    assert all(p[-1] == a["goals"][-1] for p, a in zip(answer["paths"], instance["agents"]) if a["goals"])
    assert answer["first_visit_sum_of_costs"] <= answer["sum_of_costs"]
    assert answer["first_visit_makespan"] <= answer["makespan"]


BASE = {"map": {"rows": ["....", ".@..", "...."]},
        "agents": [{"start": [0, 0], "goals": [[3, 2]], "radius": 0.3},
                   {"start": [3, 0], "goals": [[0, 2]], "radius": 0.3}], "window": 6, "horizon": 3}


def variant(**changes):
    data = json.loads(json.dumps(BASE))
    for key, value in changes.items():
        if key.startswith("agent1_"):
            data["agents"][1][key[len("agent1_"):]] = value
        else:
            data[key] = value
    return data


@pytest.mark.parametrize("data, message", [
    (variant(agent1_start=[1, 1]), "obstacle"),
    (variant(agent1_goals=[[1, 1]]), "obstacle"),
    (variant(agent1_radius=0), "radius"),
    (variant(agent1_start=[0, 0]), "collision"),
    (variant(agent1_start=[1, 0], agent1_radius=0.8), "collision"),
    (variant(horizon=8), "horizon"),
    (variant(window=0), "window"),
    ({"map": {"rows": ["..@..", "..@.."]}, "agents": [{"start": [0, 0], "goals": [[4, 0]], "radius": 0.3}]},
     "unreachable"),
    ({"agents": []}, "map"),
])
def test_bad_instances_are_one_line_user_errors(tmp_path, capsys, data, message):
    path = tmp_path / "instance.json"
    path.write_text(json.dumps(data))
    assert main(["paths", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and message in err


def test_malformed_json_and_missing_file(tmp_path, capsys):
    path = tmp_path / "broken.json"
    path.write_text("{\"map\": ")
    assert main(["paths", str(path)]) == 2
    assert "not valid JSON" in capsys.readouterr().err
    assert main(["paths", str(tmp_path / "missing.json")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_help_works(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["paths", "--help"])
    assert exit_.value.code == 0 and "--planner" in capsys.readouterr().out


def test_deadlock_example_reports_the_deadlocked_robots(capsys):
    example = EXAMPLE.with_name("paths-deadlock.json")
    assert main(["paths", str(example), "--planner", "pbs"]) == 1
    answer = json.loads(capsys.readouterr().out)
    assert not answer["completed"] and sorted(answer["deadlocked"]) == ["east", "west"]
    instance = json.loads(example.read_text())
    assert validate_paths(agents_of(instance), [[tuple(c) for c in p] for p in answer["paths"]],
                          check_goals=False) == []


@pytest.mark.parametrize("planner", ("lacam", "lacam+pbs"))
def test_lacam_solves_the_example_pbs_deadlocks_on(capsys, planner):
    example = EXAMPLE.with_name("paths-deadlock.json")
    assert main(["paths", str(example), "--planner", planner]) == 0
    answer = json.loads(capsys.readouterr().out)
    assert answer["completed"]
    # PBS's windows jam both robots before LaCAM's solution takes over; a completed run leaves nobody stuck.
    assert answer["deadlocked"] == []
    instance = json.loads(example.read_text())
    assert validate_paths(agents_of(instance), [[tuple(c) for c in p] for p in answer["paths"]]) == []
    assert all(p[-1] == a["goals"][-1] for p, a in zip(answer["paths"], instance["agents"]) if a["goals"])


ROTATE = {"map": {"rows": [".....", ".@.@.", ".....", ".@..."]}, "motion": "rotate", "window": 6, "horizon": 3,
          "agents": [{"id": "a", "start": [0, 0], "goals": [[4, 3]], "heading": "W"},
                     {"id": "b", "start": [4, 3], "goals": [[0, 0]], "heading": 3}]}


def test_paths_with_headings(tmp_path, capsys):
    from tsotan_dist.paths.validator import validate_headings
    path = tmp_path / "rotate.json"
    path.write_text(json.dumps(ROTATE))
    assert main(["paths", str(path)]) == 0
    answer = json.loads(capsys.readouterr().out)
    grid = GridMap(tuple(ROTATE["map"]["rows"]))
    graph = RobotGraph(grid)
    agents = [PlanningAgent("a", graph, (0, 0), ((4, 3),), 0.3, 2), PlanningAgent("b", graph, (4, 3), ((0, 0),), 0.3, 3)]
    cells = [[tuple(c) for c in p] for p in answer["paths"]]
    assert answer["completed"] and validate_headings(agents, cells, answer["headings"], [2, 3]) == []


@pytest.mark.parametrize("change, message", [
    ({"motion": "hover"}, "'motion' must be"),
    ({"agents": [{"start": [0, 0], "goals": [[4, 3]], "heading": "Q"}]}, "'heading' must be one of"),
    ({"motion": "grid"}, "'heading' needs"),
    ({"agents": [{"start": [0, 0], "goals": [[4, 3]], "radius": 0.5}]}, "needs every agent on a 4-connected"),
])
def test_paths_with_headings_refused_in_one_line(tmp_path, capsys, change, message):
    path = tmp_path / "rotate.json"
    path.write_text(json.dumps({**ROTATE, **change}))
    assert main(["paths", str(path)]) != 0
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_paths_with_headings_and_a_planner_without_them(tmp_path, capsys):
    path = tmp_path / "rotate.json"
    path.write_text(json.dumps(ROTATE))
    assert main(["paths", str(path), "--planner", "cbs"]) != 0
    assert "does not plan headings" in capsys.readouterr().err
