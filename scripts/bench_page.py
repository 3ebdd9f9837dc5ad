"""The page's cost per update at fleet scale, measured in the browser (Debian's chromium via Playwright).

A view (no Zenoh: its model is fed in-process) holds N robots and M tasks; every tick (``--tick-s``) every
robot moves and a few tasks change state, as a busy mission's bus would say. The page follows it over its
WebSocket; the script records in the browser how long each frame took to draw (map, chart, counts) and
each rebuild of the task and robot tables took, and how many ticks the page's timestep lagged the view's.
Frames are read off the page's own performance measures (``show``, tsotan_view/static/view.js); the
console's CPU is this process's (the view's model, its frames and its server: what ``tsotan view`` does
beside decoding the bus), as a share of one core over the measured seconds.

    flock /tmp/tsotan-heavy.lock python3 scripts/bench_page.py --robots 200 --tasks 1000 --tick-s 0.1
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import statistics
import threading
import time
from pathlib import Path

from tsotan_dist.protocol import ClockTick, MissionInfo, MissionStatus, Plan, RobotHello, RobotState, TaskEvent
from tsotan_view.doors import Doors
from tsotan_view.model import MissionView
from tsotan_view.server import LiveSource, bound_port, serve

CHROMIUM = Path("/usr/bin/chromium")
TIMING = "() => { performance.clearMeasures('show'); window.tsotanConsole.state.renderMs.length = 0; }"
FRAMES = "() => performance.getEntriesByName('show').map((entry) => entry.duration)"


def _feed(view: MissionView, source: LiveSource, side: int, robots: int, tasks: int, tick_s: float,
          stop: threading.Event, loop: asyncio.AbstractEventLoop) -> None:
    rng = random.Random(1)
    cells = {f"r{k}": (rng.randrange(side), rng.randrange(side)) for k in range(robots)}
    t = 0
    while not stop.is_set():
        t += 1

        def step(t=t):
            view.apply(ClockTick(t))
            for robot_id, (x, y) in list(cells.items()):
                cells[robot_id] = ((x + rng.choice((-1, 0, 1))) % side, (y + rng.choice((-1, 0, 1))) % side)
                view.apply(RobotState(robot_id, t, cells[robot_id]))
                if t % 5 == 1:   # a new plan each window (T_e = 5), as the coordinator sends them
                    view.apply(Plan(robot_id, t, t, [((x + k) % side, y) for k in range(10)]))
            for _ in range(5):
                k = rng.randrange(tasks)
                view.apply(TaskEvent("assigned", f"t{k}", (k % side, (k // side) % side), t, robot=f"r{k % robots}"))
            view.apply(MissionStatus(t, t, tasks - t, 0, 100.0 - t / 10, 80.0 - t / 10, robots))
            source.changed()
        loop.call_soon_threadsafe(step)
        time.sleep(tick_s)


async def main(args) -> None:
    from playwright.async_api import async_playwright

    side = args.side
    view = MissionView("bench")
    view.apply(MissionInfo("bench", tuple("." * side for _ in range(side)), 1.5, "tsotan", 10, 5, args.tick_s))
    for k in range(args.robots):
        view.apply(RobotHello(f"r{k}", (k % side, k // side % side), (k % side, k // side % side), 0.3))
        view.set_alive(f"r{k}", True)
    for k in range(args.tasks):
        view.apply(TaskEvent("accepted", f"t{k}", (k % side, (k // side) % side), 0))
    source = LiveSource(view)
    if args.full_frames:   # the baseline: every frame carries every task, as before partial frames
        source.update = lambda since: source.frame()
    runner = await serve(source, "127.0.0.1", 0, Doors("bench-token"))
    url = f"http://127.0.0.1:{bound_port(runner)}/?token=bench-token"
    stop = threading.Event()
    feeder = threading.Thread(target=_feed, args=(view, source, side, args.robots, args.tasks, args.tick_s, stop,
                                                  asyncio.get_running_loop()), daemon=True)
    try:
        async with async_playwright() as driver:
            browser = await driver.chromium.launch(executable_path=str(CHROMIUM), args=["--no-sandbox"])
            page = await browser.new_page(viewport={"width": 1400, "height": 1100})
            await page.goto(url)
            await page.wait_for_function("() => document.querySelectorAll('#robots g.robot').length > 0")
            await page.evaluate(TIMING)
            feeder.start()
            lags = []
            began, cpu = time.monotonic(), time.process_time()
            while time.monotonic() - began < args.seconds:
                await asyncio.sleep(0.25)
                shown = await page.evaluate("() => Number(document.getElementById('timestep').textContent)")
                lags.append(view.t - shown)
            cpu_share = (time.process_time() - cpu) / (time.monotonic() - began)
            frames = await page.evaluate(FRAMES)
            tables = await page.evaluate("() => window.tsotanConsole.state.renderMs")
            await browser.close()
    finally:
        stop.set()
        await runner.cleanup()
    draw = sorted(frames)
    table = sorted(tables) if tables else [0.0]
    print(json.dumps({"frames": "full" if args.full_frames else "partial", "robots": args.robots,
                      "tasks": args.tasks, "tick_s": args.tick_s, "seconds": args.seconds,
                      "frames_drawn": len(frames), "draw_ms": {"median": round(statistics.median(draw), 2),
                                                               "p90": round(draw[int(0.9 * len(draw))], 2),
                                                               "max": round(draw[-1], 2)},
                      "table_rebuilds": len(tables),
                      "table_ms": {"median": round(statistics.median(table), 2),
                                   "p90": round(table[int(0.9 * len(table))], 2), "max": round(table[-1], 2)},
                      "lag_ticks": {"median": statistics.median(lags), "max": max(lags)},
                      "console_cpu_percent_of_one_core": round(100 * cpu_share, 1),
                      "load": [round(v, 2) for v in os.getloadavg()]}))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=200)
    parser.add_argument("--tasks", type=int, default=1000)
    parser.add_argument("--side", type=int, default=64)
    parser.add_argument("--tick-s", type=float, default=0.1)
    parser.add_argument("--seconds", type=float, default=15.0)
    parser.add_argument("--full-frames", action="store_true",
                        help="the baseline: send every task in every frame (the page then redraws them all)")
    asyncio.run(main(parser.parse_args()))
