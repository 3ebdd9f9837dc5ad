"""The network bed's own arithmetic, without namespaces: what a case counts (lost, done twice, checker
violations) and the missions that last a given time (scripts/netbed.py)."""

from __future__ import annotations

import sys
import tomllib

from tsotan_dist.config import spec_from_dict
from tsotan_dist.mission import build_mission

from launching import REPO

sys.path.insert(0, str(REPO / "scripts"))
from netbed import checks, mission_text  # noqa: E402


def result(*, events: list[dict], tasks: list[dict], path: list[list[int]], completed: bool = True) -> dict:
    return {"completed": completed, "map": {"width": 3, "height": 1, "rows": ["..."]},
            "robots": [{"id": "r0", "radius": 0.3, "speed": 1, "connectivity": 4, "path": path, "failed_at": None}],
            "tasks": tasks, "events": events}


DONE = {"id": "t0", "cell": [2, 0], "released_at": 0, "status": "completed", "completed_at": 2, "completed_by": "r0"}


def test_a_clean_case_counts_nothing():
    clean = result(events=[{"t": 2, "type": "task_completed", "task": "t0"}], tasks=[DONE],
                   path=[[0, 0], [1, 0], [2, 0]])
    assert checks(clean) == {"completed": True, "lost": 0, "twice": 0, "violations": 0}


def test_lost_twice_and_a_teleport_are_each_counted():
    refused = {"id": "t1", "cell": None, "released_at": 0, "status": "rejected", "reason": "outside the map"}
    open_ = {"id": "t2", "cell": [1, 0], "released_at": 0, "status": "unfinished", "reason": "stopped"}
    bad = result(events=[{"t": 2, "type": "task_completed", "task": "t0"}] * 2, tasks=[DONE, refused, open_],
                 path=[[0, 0], [2, 0]], completed=False)       # two cells in one step: a teleport
    counted = checks(bad)
    assert (counted["completed"], counted["lost"], counted["twice"]) == (False, 1, 1)   # a refusal is not lost
    assert counted["violations"] >= 1


def test_a_mission_made_to_last_releases_its_last_task_then_on_a_free_cell():
    plain = build_mission(spec_from_dict(tomllib.loads(mission_text(robots=2, initial=4, queued=0))))
    lasting = build_mission(spec_from_dict(tomllib.loads(mission_text(robots=2, initial=4, queued=0, last_at=90))))
    assert [r.start for r in lasting.robots] == [r.start for r in plain.robots]
    assert [(r.cell, r.release) for r in lasting.releases][:-1] == [(r.cell, r.release) for r in plain.releases]
    last = lasting.releases[-1]
    assert last.release == 90 and lasting.grid.is_free(last.cell)
    assert last.cell not in {r.start for r in lasting.robots} | {r.cell for r in plain.releases}
