"""Issue 22's heading targets for the path planners (motion "rotate"), printed as numbers.

1. ``single``: a single robot's planned path length against a breadth-first search over (cell, heading)
   written here (not `paths.heading`), on random start/goal pairs of MovingAI maps with random headings.
2. ``crowd``: `lacam` on random-32-32-20 with the .scen file's first K start/goal pairs and seeded random
   headings: solved or not, seconds, `validate_headings` violations, and the SOC over the heading-aware
   bound (sum over agents of the fewest actions to their goal from their start state).

    python3 scripts/bench_headings.py --single 20 --agents 50 150 200
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_paths import load_map, scenario_pairs  # noqa: E402

from tsotan_dist.graphs import RobotGraph  # noqa: E402
from tsotan_dist.maps import largest_component  # noqa: E402
from tsotan_dist.paths import PlanningAgent  # noqa: E402
from tsotan_dist.paths.heading import HeadingDistances, HeadingGrid  # noqa: E402
from tsotan_dist.paths.lacam import LaCAMPlanner  # noqa: E402
from tsotan_dist.paths.validator import validate_headings  # noqa: E402

AHEAD = ((1, 0), (0, 1), (-1, 0), (0, -1))   # E S W N


def bfs_actions(grid, start, heading, goal) -> int:
    """Fewest actions (forward, turn, wait) from (start, heading) to stand on goal: a plain BFS."""
    passable = grid.passable()
    seen = {(start, heading)}
    queue = deque([(start, heading, 0)])
    while queue:
        cell, h, d = queue.popleft()
        if cell == goal:
            return d
        dx, dy = AHEAD[h]
        ahead = (cell[0] + dx, cell[1] + dy)
        nexts = [(cell, (h + 1) % 4), (cell, (h + 3) % 4)]
        if grid.in_bounds(ahead) and passable[ahead[1], ahead[0]]:
            nexts.append((ahead, h))
        for state in nexts:
            if state not in seen:
                seen.add(state)
                queue.append((*state, d + 1))
    return -1


def arrival(path, goal) -> int:
    """The timestep from which the path stays on its goal."""
    t = len(path) - 1
    while t > 0 and path[t - 1] == goal:
        t -= 1
    return t


def single(maps, count, seed) -> int:
    rng = np.random.default_rng(seed)
    misses = 0
    print(f"single robot, motion rotate: planned length vs BFS over (cell, heading), {count} pairs")
    for k in range(count):
        name = maps[k % len(maps)]
        grid = load_map(name, seed)
        component = largest_component(grid.passable())
        free = [(int(x), int(y)) for y, x in zip(*np.nonzero(component))]
        a, b = (free[int(i)] for i in rng.choice(len(free), size=2, replace=False))
        heading = int(rng.integers(4))
        agent = PlanningAgent("r0", RobotGraph(grid), a, (b,), 0.3, heading)
        planner = LaCAMPlanner(time_limit_s=60.0, rng=np.random.default_rng(k))
        paths = planner.plan([agent], 1)
        length, best = arrival(paths[0], b), bfs_actions(grid, a, heading, b)
        bad = validate_headings([agent], paths, planner.last_headings, [heading])
        ok = length == best and not bad
        misses += not ok
        print(f"  {name:<16} {a} facing {'ESWN'[heading]} -> {b}: planned {length}, BFS {best}, "
              f"violations {len(bad)} {'ok' if ok else 'MISMATCH'}")
    print(f"single: {count - misses}/{count} equal to BFS")
    return misses


def crowd(counts, seeds, time_limit) -> int:
    name = "random-32-32-20"
    grid = load_map(name, 0)
    pairs = scenario_pairs(name)
    graph = RobotGraph(grid)
    passable = grid.passable()
    table = HeadingDistances(HeadingGrid(passable.ravel(), grid.height, grid.width))
    failures = 0
    print(f"lacam, motion rotate, {name}, the .scen file's first K pairs, time limit {time_limit:.0f} s")
    for count in counts:
        for seed in seeds:
            rng = np.random.default_rng(seed)
            headings = [int(h) for h in rng.integers(0, 4, size=count)]
            agents = [PlanningAgent(f"r{k}", graph, s, (g,), 0.3, headings[k]) for k, (s, g) in enumerate(pairs[:count])]
            bound = sum(table.distance(a.start[1] * grid.width + a.start[0], a.heading,
                                       a.goals[0][1] * grid.width + a.goals[0][0]) for a in agents)
            planner = LaCAMPlanner(time_limit_s=time_limit, rng=np.random.default_rng(seed))
            began = time.perf_counter()
            paths = planner.plan(agents, 1)
            seconds = time.perf_counter() - began
            bad = validate_headings(agents, paths, planner.last_headings, headings)
            on_goal = sum(path[-1] == a.goals[0] for a, path in zip(agents, paths))
            soc = sum(arrival(path, a.goals[0]) for a, path in zip(agents, paths))
            solved = planner.last_method == "lacam"
            failures += not (solved and not bad and on_goal == count)
            print(f"  K {count:>3} seed {seed}: {planner.last_method}, {seconds:.2f} s, on goals {on_goal}/{count}, "
                  f"violations {len(bad)}, makespan {len(paths[0]) - 1}, SOC {soc} / bound {bound} = {soc / bound:.3f}")
    return failures


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--single", type=int, default=20, help="random start/goal pairs for the single-robot check")
    parser.add_argument("--single-maps", nargs="+", default=["random-32-32-20", "den520d", "ost003d", "random-64-64-20"])
    parser.add_argument("--agents", nargs="*", type=int, default=[50, 150, 200])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--time-limit", type=float, default=60.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    bad = single(args.single_maps, args.single, args.seed) if args.single else 0
    bad += crowd(args.agents, args.seeds, args.time_limit) if args.agents else 0
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
