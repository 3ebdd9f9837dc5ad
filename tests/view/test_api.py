"""The console's HTTP API against a launched mission, with a plain HTTP client: submit (one, a batch,
rejected ones with the coordinator's reasons), cancel, list, the events stream, and the OpenAPI
document validated."""

import json
import re
import time
import urllib.error
import urllib.request

import pytest

from tsotan_dist.config import load_config
from tsotan_dist.mission import build_mission
from tsotan_view.doors import derived_token, credential_secret

from launching import client_file, mission_processes, mission_toml, wait_for_line

pytestmark = [pytest.mark.zenoh, pytest.mark.timeout(240)]

MISSION = mission_toml(robots=3, initial=3, queued=3, probability=0.3, tick_s=0.2)


def call(base: str, method: str, path: str, token: str, body=None) -> tuple[int, dict]:
    data = None if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
    request = urllib.request.Request(base + path, data=data, method=method,
                                     headers={"Authorization": f"Bearer {token}", "Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(request, timeout=15) as response:
            return response.status, json.loads(response.read())
    except urllib.error.HTTPError as error:
        return error.code, json.loads(error.read())


def events_until(base: str, token: str, wanted, timeout_s: float = 30.0) -> list[dict]:
    request = urllib.request.Request(base + "/api/events", headers={"Authorization": f"Bearer {token}"})
    seen = []
    deadline = time.monotonic() + timeout_s
    with urllib.request.urlopen(request, timeout=timeout_s) as stream:
        assert stream.headers["Content-Type"].startswith("text/event-stream")
        while time.monotonic() < deadline:
            line = stream.readline().decode()
            if line.startswith("data: "):
                seen.append(json.loads(line[6:]))
                if wanted(seen[-1]):
                    return seen
    raise AssertionError(f"never saw the event; saw {seen}")


def test_the_api_runs_a_mission(launcher, endpoint, mission, tmp_path):
    validator = pytest.importorskip("openapi_spec_validator", reason="pip install openapi-spec-validator (test extras)")
    config = tmp_path / "mission.toml"
    config.write_text(MISSION)
    out = tmp_path / "api.json"
    process = launcher("launch", str(config), "--listen", endpoint, "--mission", mission, "--out", str(out),
                       "--view", "0", stderr_to_file=True)
    url = re.search(r"live view at (\S+)", "".join(wait_for_line(process.stdout, "live view at", 60))).group(1)
    base, write = url.split("/?token=")
    read = derived_token(credential_secret(client_file(out, "viewer")), mission, "read")
    grid = build_mission(load_config(config)).grid
    free = grid.free_cells()
    blocked = next((x, y) for y in range(grid.height) for x in range(grid.width) if not grid.is_free((x, y)))

    status, document = call(base, "GET", "/api/openapi.json", read)
    assert status == 200
    validator.validate(document)
    status, mission_now = call(base, "GET", "/api/mission", write)
    assert status == 200 and mission_now["can_write"] and mission_now["mission"] == mission
    assert call(base, "GET", "/api/mission", read)[1]["can_write"] is False
    assert call(base, "POST", "/api/tasks", read, {"x": 1, "y": 1})[0] == 403

    status, reply = call(base, "POST", "/api/tasks", write, {"x": free[-1][0], "y": free[-1][1], "id": "far"})
    assert status == 201 and reply == {"status": "accepted", "id": "far", "cell": list(free[-1]), "reason": None}
    status, reply = call(base, "POST", "/api/tasks", write, {"cell": list(blocked)})
    assert status == 422 and reply["status"] == "rejected" and "obstacle" in reply["reason"]
    status, batch = call(base, "POST", "/api/tasks", write,
                         {"tasks": [{"cell": list(free[-2]), "id": "b1"}, {"errands": [list(free[-3])]},
                                    {"x": 99, "y": 0}, {"errands": [list(free[-4]), list(free[-6])], "id": "c1"}]})
    assert status == 200 and [r["status"] for r in batch["replies"]] == ["accepted", "accepted", "rejected",
                                                                         "accepted"]
    assert batch["replies"][3]["errands"] == [list(free[-4]), list(free[-6])]
    assert "outside" in batch["replies"][2]["reason"]
    assert call(base, "POST", "/api/tasks", write, b"{not json")[0] == 400
    assert call(base, "POST", "/api/tasks", write, {"x": -1, "y": 2})[0] == 400
    assert call(base, "POST", "/api/tasks", write, [])[0] == 400

    status, cancelled = call(base, "DELETE", "/api/tasks/far", write)
    assert status == 200 and cancelled["status"] == "cancelled"
    assert call(base, "DELETE", "/api/tasks/far", write)[0] == 200
    status, unknown = call(base, "DELETE", "/api/tasks/nothing-here", write)
    assert status == 404 and unknown["status"] == "unknown"
    assert call(base, "DELETE", "/api/tasks/far", read)[0] == 403
    seen = events_until(base, read, lambda e: e["type"] == "task_cancelled" and e["task"] == "far")
    assert any(e["type"] == "task_rejected" for e in seen)

    status, listing = call(base, "GET", "/api/tasks?state=cancelled", read)
    assert status == 200 and [t["id"] for t in listing["tasks"]] == ["far"]
    assert call(base, "GET", "/api/tasks?state=nonsense", read)[0] == 400
    status, listing = call(base, "GET", "/api/tasks", read)
    for task in listing["tasks"]:   # an assigned task's finish read off its robot's route, never in the past
        assert (task["estimate"] is None) == (task["estimated_finish"] is None)
        assert task["estimate"] is None or (task["state"] == "assigned" and task["estimated_finish"] >= listing["t"])
    status, robots = call(base, "GET", "/api/robots", read)
    assert status == 200 and [r["id"] for r in robots["robots"]] == ["r0", "r1", "r2"]
    assert all(r["state"] in ("moving", "parked", "deadlocked", "failed") for r in robots["robots"])
    process.communicate(timeout=150)
    assert process.returncode == 0
    result = json.loads(out.read_text())
    tasks = {task["id"]: task for task in result["tasks"]}
    assert tasks["far"]["status"] == "cancelled" and tasks["b1"]["status"] == "completed"
    assert tasks["c1"]["status"] == "completed" and [e["cell"] for e in tasks["c1"]["errands"]] == [
        list(free[-4]), list(free[-6])]
    assert mission_processes(mission) == []
