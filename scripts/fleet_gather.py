"""One launched fleet's cost gathers with one new task each, for `bench_fleet.py`'s ``gather-50``.

Starts a hub and N agent processes (``tsotan agent``) on a random map, then
times `ZenohCostSource.gather` over rounds shaped like a window decision of a
running mission: one task done and dropped, one new task, the task order
shuffled (a reassignment reorders the routes) and every robot a few cells
further on. Every other round announces its new tasks on ``tasks/events`` (as
a coordinator does when it accepts a task) ``--lead`` seconds before the
gather, as a mission does: tasks are accepted during a window and gathered at
its end; the other rounds wait as long without announcing. After each gather
every robot gets a plan (where it stands), as the window's decision ends with
plans to the robots that move. Prints one JSON
line: median / p95 gather of either kind of round, the agents' CPU inside the
gather and ahead of it, and this process's CPU (the coordinator's side).

It imports only what every checkout has (the bench runs it with a baseline's
``PYTHONPATH`` too), so it is its own file rather than part of bench_fleet.py.

    python scripts/fleet_gather.py [--agents 50] [--tasks 300] [--rounds 40] [--size 128] [--new 1] [--lead 0.3]
        [--no-prefetch]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time

import numpy as np
import zenoh

from agents.robot import agent_command
from processes import cpu_seconds, end_processes
from tsotan_dist.cost_source import CostRequest, RouteStart
from tsotan_dist.generators import generate
from tsotan_dist.graphs import RobotGraph, RobotSpec
from tsotan_dist.keys import MissionKeys
from tsotan_dist.protocol import MSGPACK, Plan, TaskEvent
from tsotan_dist.transport import Presence, ZenohCostSource, hub_config, open_session

WARM_ROUNDS = 3


def _walk(graph: RobotGraph, cell, steps: int, rng: np.random.Generator):
    """``cell`` moved ``steps`` random moves on ``graph`` (a robot driving on during a window)."""
    for _ in range(steps):
        here = graph.topology.flat(cell)
        options = graph.topology.neighbours(here)
        if options:
            index = options[int(rng.integers(len(options)))]
            cell = (index % graph.grid.width, index // graph.grid.width)
    return cell


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--agents", type=int, default=50)
    parser.add_argument("--tasks", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=40)
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--new", type=int, default=1, help="new tasks per round (a mission's window: ~5)")
    parser.add_argument("--lead", type=float, default=0.3,
                        help="seconds between a round's announcement and its gather (default 0.3)")
    parser.add_argument("--no-prefetch", action="store_true",
                        help="agents as `tsotan launch` starts them on a lockstep clock (tick_s = 0): every "
                             "field computed inside the gather")
    args = parser.parse_args()
    generator = {"family": "random", "width": args.size, "height": args.size, "obstacle_density": 0.2,
                 "seed": args.seed}
    grid = generate("random", args.size, args.size, args.seed, 0.2)
    free = grid.free_cells()
    rng = np.random.default_rng(args.seed)
    ids = [f"r{i}" for i in range(args.agents)]
    cells = {rid: free[i] for rid, i in zip(ids, rng.choice(len(free), args.agents, replace=False))}
    graph = RobotGraph.for_robot(grid, RobotSpec("walker", free[0]))
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{probe.getsockname()[1]}"
    keys = MissionKeys(f"fleet-gather-{os.getpid()}")
    with open_session(hub_config([endpoint])) as hub:
        presence = Presence(hub, keys)
        began = time.perf_counter()
        processes = [subprocess.Popen(agent_command(keys.mission, RobotSpec(rid, cells[rid]), [endpoint],
                                                    generator=generator, instance="bench",
                                                    extra=["--no-prefetch"] if args.no_prefetch else []))
                     for rid in ids]
        try:
            if not presence.wait_for(ids, 120):
                raise RuntimeError(f"only {len(presence.alive)} of {args.agents} agents came up")
            up_s = time.perf_counter() - began
            source = ZenohCostSource(hub, keys, presence, timeout_s=10.0, instance="bench")
            tasks = [free[i] for i in rng.choice(len(free), args.tasks, replace=False)]
            times: dict[bool, list[float]] = {True: [], False: []}
            cpu: dict[bool, list[float]] = {True: [0.0, 0.0], False: [0.0, 0.0]}   # [in the gather, ahead]
            missed = 0
            hub_cpu = 0.0
            pids = [p.pid for p in processes]
            for r in range(WARM_ROUNDS + args.rounds):
                announced = r >= WARM_ROUNDS and (r - WARM_ROUNDS) % 2 == 0
                before = cpu_seconds(pids)
                if r:
                    for _ in range(args.new):
                        tasks.pop(int(rng.integers(len(tasks))))
                    fresh = [free[int(rng.integers(len(free)))] for _ in range(args.new)]
                    if announced:
                        for k, cell in enumerate(fresh):
                            event = TaskEvent("accepted", f"bench{r}-{k}", cell, r)
                            hub.put(keys.tasks_events, event.encode(), encoding=zenoh.Encoding(MSGPACK))
                    tasks += fresh
                    tasks = [tasks[i] for i in rng.permutation(len(tasks))]
                    cells = {rid: _walk(graph, c, 5, rng) for rid, c in cells.items()}
                    time.sleep(args.lead)
                request = CostRequest(r, tuple(tasks), {rid: RouteStart(c) for rid, c in cells.items()})
                if r == WARM_ROUNDS:
                    hub_cpu = time.process_time()
                ahead = cpu_seconds(pids)
                t0 = time.perf_counter()
                matrices = source.gather(request)
                elapsed = time.perf_counter() - t0
                if r >= WARM_ROUNDS:
                    times[announced].append(elapsed)
                    cpu[announced][0] += cpu_seconds(pids) - ahead
                    cpu[announced][1] += ahead - before
                    missed += len(matrices) != args.agents
                for rid, cell in cells.items():
                    plan = Plan(rid, r + 1, r, (cell,), "bench")
                    hub.put(keys.agent_plan(rid), plan.encode(), encoding=zenoh.Encoding(MSGPACK))
            hub_cpu = time.process_time() - hub_cpu
        finally:
            end_processes(processes)
    figures = {"agents_up_s": round(up_s, 1)}
    for announced, label in ((False, ""), (True, "announced_")):
        ms = np.array(times[announced]) * 1000
        figures[f"{label}median_gather_ms"] = round(float(np.median(ms)), 1)
        figures[f"{label}p95_gather_ms"] = round(float(np.percentile(ms, 95)), 1)
        figures[f"{label}agents_cpu_ms_per_gather"] = round(1000 * cpu[announced][0] / len(ms), 1)
        figures[f"{label}agents_cpu_ms_ahead"] = round(1000 * cpu[announced][1] / len(ms), 1)
    print(json.dumps({**figures, "new_tasks_per_round": args.new, "lead_s": args.lead,
                      "prefetch": not args.no_prefetch,
                      "coordinator_cpu_ms_per_gather": round(1000 * hub_cpu / args.rounds, 1),
                      "gathers_missing_replies": missed, "load_average_1min": round(os.getloadavg()[0], 2)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
