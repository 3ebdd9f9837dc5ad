"""Benchmarks of the distributed deployment.

``--part gather``: the coordinator's cost gather (`ZenohCostSource.gather`)
from N real agent processes over loopback TCP, on a 50x50 random map with 20 %
obstacles and 30 tasks. Two request kinds per round:

* ``fresh``: 30 new task cells each round, so every agent computes every
  distance field (the worst case: a complete reassignment after new tasks);
* ``online``: one task replaced by a new one each round, robots at new cells
  (an online task arrives: one new distance field per agent);
* ``repeat``: the same tasks, robots at new cells, so agents reuse their cached
  fields (replanning checks between task arrivals).

It prints the median, p95 and max wall time of a gather per agent count and
request kind, the number of gathers that missed a reply, and, for scale, how
long one agent's `robot_matrix` takes in this process. Targets: median
<= 10 ms for 6 agents, <= 50 ms for 32.

    python scripts/bench_distributed.py --part gather [--agents 6 32] [--rounds 100]

``--part mission``: whole missions. For each config (default: the built-in
mission and configs/paper-random.toml) it runs ``tsotan launch`` (coordinator
+ one agent process per robot on loopback TCP) and ``tsotan simulate`` with
the same seed, checks they decided the same things, and prints the launch's
total wall time (start-up included) and the mission loop's wall time in both
(the result's ``wall_s``). Targets: distributed loop <= 1.3x in-process on the
paper config; default ``tsotan launch`` <= 60 s wall including start-up.

    python scripts/bench_distributed.py --part mission [--configs default configs/paper-random.toml] [--repeat 3]

``--part realtime``: launched missions on a wall clock with decisions made
ahead (tsotan_dist/realtime.py): 20 robots x (40 + 100) tasks at tick_s = 0.2
and 50 x (100 + 200) at 0.5 on random-64-64-20, the paper's setup at 0.1. Per
mission: late ticks, tick jitter as an observer client on the hub sees it
(|interval - tick_s|, p99 and max), the mission loop's wall time against
makespan x tick_s, start-up, and the makespan against lockstep ``simulate``.
Targets: 0 late ticks and jitter p99 <= 20 ms at 20 robots, late ticks <= 1 %
and makespan within 3 % of lockstep at 50, 0 late ticks on the paper setup.

    python scripts/bench_distributed.py --part realtime [--cases 20x140@0.2 50x300@0.5 paper@0.1] [--no-background]

The case 10x160@0.1 (10 robots, 60 + 100 tasks, tick_s = 0.1) is one whose
complete reassignments a window's 0.25 s budget leaves unproven: the row's
``background`` shows the background solves started, adopted, discarded and
the makespan they gained (against ``--no-background``).
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from agents.robot import agent_command  # noqa: E402
from processes import cpu_seconds, end_processes  # noqa: E402
from tsotan_dist.cost_source import CostRequest, RouteStart, robot_matrix  # noqa: E402
from tsotan_dist.generators import generate  # noqa: E402
from tsotan_dist.graphs import RobotGraph, RobotSpec  # noqa: E402
from tsotan_dist.keys import MissionKeys  # noqa: E402
from tsotan_dist.runner import without_timings  # noqa: E402
from tsotan_dist.transport import Presence, ZenohCostSource, hub_config, open_session  # noqa: E402

MAP = dict(family="random", width=50, height=50, obstacle_density=0.2)


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _summary(times_s: list[float]) -> dict[str, float]:
    ms = np.array(times_s) * 1000
    return {"median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)), "max_ms": float(ms.max())}


def _spawn_agents(count: int, starts, endpoint: str, mission: str, seed: int) -> list[subprocess.Popen]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])))
    generator = {**MAP, "seed": seed}
    return [subprocess.Popen(agent_command(mission, RobotSpec(f"r{i}", starts[i]), [endpoint], generator=generator),
                             cwd=REPO, env=env)
            for i in range(count)]


def bench_gather(agent_counts: list[int], rounds: int, task_count: int, seed: int) -> dict:
    grid = generate(MAP["family"], MAP["width"], MAP["height"], seed, MAP["obstacle_density"])
    free = grid.free_cells()
    rng = np.random.default_rng(seed)
    results: dict = {"map": {**MAP, "seed": seed}, "tasks": task_count, "rounds": rounds, "runs": []}

    graph = RobotGraph.for_robot(grid, RobotSpec("r0", free[0]))
    local = []
    for r in range(rounds):
        tasks = [free[i] for i in rng.choice(len(free), task_count, replace=False)]
        began = time.perf_counter()
        robot_matrix(graph, CostRequest(r, tasks, {"r0": RouteStart(free[0])}), "r0")
        local.append(time.perf_counter() - began)
    results["one_robot_matrix_fresh"] = _summary(local)
    print(f"one robot_matrix, {task_count} fresh tasks, in process: median {_summary(local)['median_ms']:.2f} ms")

    for count in agent_counts:
        endpoint = f"tcp/127.0.0.1:{_free_port()}"
        keys = MissionKeys(f"bench-{os.getpid()}-{count}")
        starts = [free[i] for i in rng.choice(len(free), count, replace=False)]
        with open_session(hub_config([endpoint])) as hub:
            presence = Presence(hub, keys)
            began = time.perf_counter()
            processes = _spawn_agents(count, starts, endpoint, keys.mission, seed)
            try:
                ids = [f"r{i}" for i in range(count)]
                if not presence.wait_for(ids, 120):
                    raise RuntimeError(f"only {len(presence.alive)} of {count} agents came up")
                startup = time.perf_counter() - began
                source = ZenohCostSource(hub, keys, presence, timeout_s=2.0, instance="bench")
                tasks = [free[i] for i in rng.choice(len(free), task_count, replace=False)]
                for warm in range(5):
                    source.gather(CostRequest(warm, tasks, {r: RouteStart(s) for r, s in zip(ids, starts)}))
                for kind in ("fresh", "online", "repeat"):
                    times, incomplete = [], 0
                    agents_cpu, hub_cpu = cpu_seconds([p.pid for p in processes]), time.process_time()
                    for r in range(rounds):
                        if kind == "fresh":
                            tasks = [free[i] for i in rng.choice(len(free), task_count, replace=False)]
                        elif kind == "online":
                            tasks = [*tasks[1:], free[int(rng.integers(len(free)))]]
                        cells = [free[i] for i in rng.choice(len(free), count, replace=False)]
                        request = CostRequest(1000 + r, tasks, {rid: RouteStart(c) for rid, c in zip(ids, cells)})
                        t0 = time.perf_counter()
                        matrices = source.gather(request)
                        times.append(time.perf_counter() - t0)
                        incomplete += len(matrices) != count
                    stats = _summary(times)
                    stats["agents_cpu_ms_per_gather"] = (cpu_seconds([p.pid for p in processes]) - agents_cpu) * 1000 / rounds
                    stats["hub_cpu_ms_per_gather"] = (time.process_time() - hub_cpu) * 1000 / rounds
                    load = os.getloadavg()[0]
                    results["runs"].append({"agents": count, "kind": kind, "startup_s": startup,
                                            "incomplete": incomplete, "load_average_1min": load, **stats})
                    print(f"gather {count:3d} agents, {kind:6s} tasks: median {stats['median_ms']:6.2f} ms, "
                          f"p95 {stats['p95_ms']:6.2f} ms, max {stats['max_ms']:7.2f} ms, "
                          f"incomplete {incomplete}/{rounds}, CPU per gather: agents {stats['agents_cpu_ms_per_gather']:.1f} ms, "
                          f"hub {stats['hub_cpu_ms_per_gather']:.1f} ms (agents up in {startup:.1f} s, load average {load:.1f})",
                          flush=True)
            finally:
                end_processes(processes)
    return results


NOT_COMPARED = {"transport", "mission"}   # besides the timings


def bench_mission(configs: list[str], repeat: int, seed: int) -> dict:
    import tempfile
    import uuid

    results = {}
    tsotan = [sys.executable, "-m", "tsotan_dist"]
    for config in configs:
        rows = []
        for run in range(repeat):
            with tempfile.TemporaryDirectory() as folder:
                launched_path, simulated_path = Path(folder) / "launch.json", Path(folder) / "simulate.json"
                mission = f"bench-{uuid.uuid4().hex[:8]}"
                source = [] if config == "default" else [config]
                began = time.perf_counter()
                subprocess.run([*tsotan, "launch", *source, "--seed", str(seed), "--mission", mission,
                                "--listen", f"tcp/127.0.0.1:{_free_port()}", "--out", str(launched_path)],
                               check=True, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                launch_wall = time.perf_counter() - began
                simulate_config = str(REPO / "configs" / "default.toml") if config == "default" else config
                subprocess.run([*tsotan, "simulate", simulate_config, "--seed", str(seed), "--quiet", "--out",
                                str(simulated_path)], check=True, cwd=REPO, stdout=subprocess.DEVNULL)
                launched = json.loads(launched_path.read_text())
                simulated = json.loads(simulated_path.read_text())
            same = ({k: v for k, v in without_timings(launched).items() if k not in NOT_COMPARED}
                    == {k: v for k, v in without_timings(simulated).items() if k not in NOT_COMPARED})
            rows.append({"launch_wall_s": launch_wall, "loop_distributed_s": launched["wall_s"],
                         "loop_in_process_s": simulated["wall_s"], "same_result": same,
                         "makespan": launched["makespan"]})
            print(f"{config} run {run}: launch {launch_wall:.2f} s wall, loop {launched['wall_s']:.3f} s distributed "
                  f"vs {simulated['wall_s']:.3f} s in-process, same result: {same}", file=sys.stderr)
        median = lambda key: float(np.median([r[key] for r in rows]))   # noqa: E731
        results[config] = {"runs": rows, "launch_wall_s_median": median("launch_wall_s"),
                           "loop_ratio_median": median("loop_distributed_s") / median("loop_in_process_s"),
                           "all_same": all(r["same_result"] for r in rows)}
        print(f"{config}: launch wall median {results[config]['launch_wall_s_median']:.2f} s; distributed / "
              f"in-process loop time {results[config]['loop_ratio_median']:.2f}x; identical results in "
              f"{sum(r['same_result'] for r in rows)}/{len(rows)} runs")
    return results


REALTIME_CASES = {
    # name: (robots, initial, queued, map, tick_s); maps from ../shared/benchmarks/movingai beside the checkout
    "20x140@0.2": (20, 40, 100, "random-64-64-20.map", 0.2),
    "50x300@0.5": (50, 100, 200, "random-64-64-20.map", 0.5),
    "paper@0.1": (6, 10, 20, None, 0.1),
    # Complete reassignments its 0.25 s window budget leaves unproven: background solves (not a target case).
    "10x160@0.1": (10, 60, 100, "random-64-64-20.map", 0.1),
}


def _realtime_config(folder: Path, name: str, seed: int, background: bool) -> Path:
    robots, initial, queued, map_file, tick_s = REALTIME_CASES[name]
    where = (f'file = "{REPO.parent / "shared" / "benchmarks" / "movingai" / map_file}"' if map_file else
             'generator = "random"\nwidth = 50\nheight = 50\nobstacle_density = 0.2\nseed = 1')
    probability = 1.0 if map_file else 0.25
    config = folder / f"{name.replace('@', '-')}.toml"
    config.write_text(f"seed = {seed}\n[map]\n{where}\n[robots]\ncount = {robots}\n[tasks]\ninitial = {initial}\n"
                      f"queued = {queued}\nprobability = {probability}\n[mission]\ntick_s = {tick_s}\n"
                      f"background_solves = {str(background).lower()}\n"
                      f"[tsotan]\ngamma = 1.5\n")
    return config


def bench_realtime(cases: list[str], seed: int, background: bool = True) -> dict:
    """Launched missions on a wall clock, decisions made ahead: late ticks, tick jitter seen by an
    observer on the hub, wall time against makespan x tick_s, makespan against lockstep simulate."""
    import tempfile
    import uuid

    import zenoh

    from tsotan_dist.transport.sessions import SessionOptions, client_config, open_guarded

    tsotan = [sys.executable, "-m", "tsotan_dist"]
    results = {}
    for name in cases:
        tick_s = REALTIME_CASES[name][4]
        with tempfile.TemporaryDirectory() as scratch:
            folder = Path(scratch)
            config = _realtime_config(folder, name, seed, background)
            endpoint = f"tcp/127.0.0.1:{_free_port()}"
            mission = f"rt-{uuid.uuid4().hex[:8]}"
            out, simulated_out = folder / "launch.json", folder / "simulate.json"
            began = time.perf_counter()
            launch = subprocess.Popen([*tsotan, "launch", str(config), "--mission", mission, "--listen", endpoint,
                                       "--out", str(out)], cwd=REPO, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL)
            arrivals: list[float] = []
            observer = None
            # The observer logs in as the mission's read-only viewer (written beside the result at start).
            viewer = out.with_name(f"{out.stem}.viewer.json5")
            while observer is None and launch.poll() is None:
                try:
                    if viewer.exists():
                        login = SessionOptions(connect_timeout_ms=500, config_file=str(viewer))
                        observer = open_guarded(client_config([endpoint], login))
                        continue
                except zenoh.ZError:
                    pass
                time.sleep(0.2)
            if observer is not None:
                observer.declare_subscriber(MissionKeys(mission).clock, lambda _sample: arrivals.append(time.monotonic()))
            launch.wait()
            launch_wall = time.perf_counter() - began
            if observer is not None:
                observer.close()
            subprocess.run([*tsotan, "simulate", str(config), "--quiet", "--out", str(simulated_out)], check=True,
                           cwd=REPO, stdout=subprocess.DEVNULL)
            launched, simulated = json.loads(out.read_text()), json.loads(simulated_out.read_text())
        intervals = np.diff(arrivals[1:]) if len(arrivals) > 2 else np.array([0.0])
        jitter = np.abs(intervals - tick_s)
        clock = launched["clock"]
        ideal = launched["makespan"] * tick_s
        row = {"robots": REALTIME_CASES[name][0], "tick_s": tick_s, "completed": launched["completed"],
               "makespan": launched["makespan"], "lockstep_makespan": simulated["makespan"],
               "ticks": clock["ticks"], "late_ticks": clock["late_ticks"],
               "late_share": clock["late_ticks"] / max(clock["ticks"], 1),
               "max_tick_lateness_s": clock["max_tick_lateness_s"],
               "jitter_p99_ms": float(1000 * np.percentile(jitter, 99)), "jitter_max_ms": float(1000 * jitter.max()),
               "loop_wall_s": launched["wall_s"], "ideal_s": ideal, "startup_s": launch_wall - launched["wall_s"],
               "decisions_max_s": max((b.get("runtime_s", 0.0) for b in launched["bounds"][1:]), default=0.0),
               "background": clock.get("background")}
        results[name] = row
        print(f"{name}: {row['robots']} robots, completed {row['completed']}, makespan {row['makespan']} "
              f"(lockstep {row['lockstep_makespan']}), late ticks {row['late_ticks']}/{row['ticks']}, "
              f"tick jitter p99 {row['jitter_p99_ms']:.1f} ms (max {row['jitter_max_ms']:.1f}), mission loop "
              f"{row['loop_wall_s']:.1f} s vs makespan x tick_s {ideal:.1f} s (start-up {row['startup_s']:.1f} s), "
              f"longest window decision {row['decisions_max_s']:.2f} s, background solves {row['background']}",
              flush=True)
    return results


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--part", choices=("gather", "mission", "realtime"), required=True)
    parser.add_argument("--cases", nargs="+", default=list(REALTIME_CASES), help="--part realtime: which missions")
    parser.add_argument("--configs", nargs="+", default=["default", "configs/paper-random.toml"],
                        help="--part mission: configs to launch ('default' = the built-in mission)")
    parser.add_argument("--repeat", type=int, default=3, help="--part mission: runs per config")
    parser.add_argument("--agents", type=int, nargs="+", default=[6, 32])
    parser.add_argument("--rounds", type=int, default=100)
    parser.add_argument("--tasks", type=int, default=30)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--no-background", action="store_true",
                        help="--part realtime: background_solves = false (the baseline for background solves)")
    parser.add_argument("--out", help="write the figures as JSON here")
    args = parser.parse_args()
    if args.part == "mission":
        results = bench_mission(args.configs, args.repeat, args.seed)
    elif args.part == "realtime":
        results = bench_realtime(args.cases, args.seed, not args.no_background)
    else:
        results = bench_gather(args.agents, args.rounds, args.tasks, args.seed)
    if args.out:
        Path(args.out).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
