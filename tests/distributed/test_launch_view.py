"""`tsotan launch --view PORT`: the live view starts with the mission and shows it to its end."""

import json
import re
import time
import urllib.request

import pytest

from launching import view_url, wait_for_line


def _get(url: str) -> dict:
    with urllib.request.urlopen(url, timeout=10) as response:
        return json.loads(response.read())


@pytest.mark.zenoh
@pytest.mark.timeout(180)
def test_launch_view_serves_the_mission_it_launched(launcher, endpoint, mission, small_config, tmp_path):
    process = launcher("launch", str(small_config(tick_s=0.05)), "--listen", endpoint, "--mission", mission,
                       "--out", str(tmp_path / "result.json"), "--view", "0")
    url = re.search(r"live view at (\S+)", "".join(wait_for_line(process.stdout, "live view at", 60))).group(1)
    deadline = time.monotonic() + 120
    state = _get(view_url(url, "api/state"))
    while state["frame"]["over"] is None and time.monotonic() < deadline:
        time.sleep(0.2)
        state = _get(view_url(url, "api/state"))
    frame = state["frame"]
    assert frame["over"] == "mission over" and state["info"]["mission"] == mission
    assert len(frame["robots"]) == 3 and {r["state"] for r in frame["robots"]} <= {"parked", "moving"}
    assert state["history"] and state["history"][-1]["t"] == frame["t"]
    process.communicate(timeout=60)
    result = json.loads((tmp_path / "result.json").read_text())
    assert process.returncode == 0
    assert sorted(t["id"] for t in frame["tasks"] if t["state"] == "done") == sorted(
        t["id"] for t in result["tasks"] if t["status"] == "completed")
    assert frame["t"] >= result["makespan"]
