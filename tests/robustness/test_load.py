"""Load: 200 task submissions from 4 concurrent submitters (own sessions) into a launched mission. Every one is
acknowledged, then completed or rejected with a reason; none is lost. (`scripts/bench_robustness.py --part load`
runs 1,000 and prints latencies and memory.)"""

import json

import numpy as np
import pytest

from tsotan_dist.config import load_config
from tsotan_dist.mission import build_mission
from tsotan_dist.transport.load import submit_concurrently

from launching import client_file, finish, mission_processes, wait_for_line
from robustness_support import check_result, mission_toml

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]


def test_200_concurrent_submissions_are_all_acknowledged_and_none_is_lost(launcher, tmp_path, endpoint, mission):
    config = tmp_path / "mission.toml"
    # One late queued task keeps the mission open while the submissions arrive.
    config.write_text(mission_toml(robots=4, initial=2, queued=1, probability=0.01, tick_s=0.02, size=16,
                                   method="greedy"))
    grid = build_mission(load_config(config)).grid
    free = grid.free_cells()
    rng = np.random.default_rng(7)
    cells = [tuple(map(int, free[i])) for i in rng.integers(len(free), size=196)]
    blocked = next((x, y) for y in range(grid.height) for x in range(grid.width) if not grid.is_free((x, y)))
    cells += [blocked, (99, 0), blocked, (0, 99)]       # 4 that must be refused
    out = tmp_path / "result.json"
    process = launcher("launch", str(config), "--listen", endpoint, "--mission", mission, "--out", str(out),
                       stderr_to_file=True)
    wait_for_line(process.stdout, "robots are up")
    submissions = submit_concurrently(endpoint, mission, cells, submitters=4, within_s=4.0,
                                      config_file=str(client_file(out, "submitter")))   # authentication on
    assert len(submissions) == 200 and all(s.reply is not None for s in submissions)
    accepted = {s.task_id for s in submissions if s.reply.accepted}
    refused = [s for s in submissions if not s.reply.accepted]
    assert len(accepted) == 196 and len(refused) == 4 and all(s.reply.reason for s in refused)
    _, stderr = finish(process, 240)
    assert process.returncode == 0, stderr[-2000:]
    result = json.loads(out.read_text())
    assert result["completed"], result["stopped_reason"]
    tasks = {task["id"]: task for task in result["tasks"]}
    assert all(tasks[task_id]["status"] == "completed" for task_id in accepted)
    assert sum(1 for task in tasks.values() if task["id"].startswith("load-") and task["status"] == "rejected") == 4
    check_result(result, accepted_ids=accepted)
    assert mission_processes(mission) == []
