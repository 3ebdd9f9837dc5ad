"""The result of a mission that stopped before its end: open tasks are unfinished, not refused, and there is
no makespan (docs/result.md)."""

from tsotan_dist.commands.simulate import summary_line
from tsotan_dist.config import spec_from_dict
from tsotan_dist.runner import mission_result
from tsotan_dist.simulator import simulate

SMALL = {"map": {"generator": "random", "width": 16, "height": 16, "seed": 2},
         "robots": {"count": 2}, "tasks": {"initial": 6, "queued": 0}}


def test_a_stopped_mission_leaves_its_open_tasks_unfinished_and_has_no_makespan():
    stopped = mission_result(simulate(spec_from_dict({**SMALL, "mission": {"max_timesteps": 3}}), seed=1))
    assert not stopped["completed"] and stopped["stopped_reason"] == "reached mission.max_timesteps = 3"
    assert stopped["makespan"] is None
    open_tasks = [task for task in stopped["tasks"] if task["status"] != "completed"]
    assert open_tasks and all(task["status"] == "unfinished" for task in open_tasks)
    assert all(task["reason"] == "not completed: the mission stopped (reached mission.max_timesteps = 3)"
               for task in open_tasks)
    assert "makespan none (unfinished)" in summary_line(stopped) and "unfinished" in summary_line(stopped)


def test_a_finished_mission_has_its_makespan_and_no_unfinished_task():
    done = mission_result(simulate(spec_from_dict(SMALL), seed=1))
    assert done["completed"] and done["makespan"] == max(task["completed_at"] for task in done["tasks"])
    assert {task["status"] for task in done["tasks"]} == {"completed"}
