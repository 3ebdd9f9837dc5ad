"""The live page with frames that carry only the changed tasks, in a real browser (no Zenoh: the view's
model is fed in-process): after many partial frames the page shows each task in the view's state, on
the map and in its table, and a long table is virtualised (only the rows in sight exist) yet scrolls
to every task."""

from __future__ import annotations

import asyncio

import pytest

from tsotan_dist.protocol import ClockTick, MissionInfo, RobotHello, TaskEvent
from tsotan_view.doors import Doors
from tsotan_view.model import MissionView
from tsotan_view.server import LiveSource, bound_port, serve

from test_browser import CHROMIUM

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not CHROMIUM.exists(), reason="no browser: `apt-get install -y chromium` "
                                                                "(Debian's package; .ci/run installs it)")]
TASKS = 150   # more than console.js draws in full (ALL_ROWS_UP_TO)
SIDE = 16
PAGE_STATE = """() => ({
    t: Number(document.getElementById('timestep').textContent),
    map: Object.fromEntries([...document.querySelectorAll('#tasks rect')].map(n => [n.dataset.id, n.dataset.state])),
    rows: [...document.querySelectorAll('#task-table tbody tr:not(.spacer)')].map(r => [r.dataset.id, r.dataset.state]),
    done: document.getElementById('tasks-done').textContent})"""


async def _run() -> tuple[dict, dict, dict]:
    from playwright.async_api import async_playwright

    view = MissionView("frames")
    view.apply(MissionInfo("frames", tuple("." * SIDE for _ in range(SIDE)), 1.5, "tsotan", 10, 5, 0.1))
    for k in range(3):
        view.apply(RobotHello(f"r{k}", (k, 0), (k, 0), 0.3))
        view.set_alive(f"r{k}", True)
    cell = lambda k: (k % SIDE, k // SIDE % SIDE)
    for k in range(TASKS):
        view.apply(TaskEvent("accepted", f"t{k}", cell(k), 0))
    source = LiveSource(view)
    runner = await serve(source, "127.0.0.1", 0, Doors("frames-token"))
    try:
        async with async_playwright() as driver:
            browser = await driver.chromium.launch(executable_path=str(CHROMIUM), args=["--no-sandbox"])
            page = await browser.new_page(viewport={"width": 1400, "height": 1100})
            errors = []
            page.on("pageerror", lambda error: errors.append(str(error)))
            await page.goto(f"http://127.0.0.1:{bound_port(runner)}/?token=frames-token")
            await page.wait_for_function(f"() => document.querySelectorAll('#tasks rect').length === {TASKS}")
            # Every tick some tasks change; the page gets frames with only those (some frames it skips).
            for t in range(1, 21):
                view.apply(ClockTick(t))
                for k in range(t % 7, TASKS, 9):
                    event = "completed" if k % 3 == 0 else "assigned"
                    view.apply(TaskEvent(event, f"t{k}", cell(k), t, robot=f"r{k % 3}"))
                source.changed()
                await asyncio.sleep(0.02)
            await page.wait_for_function("() => document.getElementById('timestep').textContent === '20'")
            await page.wait_for_timeout(600)   # the tables' next redraw (at most 4 a second)
            shown = await page.evaluate(PAGE_STATE)
            await page.evaluate("() => { const box = document.getElementById('task-table').parentElement; "
                                "box.scrollTop = box.scrollHeight; }")
            await page.wait_for_timeout(300)
            bottom = await page.evaluate(PAGE_STATE)
            await browser.close()
    finally:
        await runner.cleanup()
    assert errors == []
    return shown, bottom, {task_id: task.state for task_id, task in view.tasks.items()}


def test_partial_frames_keep_the_page_equal_to_the_view_and_a_long_table_scrolls_to_every_task():
    pytest.importorskip("playwright.async_api", reason="pip install playwright (the test extras)")
    shown, bottom, expected = asyncio.run(_run())
    assert shown["t"] == 20 and shown["map"] == expected
    assert int(shown["done"]) == sum(state == "done" for state in expected.values())
    # Virtualised: only the rows in sight exist, each in the view's state; scrolled down, the last ones.
    assert 0 < len(shown["rows"]) < TASKS and all(expected[i] == state for i, state in shown["rows"])
    assert shown["rows"][0][0] == "t0" and bottom["rows"][-1][0] == f"t{TASKS - 1}"
    assert all(expected[i] == state for i, state in bottom["rows"])
