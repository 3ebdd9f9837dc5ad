"""A replayed mission with tasks of two errands in a real browser: each open task's remaining chain is drawn
and its square sits on the next errand to reach."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import pytest

from tsotan_dist.config import spec_from_dict
from tsotan_dist.runner import mission_result
from tsotan_dist.simulator import simulate

from launching import REPO, TSOTAN, python_env, wait_for_line

CHROMIUM = Path("/usr/bin/chromium")
pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not CHROMIUM.exists(), reason="no browser: `apt-get install -y chromium` "
                                                                "(Debian's package; .ci/run installs it)")]


def test_the_replay_page_draws_each_task_as_its_chain(tmp_path):
    playwright = pytest.importorskip("playwright.sync_api", reason="pip install playwright (the test extras)")
    spec = spec_from_dict({"map": {"generator": "random", "width": 12, "height": 12, "seed": 1},
                           "robots": {"count": 2}, "tasks": {"initial": 3, "queued": 0, "errands": 2}})
    result = mission_result(simulate(spec, 0))
    path = tmp_path / "errands.json"
    path.write_text(json.dumps(result))
    # The frame at which every task is out and none has reached its first errand, and one halfway.
    start = 0
    halfway = min(errand["reached_at"] for task in result["tasks"] for errand in task["errands"][:1])
    process = subprocess.Popen([*TSOTAN, "view", str(path), "--port", "0"], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, cwd=REPO, env=python_env())
    try:
        url = re.search(r"(http://\S+)", wait_for_line(process.stdout, "tsotan view: http", 30)[-1]).group(1)
        with playwright.sync_playwright() as driver:
            browser = driver.chromium.launch(executable_path=str(CHROMIUM), args=["--no-sandbox"])
            try:
                page = browser.new_page()
                errors = []
                page.on("pageerror", lambda error: errors.append(str(error)))
                page.goto(url)
                page.wait_for_selector("#replay:not([hidden])")

                def at(t):
                    page.evaluate(f"() => {{ const s = document.getElementById('slider'); s.value = {t}; "
                                  "s.dispatchEvent(new Event('input')); }")
                    return page.evaluate("""() => ({
                        chains: [...document.querySelectorAll('#chains polyline')].map(p => [p.dataset.id,
                                 p.getAttribute('points')]),
                        squares: Object.fromEntries([...document.querySelectorAll('#tasks .task')].map(
                                 r => [r.dataset.id, [Number(r.getAttribute('x')) - 0.25,
                                                      Number(r.getAttribute('y')) - 0.25]]))})""")

                seen = at(start)
                assert len(seen["chains"]) == 3
                for task in result["tasks"]:
                    assert seen["squares"][task["id"]] == task["errands"][0]["cell"]
                later = at(halfway)
                moved = [t for t in result["tasks"] if t["errands"][0]["reached_at"] == halfway]
                for task in moved:
                    assert later["squares"][task["id"]] == task["errands"][1]["cell"]
                at(result["makespan"])
                assert at(result["makespan"])["chains"] == []   # all done: no chain left
                assert errors == []
            finally:
                browser.close()
    finally:
        process.terminate()
        process.communicate(timeout=10)
