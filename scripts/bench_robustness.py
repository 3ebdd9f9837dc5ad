"""Robustness benchmarks of a launched mission (real coordinator and agent processes over a unix socket).

``--part detect``: failure detection latency. Each trial launches a mission
with ``--kill`` of one robot and ``--hang`` (SIGSTOP) of another at fixed
timesteps; an observer client on the same hub records, on the same wall clock
as the launcher's injection time:

* *token gone*: the robot's liveliness token DELETE (what the coordinator
  reacts to), after the signal was sent;
* *occupied*: the coordinator's ``occupied`` broadcast that first holds the
  robot's cell (the failure decided, tasks back in the pool, replanned,
  published at the next step).

    python scripts/bench_robustness.py --part detect [--trials 5] [--lease-ms 1000] [--tick-s 0.05]

``--part load``: N task submissions within S seconds from K concurrent
submitters, each with its own client session, into a running mission. It
prints the acknowledgement latencies, how many were accepted / rejected /
unanswered, how many ended completed / rejected in the result, how many were
lost (accepted but missing from the result: must be 0), the mission's wall
time, and the coordinator's resident memory (VmRSS) before the load, right
after it and at the end, with its peak (VmHWM).

    python scripts/bench_robustness.py --part load [--submissions 1000] [--within 10] [--submitters 4]

``--part flood``: one submitter sends N submissions the mission refuses (a cell
outside the map), as fast as a window of queries in flight allows, into a
running mission; then one valid task. It prints how the N were answered (the
reasons seen), the coordinator's VmRSS before and after the flood and its peak
(VmHWM), the result file's size, ``rejected_submissions``, ``late_ticks``, and
whether every accepted task was done.

    python scripts/bench_robustness.py --part flood [--submissions 1000000] [--window 256]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import zenoh  # noqa: E402

from tsotan_dist.config import load_config  # noqa: E402
from tsotan_dist.keys import MissionKeys  # noqa: E402
from tsotan_dist.mission import build_mission  # noqa: E402
from tsotan_dist.protocol import OccupiedCells, ProtocolError  # noqa: E402
from tsotan_dist.transport.load import submit_concurrently  # noqa: E402
from tsotan_dist.transport.sessions import SessionOptions, client_config, open_guarded, close_session  # noqa: E402

TSOTAN = [sys.executable, "-m", "tsotan_dist"]

DETECT_MISSION = """
seed = {seed}
[map]
generator = "random"
width = 16
height = 16
obstacle_density = 0.15
seed = 2
[robots]
count = 4
[tasks]
initial = 8
queued = 4
probability = 0.05
[mission]
name = "unused"
tick_s = {tick_s}
"""

LOAD_MISSION = """
seed = 1
[map]
generator = "random"
width = {size}
height = {size}
obstacle_density = 0.1
seed = 3
[robots]
count = {robots}
[tasks]
initial = 4
queued = 1
probability = {probability}
[mission]
name = "unused"
tick_s = {tick_s}
max_timesteps = 20000
[tsotan]
method = "{method}"
"""


def env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])))


def wait_for(stream, words: str, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = stream.readline()
        if not line:
            raise RuntimeError(f"the launcher ended before printing {words!r}")
        if words in line:
            return
    raise RuntimeError(f"never saw {words!r}")


def client_options(out: Path, role: str, insecure: bool, **options) -> SessionOptions:
    """An open hub's client, or a secured mission's `role` (the config `tsotan launch` wrote beside `out`)."""
    if insecure:
        return SessionOptions(**options)
    return SessionOptions(config_file=str(out.with_name(f"{out.stem}.{role}.json5")), **options)


def open_observer(endpoint: str, options: SessionOptions, deadline_s: float = 20.0) -> zenoh.Session:
    deadline = time.monotonic() + deadline_s
    while True:
        try:
            return open_guarded(client_config([endpoint], options))
        except zenoh.ZError:
            if time.monotonic() > deadline:
                raise


def rss_kb(pid: int) -> dict[str, int]:
    fields = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        name, _, value = line.partition(":")
        if name in ("VmRSS", "VmHWM"):
            fields[name] = int(value.split()[0])
    return fields


def coordinator_pid(mission: str) -> int:
    found = subprocess.run(["pgrep", "-f", f"tsotan_dist coordinator .*--mission {mission}"], capture_output=True,
                           text=True).stdout.split()
    if len(found) != 1:
        raise RuntimeError(f"expected one coordinator process, found {found}")
    return int(found[0])


def percentiles(values: list[float]) -> str:
    if not values:
        return "n/a"
    a = np.asarray(values) * 1000
    return f"median {np.median(a):.1f} ms, p95 {np.percentile(a, 95):.1f} ms, max {a.max():.1f} ms (n={len(a)})"


# -- detection -------------------------------------------------------------------------------------
def detect_trial(workdir: Path, trial: int, lease_ms: int, tick_s: float) -> dict[str, dict[str, float]]:
    config = workdir / f"detect-{trial}.toml"
    config.write_text(DETECT_MISSION.format(seed=trial, tick_s=tick_s))
    mission = f"bench-detect-{os.getpid()}-{trial}"
    endpoint = f"unixsock-stream/{workdir}/d{trial}.sock"
    out = workdir / f"detect-{trial}.json"
    keys = MissionKeys(mission)
    gone: dict[str, float] = {}
    occupied_seen: list[tuple[float, tuple]] = []
    process = subprocess.Popen([*TSOTAN, "launch", str(config), "--listen", endpoint, "--mission", mission,
                                "--out", str(out), "--lease-ms", str(lease_ms), "--kill", "r1@12", "--hang", "r2@24"],
                               cwd=REPO, env=env(), stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    session = None
    try:
        wait_for(process.stdout, "waiting for")
        session = open_observer(endpoint, client_options(out, "viewer", False, connect_timeout_ms=500))

        def on_alive(sample: zenoh.Sample) -> None:
            if sample.kind == zenoh.SampleKind.DELETE:
                gone.setdefault(keys.robot_of(sample.key_expr), time.time())

        def on_occupied(sample: zenoh.Sample) -> None:
            try:
                message = OccupiedCells.decode(sample.payload.to_bytes())
            except ProtocolError:
                return
            occupied_seen.append((time.time(), message.cells))

        session.liveliness().declare_subscriber(keys.all_alive, zenoh.handlers.Callback(on_alive, indirect=False))
        session.declare_subscriber(keys.occupied, zenoh.handlers.Callback(on_occupied, indirect=False))
        process.communicate(timeout=300)
    finally:
        if session is not None:
            close_session(session)
        if process.poll() is None:
            process.kill()
            process.communicate()
    result = json.loads(out.read_text())
    paths = {robot["id"]: robot for robot in result["robots"]}
    figures = {}
    for fault in result["faults"]:
        robot = fault["robot"]
        cell = tuple(paths[robot]["path"][-1])
        seen = next((at for at, cells in occupied_seen if cell in cells and at >= fault["wall_time"]), None)
        figures[fault["kind"]] = {
            "token_gone_s": gone[robot] - fault["wall_time"] if robot in gone else float("nan"),
            "occupied_s": seen - fault["wall_time"] if seen is not None else float("nan"),
            "steps_late": paths[robot]["failed_at"] - fault["t"],
            "heard_late": fault["injected_at"] - fault["t"],
        }
    lost = [t for t in result["tasks"] if t["status"] != "completed" and "unreachable" not in (t.get("reason") or "")]
    figures["mission"] = {"completed": result["completed"], "tasks_not_done": len(lost)}
    return figures


def run_detect(args: argparse.Namespace, workdir: Path) -> None:
    tick_s = 0.05 if args.tick_s is None else args.tick_s
    rows = [detect_trial(workdir, trial, args.lease_ms, tick_s) for trial in range(args.trials)]
    print(f"failure detection, lease {args.lease_ms} ms, {args.trials} trials (kill r1 at t=12, hang r2 at t=24, "
          f"tick_s {tick_s:g}):")
    for kind in ("kill", "hang"):
        for measure in ("token_gone_s", "occupied_s"):
            values = [row[kind][measure] for row in rows if kind in row]
            print(f"  {kind:4} {measure:13}: {percentiles(values)}")
        print(f"  {kind:4} failed_at - t  : {[row[kind]['steps_late'] for row in rows if kind in row]} "
              f"(injected_at - t: {[row[kind]['heard_late'] for row in rows if kind in row]})")
    print(f"  missions completed: {sum(row['mission']['completed'] for row in rows)}/{len(rows)}, "
          f"tasks not done (other than unreachable): {sum(row['mission']['tasks_not_done'] for row in rows)}")


# -- load --------------------------------------------------------------------------------------------
def run_load(args: argparse.Namespace, workdir: Path) -> None:
    # The one queued task keeps the mission open while the load arrives.
    args.tick_s = 0.02 if args.tick_s is None else args.tick_s
    steps_for_load = int(args.within / max(args.tick_s, 1e-3)) + 200
    config = workdir / "load.toml"
    config.write_text(LOAD_MISSION.format(size=args.size, robots=args.robots, tick_s=args.tick_s,
                                          probability=min(1.0, 1.0 / steps_for_load), method=args.method))
    setup = build_mission(load_config(config))
    rng = np.random.default_rng(args.seed)
    free = setup.grid.free_cells()
    cells = [tuple(map(int, free[i])) for i in rng.integers(len(free), size=args.submissions)]
    mission = f"bench-load-{os.getpid()}"
    endpoint = f"unixsock-stream/{workdir}/l.sock"
    out = workdir / "load.json"
    # A baseline checkout (--code) is launched as it is: an open hub, as before authentication.
    code = Path(args.code).resolve() if args.code else REPO
    open_hub = args.insecure or args.code is not None
    flags = ["--insecure"] if args.insecure and args.code is None else []
    process = subprocess.Popen([*TSOTAN, "launch", str(config), "--listen", endpoint, "--mission", mission,
                                "--out", str(out), *flags], cwd=workdir, env=dict(os.environ, PYTHONPATH=str(code)),
                               stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        wait_for(process.stdout, "robots are up")
        pid = coordinator_pid(mission)
        submitter = client_options(out, "submitter", open_hub)
        before = rss_kb(pid)
        began = time.monotonic()
        submissions = submit_concurrently(endpoint, mission, cells, submitters=args.submitters,
                                          within_s=args.within, config_file=submitter.config_file)
        load_s = time.monotonic() - began
        after = rss_kb(pid)
        peak = {"VmHWM": 0}

        def watch() -> None:
            while process.poll() is None:
                try:
                    peak.update(rss_kb(pid))
                except FileNotFoundError:
                    return
                time.sleep(0.5)

        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        process.communicate(timeout=args.timeout)
        mission_s = time.monotonic() - began
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            process.communicate(timeout=30)
    result = json.loads(out.read_text())
    tasks = {task["id"]: task for task in result["tasks"]}
    accepted = [s for s in submissions if s.reply is not None and s.reply.accepted]
    rejected = [s for s in submissions if s.reply is not None and not s.reply.accepted]
    unanswered = [s for s in submissions if s.reply is None]
    lost = [s.task_id for s in accepted if s.task_id not in tasks]
    outcome = [tasks[s.task_id]["status"] for s in accepted if s.task_id in tasks]
    refused_in_result = [t for t in tasks.values() if ".rejected" in t["id"] or t["id"].startswith("rejected.")]
    print(f"load: {args.submissions} submissions from {args.submitters} submitters in {load_s:.2f} s "
          f"(asked for {args.within:g} s); {args.size}x{args.size} map, {args.robots} robots, tick_s {args.tick_s}, "
          f"method {args.method}")
    print(f"  acknowledgements: {percentiles([s.ack_s for s in submissions])}")
    print(f"  replies: {len(accepted)} accepted, {len(rejected)} rejected, {len(unanswered)} unanswered")
    print(f"  result: accepted -> {outcome.count('completed')} completed, {outcome.count('rejected')} rejected; "
          f"refused -> {len(refused_in_result)} rejected tasks in the result; lost {len(lost)}")
    print(f"  mission: completed={result['completed']} ({result['stopped_reason']}), makespan {result['makespan']}, "
          f"{mission_s:.1f} s from the first submission to the result, computation {result['runtime_s']:.1f} s")
    released = [tasks[s.task_id]["released_at"] for s in accepted if s.task_id in tasks]
    print(f"  submitted tasks taken in at t = {min(released, default=0)}..{max(released, default=0)}; "
          f"the mission loop's wall_s {result['wall_s']:.1f} s")
    print(f"  coordinator RSS: before {before['VmRSS'] / 1024:.1f} MiB, after the load {after['VmRSS'] / 1024:.1f} MiB, "
          f"peak {max(peak['VmHWM'], after['VmHWM']) / 1024:.1f} MiB")


# -- flood -------------------------------------------------------------------------------------------
def run_flood(args: argparse.Namespace, workdir: Path) -> None:
    from tsotan_dist.protocol import MSGPACK, TaskReply, TaskSubmit

    args.tick_s = 0.1 if args.tick_s is None else args.tick_s
    config = workdir / "flood.toml"
    # The one queued task comes late (its timestep is printed): the mission runs through the flood.
    config.write_text(LOAD_MISSION.format(size=args.size, robots=args.robots, tick_s=args.tick_s,
                                          probability=1e-4, method=args.method))
    setup = build_mission(load_config(config))
    print(f"flood: the queued task is released at t={max(r.release for r in setup.releases)} "
          f"({max(r.release for r in setup.releases) * args.tick_s:.0f} s)", flush=True)
    mission = f"bench-flood-{os.getpid()}"
    endpoint = f"unixsock-stream/{workdir}/f.sock"
    out = workdir / "flood.json"
    code = Path(args.code).resolve() if args.code else REPO
    # A baseline checkout (--code) is launched as it is, with --insecure passed on if asked for.
    open_hub = args.insecure
    flags = ["--insecure"] if args.insecure else []
    process = subprocess.Popen([*TSOTAN, "launch", str(config), "--listen", endpoint, "--mission", mission,
                                "--out", str(out), *flags], cwd=workdir, env=dict(os.environ, PYTHONPATH=str(code)),
                               stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    keys = MissionKeys(mission)
    try:
        wait_for(process.stdout, "robots are up")
        pid = coordinator_pid(mission)
        session = open_observer(endpoint, client_options(out, "submitter", open_hub))
        before = rss_kb(pid)
        window = threading.BoundedSemaphore(args.window)
        counts = {"answered": 0, "unanswered": 0}
        reasons: dict[str, int] = {}
        lock = threading.Lock()
        payload = TaskSubmit(60000, 60000).encode()   # outside the map
        began = time.monotonic()
        for k in range(args.submissions):
            window.acquire()
            got = []

            def done(got=got, k=k) -> None:
                with lock:
                    counts["answered" if got else "unanswered"] += 1
                    if got and (k % 1000 == 0 or k == args.submissions - 1):
                        try:
                            reason = TaskReply.decode(got[0].ok.payload.to_bytes()).reason or "accepted"
                        except Exception:   # noqa: BLE001 - a benchmark counts what it cannot read
                            reason = "unreadable"
                        key = reason.split(":")[0]
                        reasons[key] = reasons.get(key, 0) + 1
                window.release()

            session.get(keys.tasks_submit, zenoh.handlers.Callback(lambda r, got=got: got.append(r), done,
                                                                   indirect=False),
                        payload=payload, encoding=zenoh.Encoding(MSGPACK), timeout=10.0)
            if k % 100000 == 99999:
                print(f"  ... {k + 1} sent, {time.monotonic() - began:.0f} s", flush=True)
        for _ in range(args.window):
            window.acquire()
        flood_s = time.monotonic() - began
        after = rss_kb(pid)
        time.sleep(args.burst_pause)   # the rate limit's bucket fills again
        free = setup.grid.free_cells()[-1]
        accepted = None
        for _ in range(20):
            replies = [TaskReply.decode(r.ok.payload.to_bytes()) for r in session.get(
                keys.tasks_submit, payload=TaskSubmit(int(free[0]), int(free[1]), "after-flood").encode(),
                encoding=zenoh.Encoding(MSGPACK), timeout=10.0) if r.ok is not None]
            if replies and replies[0].accepted:
                accepted = replies[0]
                break
            time.sleep(1.0)
        close_session(session)
        process.communicate(timeout=args.timeout)
        final = rss_kb(pid) if Path(f"/proc/{pid}").exists() else after
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            process.communicate(timeout=30)
    result = json.loads(out.read_text())
    tasks = {task["id"]: task for task in result["tasks"]}
    done_ok = all(t["status"] == "completed" for t in tasks.values()
                  if not (".rejected" in t["id"] or t["id"].startswith("rejected.")))
    print(f"flood: {args.submissions} refused submissions from one submitter in {flood_s:.1f} s "
          f"({args.submissions / flood_s:.0f}/s, window {args.window}); code {code}")
    print(f"  replies: {counts['answered']} answered, {counts['unanswered']} unanswered; sampled reasons {reasons}")
    print(f"  coordinator VmRSS: before {before['VmRSS'] / 1024:.1f} MiB, after the flood {after['VmRSS'] / 1024:.1f} "
          f"MiB (growth {(after['VmRSS'] - before['VmRSS']) / 1024:.1f} MiB), peak VmHWM "
          f"{max(after['VmHWM'], final.get('VmHWM', 0)) / 1024:.1f} MiB")
    print(f"  result: {out.stat().st_size / 1e6:.2f} MB; rejected_submissions {result.get('rejected_submissions')}; "
          f"{len(tasks)} tasks listed; clock {result['clock']}")
    print(f"  the task after the flood: {'accepted' if accepted else 'NOT accepted'}, "
          f"{tasks.get('after-flood', {}).get('status')}; every accepted task done: {done_ok}; "
          f"completed={result['completed']}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--part", choices=["detect", "load", "flood"], required=True)
    parser.add_argument("--window", type=int, default=256, help="flood: queries in flight at once")
    parser.add_argument("--burst-pause", type=float, default=6.0, help="flood: seconds before the valid task")
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--lease-ms", type=int, default=1000)
    parser.add_argument("--submissions", type=int, default=1000)
    parser.add_argument("--within", type=float, default=10.0)
    parser.add_argument("--submitters", type=int, default=4)
    parser.add_argument("--size", type=int, default=32)
    parser.add_argument("--robots", type=int, default=8)
    parser.add_argument("--tick-s", type=float, help="mission.tick_s (default 0.05 for detect, 0.02 for load)")
    parser.add_argument("--method", default="greedy", choices=["tsotan", "complete", "greedy"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=900.0)
    parser.add_argument("--insecure", action="store_true", help="launch with an open hub (default: authenticated)")
    parser.add_argument("--code", help="launch another checkout's code instead (a baseline, e.g. /work/main: open hub)")
    args = parser.parse_args()
    workdir = Path(tempfile.mkdtemp(prefix="br", dir="/tmp"))
    try:
        {"detect": run_detect, "load": run_load, "flood": run_flood}[args.part](args, workdir)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
