"""The live view in a real browser (Debian's chromium, driven by Playwright) during a launched mission.

What a person would see is asserted: every robot on the map, robots moving
between two screenshots, a task turning done, the J/Ω chart growing. How far
the page's timestep lags the mission's (read from the mission's own clock by
a Zenoh client of the test) and the viewer process's CPU are measured and
written to ``results/view/<name>.json`` beside the screenshots: measured,
never asserted (the machine is shared and noisy).

The 50-robot run starts 50 agent processes: it runs only with
``TSOTAN_VIEW_50=1``, under ``flock /tmp/tsotan-heavy.lock``.
"""

from __future__ import annotations

import json
import os
import re
import time
from pathlib import Path

import pytest

from tsotan_dist.keys import MissionKeys
from tsotan_dist.protocol import ClockTick
from tsotan_dist.transport.sessions import SessionOptions, client_config, open_session

from launching import REPO, wait_for_line

CHROMIUM = Path("/usr/bin/chromium")
ARTEFACTS = REPO / "results" / "view"

pytestmark = [pytest.mark.zenoh, pytest.mark.slow,
              pytest.mark.skipif(not CHROMIUM.exists(), reason="no browser: `apt-get install -y chromium` "
                                                                "(Debian's package; .ci/run installs it)")]

MISSION = """
seed = {seed}
[map]
generator = "random"
width = {side}
height = {side}
obstacle_density = 0.15
seed = 3
[robots]
count = {robots}
[tasks]
initial = {initial}
queued = {queued}
probability = {probability}
[mission]
name = "unused"
tick_s = {tick_s}
"""


class MissionClock:
    """The mission's timestep as the coordinator ticks it, heard by a client of the test's own."""

    def __init__(self, session, keys: MissionKeys) -> None:
        self.t = -1
        session.declare_subscriber(keys.clock, self._tick)

    def _tick(self, sample) -> None:
        self.t = max(self.t, ClockTick.decode(sample.payload.to_bytes()).t)


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _viewer_pid(launch_pid: int) -> int:
    for child in Path(f"/proc/{launch_pid}/task/{launch_pid}/children").read_text().split():
        if " view " in Path(f"/proc/{child}/cmdline").read_text().replace("\0", " "):
            return int(child)
    raise AssertionError("tsotan launch --view started no viewer process")


def _seen(page) -> dict:
    """What the page shows now, read from its DOM."""
    return page.evaluate("""() => ({
        t: Number(document.getElementById('timestep').textContent),
        robots: [...document.querySelectorAll('#robots g.robot')].filter(g => g.style.display !== 'none')
                  .map(g => [g.dataset.id, g.getAttribute('transform')]),
        done: document.querySelectorAll('#tasks .task[data-state=done]').length,
        tasks: document.querySelectorAll('#tasks .task').length,
        points: Number(document.getElementById('chart').dataset.points || 0),
        j: document.getElementById('chart-j').getAttribute('d') || '',
    })""")


def _wait(page, process, condition, timeout_s: float, what: str) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        seen = _seen(page)
        if condition(seen):
            return seen
        if process.poll() is not None and process.returncode != 0:
            stderr = process.stderr_path.read_text().strip().splitlines()
            raise AssertionError(f"the mission failed before the page showed {what}: {stderr[-1:]}")
        page.wait_for_timeout(100)
    raise AssertionError(f"the page never showed {what}; it shows {_seen(page)}")


def _watch(launcher, endpoint, mission, tmp_path, *, name: str, robots: int, side: int, initial: int, queued: int,
           tick_s: float, probability: float, midway_t: int, seed: int = 1) -> dict:
    playwright = pytest.importorskip("playwright.sync_api", reason="pip install playwright (the test extras)")
    config = tmp_path / "mission.toml"
    config.write_text(MISSION.format(seed=seed, side=side, robots=robots, initial=initial, queued=queued,
                                     tick_s=tick_s, probability=probability))
    ARTEFACTS.mkdir(parents=True, exist_ok=True)
    process = launcher("launch", str(config), "--listen", endpoint, "--mission", mission,
                       "--out", str(tmp_path / "result.json"), "--view", "0", "--agent-wait", "300",
                       stderr_to_file=True)
    url = re.search(r"live view at (\S+)", "".join(wait_for_line(process.stdout, "live view at", 120))).group(1)
    viewer = _viewer_pid(process.pid)
    # The test reads the mission clock as the page does: with the read-only viewer credential.
    viewer_login = SessionOptions(config_file=str(tmp_path / "result.viewer.json5"))
    with open_session(client_config([endpoint], viewer_login)) as session, \
            playwright.sync_playwright() as driver:
        clock = MissionClock(session, MissionKeys(mission))
        browser = driver.chromium.launch(executable_path=str(CHROMIUM), args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            errors = []
            page.on("pageerror", lambda error: errors.append(str(error)))
            page.goto(url)
            _wait(page, process, lambda s: len(s["robots"]) == robots, 300, f"{robots} robots")
            first = _wait(page, process, lambda s: s["t"] >= 1 and s["points"] >= 1, 300, "the mission under way")
            page.screenshot(path=str(ARTEFACTS / f"{name}-first.png"))
            cpu_start, wall_start = _cpu_seconds(viewer), time.monotonic()
            lags = []
            for _ in range(20):
                page_t = _seen(page)["t"]
                lags.append(clock.t - page_t)
                page.wait_for_timeout(150)
            cpu = (_cpu_seconds(viewer) - cpu_start) / (time.monotonic() - wall_start)
            second = _seen(page)
            page.screenshot(path=str(ARTEFACTS / f"{name}-second.png"))
            later = _wait(page, process, lambda s: s["done"] > first["done"] and s["points"] > first["points"]
                          and s["t"] >= midway_t, 300, f"a task turning done and the chart growing by t = {midway_t}")
            page.screenshot(path=str(ARTEFACTS / f"{name}-midway.png"))
        finally:
            browser.close()
    measured = {"robots": robots, "tick_s": tick_s, "lag_ticks": lags, "max_lag_ticks": max(lags),
                "viewer_cpu_share_of_one_core": round(cpu, 3), "first": {k: first[k] for k in ("t", "done", "points")},
                "later": {k: later[k] for k in ("t", "done", "points")}}
    (ARTEFACTS / f"{name}.json").write_text(json.dumps(measured, indent=1) + "\n")
    print(f"{name}: max lag {max(lags)} ticks, viewer CPU {100 * cpu:.1f} % of one core")
    assert errors == []
    moved = [robot for robot, place in dict(second["robots"]).items() if dict(first["robots"])[robot] != place]
    assert moved, "no robot moved between the two screenshots"
    assert (ARTEFACTS / f"{name}-first.png").read_bytes() != (ARTEFACTS / f"{name}-second.png").read_bytes()
    assert later["done"] > first["done"] and later["points"] > first["points"] and later["j"] != first["j"]
    assert second["t"] > first["t"]
    stdout, _ = process.communicate(timeout=600)
    assert process.returncode == 0 and "makespan" in stdout
    return measured


@pytest.mark.timeout(400)
def test_the_page_follows_a_launched_mission(launcher, endpoint, mission, tmp_path):
    _watch(launcher, endpoint, mission, tmp_path, name="small", robots=5, side=20, initial=6, queued=12, tick_s=0.2,
           probability=0.25, midway_t=15)


@pytest.mark.timeout(1200)
@pytest.mark.skipif(os.environ.get("TSOTAN_VIEW_50") != "1",
                    reason="starts 50 agent processes: run with TSOTAN_VIEW_50=1 under flock /tmp/tsotan-heavy.lock")
def test_the_page_keeps_up_with_50_robots_at_10_ticks_a_second(launcher, endpoint, mission, tmp_path):
    _watch(launcher, endpoint, mission, tmp_path, name="fifty", robots=50, side=50, initial=60, queued=120,
           tick_s=0.1, probability=0.5, midway_t=60)
