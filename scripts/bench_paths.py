"""Benchmark of windowed path finding (RHCR, h = window, T_e = horizon) on MovingAI maps.

For each map, agent count, seed and planner it runs `run_windowed` until all
goals are visited (or deadlock / max timesteps), validates every executed run
with the independent validator, and prints per-window planning time (median,
p95), success rate, and makespan and sum of costs over their lower bounds
(each agent's own shortest goal sequence).

    python scripts/bench_paths.py --quick
    python scripts/bench_paths.py --maps random-32-32-20 --agents 50 --planners pbs --seeds 0 1 2

The dense ladder (``--ladder``) is the one-shot MAPF benchmark instead: the
first K agents of a MovingAI ``.scen`` file (or, on ``warehouse-96-64``, of a
`generators.warehouse_scenario` drawn with the first seed: starts anywhere,
goals on pick cells beside the shelves; one goal each, 4-connected,
radius 0.3, so our conflicts are vertex and swap conflicts), classic goal
semantics, every planner side by side in one run, with makespan and sum of
costs over their bounds (each agent's own shortest path) and the wall time of
the whole run:

    python scripts/bench_paths.py --ladder --maps random-32-32-20 --agents 25 50 100 200 300 \
        --planners pbs pibt lacam
    python scripts/bench_paths.py --ladder --maps warehouse-96-64 --agents 300 400 500 --planners pibt lacam

``--targets`` prints the dense-crowd targets' table instead (every argument after it goes to
``scripts/bench_paths_targets.py``: a baseline checkout, peer solvers such as lacam3):

    python scripts/bench_paths.py --targets --seeds 0 1 --baseline /tmp/main-copy \
        --peer lacam3='/opt/lacam3/build/main -m {map} -i {scen} -N {k} -o {out} -s {seed} -t 60 -v 0'
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from tsotan_dist.generators import random_map, warehouse_map, warehouse_scenario
from tsotan_dist.graphs import RobotGraph
from tsotan_dist.maps import largest_component, read_map
from tsotan_dist.paths import DeadlockDetector, PlanningAgent, lower_bound, make_planner, run_windowed, validate_paths

MOVINGAI = Path("/work/shared/benchmarks/movingai")
MAPS = ("random-50-50-20-generated", "random-32-32-20", "random-64-64-20", "den520d", "ost003d", "warehouse-96-64")
SCENARIOS = {"random-32-32-20": "random-32-32-20-random-1.scen", "ost003d": "ost003d-random-1.scen"}
PLANNERS = ("auto", "cbs", "pbs", "pibt", "lacam", "lacam+pbs")


def load_map(name: str, seed: int):
    if name == "random-50-50-20-generated":
        return random_map(50, 50, 0.2, seed=seed)
    if name == "warehouse-96-64":
        return warehouse_map(96, 64)   # shelf blocks 10 x 2, 2-cell aisles, a 4-cell border
    path = MOVINGAI / f"{name}.map"
    if not path.exists():
        return None
    return read_map(path)


def scenario_pairs(name: str) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    scen = SCENARIOS.get(name)
    if scen is None or not (MOVINGAI / scen).exists():
        return []
    pairs = []
    for line in (MOVINGAI / scen).read_text().splitlines()[1:]:
        fields = line.split("\t")
        if len(fields) >= 8:
            pairs.append(((int(fields[4]), int(fields[5])), (int(fields[6]), int(fields[7]))))
    return pairs


def make_agents(grid, name: str, count: int, seed: int, radius: float) -> list[PlanningAgent]:
    """Starts (and first goals) from the map's .scen file when there is one, else random cells of the
    largest component; 1-3 goals per agent; starts distinct, last goals distinct."""
    graph = RobotGraph(grid)
    rng = np.random.default_rng(seed)
    component = largest_component(grid.passable())
    free = [(int(x), int(y)) for y, x in zip(*np.nonzero(component))]
    pairs = [p for p in scenario_pairs(name) if component[p[0][1], p[0][0]] and component[p[1][1], p[1][0]]]
    if len(pairs) >= count:
        offset = int(rng.integers(0, len(pairs) - count + 1))
        pairs = pairs[offset:offset + count]
        starts = [s for s, _ in pairs]
        first_goals = [g for _, g in pairs]
    else:
        picks = rng.choice(len(free), size=2 * count, replace=False)
        starts = [free[int(i)] for i in picks[:count]]
        first_goals = [free[int(i)] for i in picks[count:]]
    agents, finals = [], set()
    for k in range(count):
        goals = [first_goals[k]]
        for _ in range(int(rng.integers(0, 3))):
            goals.append(free[int(rng.integers(len(free)))])
        while goals[-1] in finals or goals[-1] in starts[k + 1:]:
            goals[-1] = free[int(rng.integers(len(free)))]
        finals.add(goals[-1])
        agents.append(PlanningAgent(f"r{k}", graph, starts[k], tuple(goals), radius))
    return agents


def scenario_agents(grid, name: str, count: int, radius: float, generated: list | None = None) -> list[PlanningAgent] | None:
    """The first ``count`` start/goal pairs of the map's .scen file, or of ``generated`` pairs (None if
    there are fewer)."""
    pairs = generated if generated is not None else scenario_pairs(name)
    if len(pairs) < count:
        return None
    graph = RobotGraph(grid)
    return [PlanningAgent(f"r{k}", graph, start, (goal,), radius) for k, (start, goal) in enumerate(pairs[:count])]


def run_one(grid, name, count, seed, planner_name, time_limit, radius, max_timesteps, agents=None):
    agents = agents if agents is not None else make_agents(grid, name, count, seed, radius)
    planner = make_planner(planner_name, time_limit_s=time_limit, rng=np.random.default_rng(seed))
    result = run_windowed(agents, planner, window=10, horizon=5, max_timesteps=max_timesteps,
                          deadlock=DeadlockDetector(patience_windows=2))
    violations = validate_paths(agents, result.paths, check_goals=result.completed)
    bounds = [lower_bound(agent) for agent in agents]
    return {
        "completed": result.completed,
        "window_times": result.window_times_s,
        "makespan_ratio": result.makespan / max(1, max(bounds)) if result.completed else None,
        "soc_ratio": result.sum_of_costs / max(1, sum(bounds)) if result.completed else None,
        "violations": len(violations),
        "fallbacks": sum(v for k, v in result.methods.items() if k != planner_name),
        "windows": len(result.window_times_s),
        "runtime": result.runtime_s,
    }


def print_header(text: str) -> None:
    print(text)
    print("-" * len(text))


def percentile(values, q):
    return float(np.percentile(values, q)) if values else float("nan")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if "--targets" in argv:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from bench_paths_targets import main as targets
        return targets([a for a in argv if a != "--targets"])
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--maps", nargs="+", default=[m for m in MAPS if m != "warehouse-96-64"], choices=MAPS,
                        help="default: all but the generated warehouse (which the --ladder runs ask for)")
    parser.add_argument("--agents", nargs="+", type=int, default=[6, 25, 50, 100])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--planners", nargs="+", default=["cbs", "pbs"], choices=PLANNERS)
    parser.add_argument("--time-limit", type=float, default=1.0, help="per-window budget before falling back")
    parser.add_argument("--lacam-time-limit", type=float, default=60.0, help="LaCAM's budget for one search")
    parser.add_argument("--lacam-refine", type=float, default=None,
                        help="seconds LaCAM spends improving a solution it found (robots pushed off goals); "
                             "default: the planner's own (as long as the search, at least 0.6 s)")
    parser.add_argument("--ladder", action="store_true",
                        help="one-shot: the first K agents of each map's .scen file (random-32-32-20, ost003d) "
                             "or of a generated warehouse scenario (warehouse-96-64)")
    parser.add_argument("--radius", type=float, default=0.3)
    parser.add_argument("--max-timesteps", type=int, default=2000)
    parser.add_argument("--quick", action="store_true", help="one seed, 6 and 25 agents, two small maps")
    args = parser.parse_args(argv)
    if args.ladder:
        return ladder(args)
    if args.quick:
        args.maps = [m for m in args.maps if m in ("random-50-50-20-generated", "random-32-32-20")]
        args.agents, args.seeds = [a for a in args.agents if a <= 25] or [6], args.seeds[:1]
    print_header(f"{'map':<26} {'N':>4} {'planner':<7} {'runs':>4} {'success':>7} {'win med ms':>10} "
                 f"{'win p95 ms':>10} {'mk/LB':>6} {'soc/LB':>6} {'fallbk':>6} {'viol':>4} {'wall s':>7}")
    total_violations = 0
    for name in args.maps:
        for count in args.agents:
            for planner_name in args.planners:
                rows = []
                began = time.perf_counter()
                for seed in args.seeds:
                    grid = load_map(name, seed)
                    if grid is None:
                        break
                    rows.append(run_one(grid, name, count, seed, planner_name, args.time_limit, args.radius,
                                        args.max_timesteps))
                if not rows:
                    print(f"{name:<26} skipped: map not found under {MOVINGAI}")
                    break
                times = [1000 * t for row in rows for t in row["window_times"]]
                done = [row for row in rows if row["completed"]]
                makespan = statistics.mean(r["makespan_ratio"] for r in done) if done else float("nan")
                soc = statistics.mean(r["soc_ratio"] for r in done) if done else float("nan")
                violations = sum(r["violations"] for r in rows)
                total_violations += violations
                print(f"{name:<26} {count:>4} {planner_name:<7} {len(rows):>4} {len(done) / len(rows):>7.0%} "
                      f"{percentile(times, 50):>10.1f} {percentile(times, 95):>10.1f} {makespan:>6.3f} {soc:>6.3f} "
                      f"{sum(r['fallbacks'] for r in rows):>6} {violations:>4} {time.perf_counter() - began:>7.1f}",
                      flush=True)
    print(f"validator violations over all runs: {total_violations}")
    return 1 if total_violations else 0


def ladder(args) -> int:
    print_header(f"{'map':<16} {'K':>4} {'planner':<10} {'solved':>6} {'makespan':>8} {'mk/LB':>6} {'SOC':>7} "
                 f"{'soc/LB':>6} {'1st-visit SOC':>13} {'windows':>7} {'methods':<28} {'viol':>4} {'wall s':>7} "
                 f"{'cpu s':>7}")
    total_violations = 0
    for name in args.maps:
        generated = None
        if name == "warehouse-96-64":
            # A generated scenario, drawn once for the largest K: smaller K take its first pairs, as
            # the .scen rows are taken for the MovingAI maps.
            generated = warehouse_scenario(load_map(name, 0), max(args.agents), np.random.default_rng(args.seeds[0]))
        elif name not in SCENARIOS:
            print(f"{name:<16} skipped: no .scen file")
            continue
        grid = load_map(name, 0)
        for count in args.agents:
            agents = scenario_agents(grid, name, count, args.radius, generated) if grid is not None else None
            if agents is None:
                print(f"{name:<16} {count:>4} skipped: map or scenario missing under {MOVINGAI}")
                continue
            bounds = [lower_bound(agent) for agent in agents]
            for planner_name in args.planners:
                rng = np.random.default_rng(args.seeds[0])
                if planner_name == "lacam":
                    planner = make_planner(planner_name, time_limit_s=args.lacam_time_limit, rng=rng,
                                           refine_s=args.lacam_refine)
                elif planner_name == "lacam+pbs":
                    planner = make_planner(planner_name, time_limit_s=args.time_limit, rng=rng,
                                           lacam_time_limit_s=args.lacam_time_limit)
                else:
                    planner = make_planner(planner_name, time_limit_s=args.time_limit, rng=rng)
                cpu = time.process_time()   # the machine is shared: CPU time is the steadier figure
                result = run_windowed(agents, planner, window=10, horizon=5, max_timesteps=args.max_timesteps,
                                      deadlock=DeadlockDetector(patience_windows=2))
                cpu = time.process_time() - cpu
                violations = len(validate_paths(agents, result.paths, check_goals=result.completed))
                total_violations += violations
                methods = ",".join(f"{k}:{v}" for k, v in sorted(result.methods.items()))
                print(f"{name:<16} {count:>4} {planner_name:<10} {'yes' if result.completed else 'no':>6} "
                      f"{result.makespan:>8} {result.makespan / max(1, max(bounds)):>6.3f} {result.sum_of_costs:>7} "
                      f"{result.sum_of_costs / max(1, sum(bounds)):>6.3f} {result.first_visit_sum_of_costs:>13} "
                      f"{len(result.window_times_s):>7} {methods:<28} {violations:>4} {result.runtime_s:>7.2f} {cpu:>7.2f}",
                      flush=True)
    print(f"validator violations over all runs: {total_violations}")
    return 1 if total_violations else 0


if __name__ == "__main__":
    sys.exit(main())
