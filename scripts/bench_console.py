"""Every target of the operator's console in one run: its HTTP API under load, side by side with the bus
it stands on, and the page at fleet scale (docs/view.md).

Three launched missions, one after the other, same config (50 robots by default, tick_s 0.2):

* ``http``: 1,000 tasks submitted one by one over HTTP (``POST /api/tasks``, a bounded loop on
  one keep-alive connection); each round trip is timed;
* ``bus``: the same 1,000 submitted one by one as Zenoh queries on ``tasks/submit`` with the
  submitter's credential (what ``tsotan submit`` does, without its process start);
* ``idle``: the same mission with nothing submitted: the late ticks the machine's load alone makes;
* ``costs`` (in this process, no mission): what one submission costs, on the coordinator (its
  decision, `SubmissionService.handle` with `StaticReach`) and on each robot agent (the task's
  distance field, searched ahead by `FieldPrefetch` or in the next cost gather), times the fleet.

Printed: the round trip (median, p90, max), how many were accepted, how many of those the result
has completed (none lost means all), and the result's clock (late ticks, worst lateness), with the
load average.

Then ``page``: scripts/bench_page.py at 200 robots and 1,000 tasks, tick_s 0.1, in chromium: the
page's lag in ticks, its drawing and table times per update (performance measures in the browser)
and the console process's CPU, with frames that carry only the changed tasks (the page now) and,
as the baseline, frames that carry every task.

    flock /tmp/tsotan-heavy.lock python3 scripts/bench_console.py            # costs, http, bus, idle, page
    flock /tmp/tsotan-heavy.lock python3 scripts/bench_console.py --ways page

It starts 2 x 50 agent processes: run it under the lock, nothing else heavy beside it.
"""

from __future__ import annotations

import argparse
import http.client
import json
import math
import os
import re
import select
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path
from urllib.parse import urlsplit

REPO = Path(__file__).resolve().parents[1]
CONFIG = """
seed = 11
[map]
generator = "random"
width = {side}
height = {side}
obstacle_density = 0.1
seed = 4
[robots]
count = {robots}
[tasks]
initial = {robots}
queued = 300
probability = 0.5
[mission]
name = "unused"
tick_s = {tick_s}
max_timesteps = 5000
"""


def _launch(config: Path, out: Path, mission: str, port: int) -> tuple[subprocess.Popen, str | None]:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    process = subprocess.Popen([sys.executable, "-m", "tsotan_dist", "launch", str(config), "--listen",
                                f"tcp/127.0.0.1:{port}", "--mission", mission, "--out", str(out), "--view", "0",
                                "--agent-wait", "300"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                               text=True, cwd=REPO, env=env)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        ready, _, _ = select.select([process.stdout], [], [], 1.0)
        if ready:
            line = process.stdout.readline()
            match = re.search(r"live view at (\S+)", line)
            if match:
                return process, match.group(1)
            if not line:
                break
    process.kill()
    raise SystemExit("the mission did not start")


def _wait_running(url: str, token: str) -> None:
    parts = urlsplit(url)
    connection = http.client.HTTPConnection(parts.hostname, parts.port, timeout=30)
    while True:
        connection.request("GET", "/api/mission", headers={"Authorization": f"Bearer {token}"})
        mission = json.loads(connection.getresponse().read())
        if mission["t"] >= 5:
            return
        time.sleep(0.2)


def _cells(count: int, side: int, seed: int = 3) -> list[tuple[int, int]]:
    import random
    rng = random.Random(seed)
    return [(rng.randrange(side), rng.randrange(side)) for _ in range(count)]


def _late_ticks_seen(url: str, token: str, seen: list) -> None:
    """The mission's ``late_tick`` events (at most one a second, each a tick sent more than half a tick
    late), as the console's event stream gives them: [t, text]."""
    parts = urlsplit(url)
    connection = http.client.HTTPConnection(parts.hostname, parts.port, timeout=3600)
    try:
        connection.request("GET", "/api/events", headers={"Authorization": f"Bearer {token}"})
        stream = connection.getresponse()
        for line in stream:
            if line.startswith(b"data: "):
                event = json.loads(line[6:])
                if event["type"] == "late_tick":
                    seen.append([event["t"], event.get("text")])
    except (OSError, http.client.HTTPException):
        pass   # the mission (and its view) ended


def _mission_t(url: str, token: str) -> int:
    parts = urlsplit(url)
    connection = http.client.HTTPConnection(parts.hostname, parts.port, timeout=30)
    connection.request("GET", "/api/mission", headers={"Authorization": f"Bearer {token}"})
    return json.loads(connection.getresponse().read())["t"]


def over_http(url: str, cells, late: list) -> tuple[list[float], list[str]]:
    parts = urlsplit(url)
    token = parts.query.split("token=")[1]
    _wait_running(url, token)
    threading.Thread(target=_late_ticks_seen, args=(url, token, late), daemon=True).start()
    connection = http.client.HTTPConnection(parts.hostname, parts.port, timeout=30)
    headers = {"Authorization": f"Bearer {token}", "Content-Type": "application/json"}
    times, accepted = [], []
    for k, (x, y) in enumerate(cells):
        body = json.dumps({"x": x, "y": y, "id": f"h{k}"})
        began = time.perf_counter()
        connection.request("POST", "/api/tasks", body=body, headers=headers)
        response = connection.getresponse()
        reply = json.loads(response.read())
        times.append(time.perf_counter() - began)
        if reply["status"] == "accepted":
            accepted.append(reply["id"])
    return times, accepted


def over_bus(url: str, submitter: Path, port: int, mission: str, cells) -> tuple[list[float], list[str]]:
    import zenoh

    from tsotan_dist.keys import MissionKeys
    from tsotan_dist.protocol import MSGPACK, TaskReply, TaskSubmit
    from tsotan_dist.transport.sessions import SessionOptions, client_config, open_session

    parts = urlsplit(url)
    _wait_running(url, parts.query.split("token=")[1])
    keys = MissionKeys(mission)
    times, accepted = [], []
    config = client_config([f"tcp/127.0.0.1:{port}"], SessionOptions(config_file=str(submitter)))
    with open_session(config) as session:
        for k, (x, y) in enumerate(cells):
            began = time.perf_counter()
            replies = [r.ok for r in session.get(keys.tasks_submit, payload=TaskSubmit(x, y, f"b{k}").encode(),
                                                 encoding=zenoh.Encoding(MSGPACK), timeout=10) if r.ok is not None]
            times.append(time.perf_counter() - began)
            reply = TaskReply.decode(replies[0].payload.to_bytes(), replies[0].encoding)
            if reply.accepted:
                accepted.append(reply.task_id)
    return times, accepted


def run(way: str, args, directory: Path) -> dict:
    config = directory / "mission.toml"
    config.write_text(CONFIG.format(side=args.side, robots=args.robots, tick_s=args.tick_s))
    mission = f"bench-console-{uuid.uuid4().hex[:8]}"
    out = directory / f"{way}.json"
    port = 17000 + os.getpid() % 1000 + 3 * ("http", "bus", "idle").index(way)
    process, url = _launch(config, out, mission, port)
    cells = _cells(args.tasks, args.side)
    load = os.getloadavg()
    late: list = []
    began_t = _mission_t(url, url.split("token=")[1])
    if way == "http":
        times, accepted = over_http(url, cells, late)
    elif way == "idle":
        times, accepted = [], []
        threading.Thread(target=_late_ticks_seen, args=(url, url.split("token=")[1], late), daemon=True).start()
    else:
        times, accepted = over_bus(url, out.with_name(f"{out.stem}.submitter.json5"), port, mission, cells)
    submitted_t = (began_t, _mission_t(url, url.split("token=")[1]))   # the timesteps the submissions spanned
    process.communicate(timeout=1800)
    result = json.loads(out.read_text())
    done = {task["id"] for task in result["tasks"] if task["status"] == "completed"}
    ms = sorted(1000 * t for t in times) or [math.nan]
    return {"way": way, "submitted": len(times), "accepted": len(accepted),
            "accepted_done": sum(task_id in done for task_id in accepted),
            "rtt_ms": {"median": round(statistics.median(ms), 2), "p90": round(ms[int(0.9 * len(ms))], 2),
                       "max": round(ms[-1], 2)},
            "clock": result["clock"], "completed": result["completed"], "submitted_over_t": list(submitted_t),
            "late_tick_events": late if way != "bus" else "not followed",
            "load_before": [round(v, 2) for v in load],
            "load_after": [round(v, 2) for v in os.getloadavg()]}


def page(args) -> None:
    """scripts/bench_page.py, the page now and the full-frame baseline, each printing its JSON line."""
    script = REPO / "scripts" / "bench_page.py"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    for extra in ([], ["--full-frames"]):
        command = [sys.executable, str(script), "--robots", str(args.page_robots), "--tasks", str(args.page_tasks),
                   "--tick-s", str(args.page_tick_s), *extra]
        done = subprocess.run(command, cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
        if done.returncode != 0:
            tail = (done.stderr.strip().splitlines() or ["no error output"])[-1]
            raise SystemExit(f"bench_page.py failed: {tail}")
        print(done.stdout.strip(), flush=True)


def costs(args) -> dict:
    """Per submission: the coordinator's decision and one agent's field for the task, on the bench's map."""
    import random

    from coordinator.service import StaticReach
    from tsotan_dist.config import spec_from_dict
    from tsotan_dist.graphs import RobotGraph
    from tsotan_dist.mission import build_mission
    from tsotan_dist.prefetch import FieldPrefetch
    from tsotan_dist.protocol import MSGPACK, TaskSubmit
    from tsotan_dist.transport.submissions import SubmissionService

    import tomllib
    spec = spec_from_dict(tomllib.loads(CONFIG.format(side=args.side, robots=args.robots, tick_s=args.tick_s)))
    setup = build_mission(spec)
    service = SubmissionService(setup.grid, StaticReach(setup))
    decide = []
    for k, (x, y) in enumerate(_cells(args.tasks, args.side)):
        payload = TaskSubmit(x, y, f"c{k}").encode()
        began = time.perf_counter()
        service.handle(payload, MSGPACK)
        decide.append(1000 * (time.perf_counter() - began))
    graph = RobotGraph.for_robot(setup.grid, setup.robots[0])
    fields = FieldPrefetch(lambda: graph, max_pending=args.tasks)
    rng = random.Random(5)
    free = setup.grid.free_cells()
    for _ in range(args.tasks):
        fields.heard(rng.choice(free))
    began = time.perf_counter()
    while fields.pending:
        fields.step()
    field_ms = 1000 * (time.perf_counter() - began) / max(1, fields.searched)
    decide.sort()
    return {"way": "costs", "decide_ms": {"median": round(decide[len(decide) // 2], 3),
                                          "p90": round(decide[int(0.9 * len(decide))], 3)},
            "agent_field_ms": round(field_ms, 3), "fields": fields.searched,
            "fleet_field_ms_per_submission": round(field_ms * args.robots, 1),
            "load": [round(v, 2) for v in os.getloadavg()]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=50)
    parser.add_argument("--side", type=int, default=48)
    parser.add_argument("--tasks", type=int, default=1000)
    parser.add_argument("--tick-s", type=float, default=0.2)
    parser.add_argument("--ways", default="costs,http,bus,idle,page",
                        help="any of costs, http, bus, idle (the same mission, nothing submitted), page "
                             "(comma-separated)")
    parser.add_argument("--page-robots", type=int, default=200)
    parser.add_argument("--page-tasks", type=int, default=1000)
    parser.add_argument("--page-tick-s", type=float, default=0.1)
    args = parser.parse_args()
    ways = args.ways.split(",")
    unknown = sorted(set(ways) - {"http", "bus", "idle", "page", "costs"})
    if unknown:
        parser.error(f"unknown way {unknown[0]!r}: any of http, bus, idle, page, costs")
    with tempfile.TemporaryDirectory(prefix="bench-console-") as directory:
        for way in ways:
            if way == "page":
                page(args)
            elif way == "costs":
                print(json.dumps(costs(args)), flush=True)
            else:
                print(json.dumps(run(way, args, Path(directory))), flush=True)


if __name__ == "__main__":
    main()
