"""The page as a console, in a real browser (Debian's chromium, driven by Playwright), on launched
missions: a task submitted through the form by clicking a cell is accepted and seen done, an errand
chain too (clicking its cells); a task
cancelled with its table's button is cancelled in the result; a page from another origin reads
nothing (not over /ws either); a page opened late, with a robot failed, shows the coordinator's
counts."""

from __future__ import annotations

import json
import re
import threading
import time
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer

import pytest

from tsotan_dist.config import load_config
from tsotan_dist.keys import MissionKeys
from tsotan_dist.mission import build_mission
from tsotan_dist.protocol import ClockTick
from tsotan_dist.transport.sessions import SessionOptions, client_config, open_session

from launching import client_file, wait_for_line
from test_browser import CHROMIUM

pytestmark = [pytest.mark.zenoh, pytest.mark.slow,
              pytest.mark.skipif(not CHROMIUM.exists(), reason="no browser: `apt-get install -y chromium` "
                                                                "(Debian's package; .ci/run installs it)")]

MISSION = """
seed = 2
[map]
generator = "random"
width = 16
height = 16
obstacle_density = 0.12
seed = 5
[robots]
count = 4
[tasks]
initial = 4
queued = {queued}
probability = 0.25
[mission]
name = "unused"
tick_s = {tick_s}
decisions = "lockstep"
"""

EVIL_PAGE = """<!doctype html><html><body><pre id="out">running</pre><script>
const view = "http://127.0.0.1:{port}";
const out = [];
const done = () => {{ document.getElementById("out").textContent = JSON.stringify(out);
                     document.body.dataset.done = 1; }};
(async () => {{
  for (const path of ["/api/state", "/api/mission", "/api/tasks", "/"]) {{
    try {{
      const response = await fetch(view + path, {{credentials: "include"}});
      out.push([path, "read", response.status, (await response.text()).slice(0, 40)]);
    }} catch (error) {{ out.push([path, "blocked"]); }}
  }}
  try {{
    const response = await fetch(view + "/api/tasks", {{method: "POST", credentials: "include",
      headers: {{"Content-Type": "text/plain"}}, body: JSON.stringify({{x: 1, y: 1, id: "evil"}})}});
    out.push(["POST", "sent", response.status]);
  }} catch (error) {{ out.push(["POST", "blocked"]); }}
  const socket = new WebSocket("ws://127.0.0.1:{port}/ws");
  socket.onmessage = (event) => out.push(["ws", "message", String(event.data).slice(0, 40)]);
  socket.onclose = () => {{ out.push(["ws", "closed"]); done(); }};
  setTimeout(done, 5000);
}})();
</script></body></html>"""


def _launch(launcher, endpoint, mission, tmp_path, *extra, queued=10, tick_s=0.2):
    config = tmp_path / "mission.toml"
    config.write_text(MISSION.format(queued=queued, tick_s=tick_s))
    out = tmp_path / "result.json"
    process = launcher("launch", str(config), "--listen", endpoint, "--mission", mission, "--out", str(out),
                       "--view", "0", *extra, stderr_to_file=True)
    url = re.search(r"live view at (\S+)", "".join(wait_for_line(process.stdout, "live view at", 120))).group(1)
    return process, url, out, build_mission(load_config(config)).grid


def _click_cell(page, cell) -> str:
    """Click the middle of `cell` on the map; the coordinates the page shows on hover."""
    x, y = page.evaluate("""([x, y]) => {
        const map = document.getElementById('map');
        const point = map.createSVGPoint(); point.x = x + 0.5; point.y = y + 0.5;
        const screen = point.matrixTransform(map.getScreenCTM());
        return [screen.x, screen.y]; }""", list(cell))
    page.mouse.move(x, y)
    hover = page.text_content("#hover-cell")
    page.mouse.click(x, y)
    return hover


def _row_state(page, task_id: str) -> str | None:
    return page.evaluate("(id) => document.querySelector(`#task-table tr[data-id='${id}']`)?.dataset.state ?? null",
                         task_id)


def _until(page, condition, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        page.wait_for_timeout(100)
    raise AssertionError(f"the page never showed {what}")


@pytest.mark.timeout(400)
def test_an_operator_submits_and_cancels_from_the_page_and_another_origin_reads_nothing(
        launcher, endpoint, mission, tmp_path):
    playwright = pytest.importorskip("playwright.sync_api", reason="pip install playwright (the test extras)")
    process, url, out, grid = _launch(launcher, endpoint, mission, tmp_path, queued=16)
    free = grid.free_cells()
    target, far, chain = free[-1], free[-5], [free[-9], free[-13]]
    port = int(re.search(r":(\d+)/", url).group(1))
    (tmp_path / "evil").mkdir()
    (tmp_path / "evil" / "index.html").write_text(EVIL_PAGE.format(port=port))
    evil = ThreadingHTTPServer(("127.0.0.1", 0), partial(SimpleHTTPRequestHandler, directory=str(tmp_path / "evil")))
    threading.Thread(target=evil.serve_forever, daemon=True).start()
    with playwright.sync_playwright() as driver:
        browser = driver.chromium.launch(executable_path=str(CHROMIUM), args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1100})
            errors = []
            page.on("pageerror", lambda error: errors.append(str(error)))
            page.goto(url)
            page.wait_for_selector("#submit-button:not([disabled])", timeout=60_000)
            assert _click_cell(page, target) == f"{target[0]}, {target[1]}"
            assert page.input_value("#submit-x") == str(target[0]) and page.input_value("#submit-y") == str(target[1])
            page.fill("#submit-id", "form-1")
            page.click("#submit-button")
            _until(page, lambda: "accepted: form-1" in page.text_content("#submit-result"), 30, "form-1 accepted")
            page.check("#submit-chain-mode")
            for cell in chain:
                _click_cell(page, cell)
            assert page.text_content("#submit-chain") == " → ".join(f"[{x}, {y}]" for x, y in chain)
            page.fill("#submit-id", "form-3")
            page.click("#submit-button")
            _until(page, lambda: "accepted: form-3" in page.text_content("#submit-result"), 30, "form-3 accepted")
            page.uncheck("#submit-chain-mode")
            _click_cell(page, far)
            page.fill("#submit-id", "form-2")
            page.click("#submit-button")
            _until(page, lambda: "accepted: form-2" in page.text_content("#submit-result"), 30, "form-2 accepted")
            _until(page, lambda: _row_state(page, "form-2") in ("pending", "assigned"), 30, "form-2 in the table")
            page.click("#task-table tr[data-id='form-2'] button.cancel")
            _until(page, lambda: "cancel form-2: cancelled" in page.text_content("#submit-result"), 30,
                   "form-2 cancelled")
            _until(page, lambda: _row_state(page, "form-2") == "cancelled", 30, "form-2 cancelled in the table")
            page.click("#task-table tr[data-id='form-1']")          # a task's row selects its robot too
            # Another origin (a page of this machine on another port), with the view's cookie in this browser.
            other = browser.new_page()
            other.goto(f"http://127.0.0.1:{evil.server_address[1]}/index.html")
            other.wait_for_selector("body[data-done]", timeout=30_000)
            tried = json.loads(other.text_content("#out"))
            _until(page, lambda: _row_state(page, "form-1") == "done", 240, "form-1 done")
            _until(page, lambda: "mission over" in page.text_content("#connection"), 240, "the mission over")
            assert _row_state(page, "form-1") == "done"              # the page outlives the mission
            events = page.eval_on_selector_all("#events li", "items => items.map(i => i.dataset.type)")
        finally:
            browser.close()
            evil.shutdown()
    process.communicate(timeout=120)
    assert process.returncode == 0
    result = json.loads(out.read_text())
    tasks = {task["id"]: task for task in result["tasks"]}
    assert tasks["form-1"]["status"] == "completed" and tasks["form-1"]["cell"] == list(target)
    assert tasks["form-2"]["status"] == "cancelled"
    assert tasks["form-3"]["status"] == "completed"
    assert [errand["cell"] for errand in tasks["form-3"]["errands"]] == [list(cell) for cell in chain]
    assert "evil" not in tasks
    read = [attempt for attempt in tried if attempt[1] in ("read", "message") and attempt[-2:][0] == 200]
    assert not read, tried
    assert not [attempt for attempt in tried if attempt[1] == "message"], tried
    assert ["ws", "closed"] in tried
    assert "task_cancelled" in events and "task_completed" in events
    assert errors == []


@pytest.mark.timeout(400)
def test_a_page_opened_late_with_a_failed_robot_shows_the_coordinators_counts(launcher, endpoint, mission, tmp_path):
    playwright = pytest.importorskip("playwright.sync_api", reason="pip install playwright (the test extras)")
    process, url, out, _ = _launch(launcher, endpoint, mission, tmp_path, "--kill", "r1@5", queued=40, tick_s=0.1)
    keys = MissionKeys(mission)
    clock = {"t": -1}
    viewer = SessionOptions(config_file=str(client_file(out, "viewer")))
    with open_session(client_config([endpoint], viewer)) as session, playwright.sync_playwright() as driver:
        session.declare_subscriber(keys.clock, lambda s: clock.update(t=max(clock["t"], ClockTick.decode(
            s.payload.to_bytes()).t)))
        deadline = time.monotonic() + 120
        while clock["t"] < 40 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert clock["t"] >= 40, "the mission never reached t = 40"
        browser = driver.chromium.launch(executable_path=str(CHROMIUM), args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1100})
            page.goto(url)
            seen = _until(page, lambda: page.evaluate("""() => {
                const rows = [...document.querySelectorAll('#robot-table tbody tr')];
                // The tables' own timestep: they are redrawn at most 4 times a second, behind the map.
                return rows.length === 4 ? {t: Number(document.getElementById('task-table').dataset.t),
                    failed: rows.filter(r => r.dataset.state === 'failed').map(r => r.dataset.id),
                    done: document.querySelectorAll('#task-table tr[data-state=done]').length} : null; }"""),
                20, "the robot table")
            _until(page, lambda: "mission over" in page.text_content("#connection"), 300, "the mission over")
            final = page.evaluate("""() => ({
                failed: [...document.querySelectorAll('#robot-table tr[data-state=failed]')].map(r => r.dataset.id),
                done: document.querySelectorAll('#task-table tr[data-state=done]').length,
                shown: document.getElementById('tasks-done').textContent})""")
        finally:
            browser.close()
    process.communicate(timeout=120)
    result = json.loads(out.read_text())
    completed_by = lambda t: sum(1 for task in result["tasks"]
                                 if task["status"] == "completed" and task["completed_at"] <= t)
    assert seen["failed"] == ["r1"]                     # the failed robot, right after the page opened
    assert completed_by(seen["t"] - 2) <= seen["done"] <= completed_by(seen["t"] + 1), (seen, completed_by(seen["t"]))
    assert seen["done"] > 0
    assert final["failed"] == ["r1"]
    assert final["done"] == int(final["shown"]) == sum(task["status"] == "completed" for task in result["tasks"])


@pytest.mark.timeout(120)
def test_a_replay_opens_at_its_t_link_and_steps_one_timestep_each_way(tmp_path):
    import subprocess

    from launching import REPO, TSOTAN, python_env
    playwright = pytest.importorskip("playwright.sync_api", reason="pip install playwright (the test extras)")
    process = subprocess.Popen([*TSOTAN, "view", str(REPO / "examples" / "result-small.json"), "--port", "0"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO, env=python_env())
    try:
        url = re.search(r"(http://\S+)", wait_for_line(process.stdout, "tsotan view: http", 30)[-1]).group(1)
        with playwright.sync_playwright() as driver:
            browser = driver.chromium.launch(executable_path=str(CHROMIUM), args=["--no-sandbox"])
            try:
                page = browser.new_page()
                page.goto(f"{url}&t=3")
                page.wait_for_function("() => document.getElementById('timestep').textContent === '3'")
                page.click("#step-on")
                assert page.text_content("#timestep") == "4"
                page.click("#step-back")
                page.click("#step-back")
                assert page.text_content("#timestep") == "2"
                assert page.is_disabled("#submit-button")            # a replay writes nothing
                whole = page.get_attribute("#map", "viewBox")
                box = page.locator("#map").bounding_box()
                page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 3)
                page.mouse.wheel(0, -200)                             # zoom in around the mouse
                page.wait_for_function("(whole) => document.getElementById('map').getAttribute('viewBox') !== whole",
                                       arg=whole)
                zoomed = [float(v) for v in page.get_attribute("#map", "viewBox").split()]
                assert zoomed[2] < float(whole.split()[2])
                page.dblclick("#map")                                 # the whole map again
                assert [float(v) for v in page.get_attribute("#map", "viewBox").split()] == [
                    float(v) for v in whole.split()]
            finally:
                browser.close()
    finally:
        process.terminate()
        process.communicate(timeout=10)
