"""The view with tasks of several errands: live, the bus's errand events move a task along its chain;
replayed, each frame says how many errands are reached; one-cell tasks are shown as before."""

import json

from tsotan_dist.protocol import MissionInfo, RobotHello, TaskEvent
from tsotan_dist.runner import mission_result
from tsotan_dist.simulator import simulate
from tsotan_dist.config import spec_from_dict
from tsotan_view.model import MissionView
from tsotan_view.replay import replay_document

ERRANDS = ((3, 1), (0, 0), (2, 1))


def _tasks(view):
    return {task["id"]: task for task in view.frame()["tasks"]}


def test_live_errand_events_move_the_task_along_its_chain():
    view = MissionView("m")
    view.apply(MissionInfo("m", ("....", "...."), 1.5, "tsotan", 10, 5))
    view.apply(RobotHello("r0", (0, 1), (0, 1), 0.4))
    view.set_alive("r0", True)
    view.apply(TaskEvent("accepted", "t0", ERRANDS[0], 0, errands=ERRANDS))
    view.apply(TaskEvent("accepted", "plain", (1, 1), 0))
    listed = {"released_at": 0, "ended_at": None, "reason": None}     # what the task table lists too
    assert _tasks(view)["t0"] == {"id": "t0", "cell": [3, 1], "state": "pending", "robot": None,
                                  "errands": [list(c) for c in ERRANDS], "reached": 0, **listed}
    assert _tasks(view)["plain"] == {"id": "plain", "cell": [1, 1], "state": "pending", "robot": None, **listed}
    view.apply(TaskEvent("assigned", "t0", ERRANDS[0], 1, robot="r0"))
    view.apply(TaskEvent("errand", "t0", ERRANDS[0], 4, robot="r0", errand=1))
    assert (_tasks(view)["t0"]["state"], _tasks(view)["t0"]["reached"]) == ("assigned", 1)
    view.apply(TaskEvent("reopened", "t0", ERRANDS[0], 5, robot="r0"))
    assert (_tasks(view)["t0"]["state"], _tasks(view)["t0"]["reached"], _tasks(view)["t0"]["robot"]) == \
        ("pending", 0, None)
    view.apply(TaskEvent("completed", "t0", ERRANDS[0], 9, robot="r0"))
    assert (_tasks(view)["t0"]["state"], _tasks(view)["t0"]["reached"]) == ("done", 3)


def test_a_replay_counts_the_errands_reached_frame_by_frame():
    spec = spec_from_dict({"map": {"generator": "random", "width": 10, "height": 10, "seed": 1},
                           "robots": {"count": 2}, "tasks": {"initial": 2, "queued": 0, "errands": 2}})
    result = mission_result(simulate(spec, 0))
    document = replay_document(json.loads(json.dumps(result)))
    for task in result["tasks"]:
        first, last = (errand["reached_at"] for errand in task["errands"])
        shown = [next(t for t in frame["tasks"] if t["id"] == task["id"]) for frame in document["frames"]]
        assert [entry["reached"] for entry in shown] == [(t >= first) + (t >= last) for t in range(len(shown))]
        assert all(entry["errands"] == [e["cell"] for e in task["errands"]] for entry in shown)
