"""A finished mission replayed: the same frames as the live page, one per timestep, from the result alone."""

import json

import pytest

from tsotan_dist.config import load_config
from tsotan_dist.render import RenderError
from tsotan_dist.runner import mission_result
from tsotan_dist.simulator import simulate
from tsotan_view.replay import replay_document

from launching import REPO

DEADLOCK_RESULT = {
    "schema": "tsotan.result/1", "method": "tsotan", "gamma": 2.0, "mission": "dl",
    "map": {"width": 4, "height": 1, "rows": ["...."]},
    "robots": [{"id": "r0", "radius": 0.3, "path": [[0, 0], [0, 0], [0, 0], [1, 0]], "failed_at": None},
               {"id": "r1", "radius": 0.5, "path": [[3, 0], [3, 0]], "failed_at": 1}],
    "tasks": [{"id": "t0", "cell": [2, 0], "released_at": 0, "status": "completed", "completed_at": 3,
               "completed_by": "r0"}],
    "makespan": 3, "bounds": [{"t": 0, "omega": 2, "assignment_makespan": 3}],
    "events": [{"t": 0, "type": "assigned", "task": "t0", "robot": "r0"},
               {"t": 1, "type": "deadlock", "robot": "r0", "cell": [0, 0], "tasks": ["t0"]}],
}


@pytest.fixture(scope="module")
def simulated():
    return mission_result(simulate(load_config(REPO / "configs" / "default.toml")))


def test_every_timestep_has_a_frame_where_each_robot_stands_on_its_path(simulated):
    document = replay_document(simulated)
    frames = document["frames"]
    last = max([simulated["makespan"]] + [len(robot["path"]) - 1 for robot in simulated["robots"]])
    assert len(frames) == last + 1
    for robot in simulated["robots"]:
        for t, frame in enumerate(frames):
            shown = next(r for r in frame["robots"] if r["id"] == robot["id"])
            assert shown["cell"] == robot["path"][min(t, len(robot["path"]) - 1)]
    assert document["info"]["mode"] == "replay" and document["info"]["gamma"] == simulated["gamma"]


def test_each_task_turns_done_at_its_completion_and_not_before(simulated):
    frames = replay_document(simulated)["frames"]
    for task in simulated["tasks"]:
        states = [next((s["state"] for s in f["tasks"] if s["id"] == task["id"]), "hidden") for f in frames]
        done_from = states.index("done")
        assert done_from == task["completed_at"] and set(states[done_from:]) == {"done"}
        assert "done" not in states[:done_from]


def test_the_chart_history_is_the_results_bounds(simulated):
    history = replay_document(simulated)["history"]
    assert [(p["t"], p["J"], p["omega"]) for p in history] == [
        (b["t"], b["assignment_makespan"], b["omega"]) for b in simulated["bounds"]]


def test_deadlocked_until_it_moves_failed_from_failed_at_and_both_occupy_their_cell():
    frames = replay_document(DEADLOCK_RESULT)["frames"]
    states = [[r["state"] for r in f["robots"]] for f in frames]
    assert states == [["moving", "parked"], ["deadlocked", "failed"], ["deadlocked", "failed"], ["parked", "failed"]]
    assert frames[1]["occupied"] == [[0, 0], [3, 0]] and frames[3]["occupied"] == [[3, 0]]
    assert frames[0]["robots"][0]["plan"] == [[0, 0], [0, 0], [0, 0], [1, 0]]
    assert frames[-1]["over"] == "mission over"


def test_the_example_result_replays_and_a_broken_one_is_refused():
    example = json.loads((REPO / "examples" / "result-small.json").read_text())
    assert replay_document(example)["info"]["gamma"] == 1.5   # written before results recorded gamma
    with pytest.raises(RenderError):
        replay_document({"schema": "tsotan.result/1", "map": {"rows": []}})


def test_a_robot_that_failed_and_came_back_is_failed_only_in_between():
    from tsotan_view.replay import replay_document
    result = json.loads((REPO / "examples" / "result-small.json").read_text())
    robot = result["robots"][0]["id"]
    result["events"] = list(result.get("events") or []) + [{"t": 2, "type": "robot_failed", "robot": robot},
                                                 {"t": 5, "type": "robot_rejoined", "robot": robot}]
    frames = replay_document(result)["frames"]
    states = [next(r["state"] for r in frame["robots"] if r["id"] == robot) for frame in frames[:7]]
    assert [s == "failed" for s in states] == [False, False, True, True, True, False, False]
