"""The scale ladder of issue 21: the same mission grown at constant density, simulated (launch: not yet).

Each size N runs ``tsotan simulate``'s mission in a fresh subprocess: a warehouse map scaled from
632×380 at 1,000 robots (≈ 150 free cells per robot), N robots, 2 initial and 4 queued tasks per robot
released with p = 1, μ = 1.05. It prints, per size and per code (this checkout, and ``--baseline DIR``
side by side, interleaved): set-up (``build_mission``), computation (the policy's runtime, initial
assignment included), per robot-timestep cost, the initial and the largest decision, peak memory
(the subprocess's max RSS), makespan, and J/Ω₀ of the initial assignment. A size that fails (e.g.
MemoryError) is a row saying so.

    python scripts/bench_scale.py --sizes 100 500
    python scripts/bench_scale.py --sizes 500 --baseline /tmp/main
    python scripts/bench_scale.py --first-round --sizes 100 500 1000 --baseline /tmp/main
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time


def mission_config(robots: int) -> dict:
    factor = math.sqrt(robots / 1000)
    return {"seed": 1,
            "map": {"generator": "warehouse", "width": max(20, round(632 * factor)),
                    "height": max(12, round(380 * factor)), "seed": 1},
            "robots": {"count": robots},
            "tasks": {"initial": 2 * robots, "queued": 4 * robots, "probability": 1.0},
            "tsotan": {"mu": 1.05}}


def worker(robots: int) -> dict:
    from tsotan_dist.config import spec_from_dict
    from tsotan_dist.mission import build_mission
    from tsotan_dist.runner import mission_result
    from tsotan_dist.simulator import simulate
    spec = spec_from_dict(mission_config(robots))
    began = time.perf_counter()
    build_mission(spec)
    setup_s = time.perf_counter() - began
    result = mission_result(simulate(spec))
    decisions = [b for b in result["bounds"] if "runtime_s" in b]
    initial = next((b for b in result["bounds"] if b.get("decision") == "initial"), None)
    computation = result["runtime_s"] + result["initial_runtime_s"]
    timesteps = max(1, max(len(r["path"]) for r in result["robots"]) - 1)
    return {"robots": robots, "setup_s": setup_s, "computation_s": computation,
            "per_robot_timestep_us": 1e6 * computation / (robots * timesteps),
            "initial_s": result["initial_runtime_s"],
            "largest_decision_s": max((b["runtime_s"] for b in decisions), default=0.0),
            "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "makespan": result["makespan"], "completed": result["completed"],
            "j_over_omega": (initial["assignment_makespan"] / initial["omega"]) if initial and initial["omega"] else None}


def first_round_worker(robots: int) -> dict:
    """Set-up and the mission's first cost round only (fields, every robot's matrix, the assignment problem
    and its reach and ω bounds): the memory and time of costs at a size too big for a whole run."""
    from tsotan_dist import fields
    from tsotan_dist.assignment import AssignmentProblem, omega_bound, reach_bound
    from tsotan_dist.config import spec_from_dict
    from tsotan_dist.cost_source import CostRequest, LocalCostSource, RouteStart
    from tsotan_dist.graphs import RobotGraph
    from tsotan_dist.mission import build_mission
    began = time.perf_counter()
    setup = build_mission(spec_from_dict(mission_config(robots)))
    setup_s = time.perf_counter() - began
    fields.set_budget(setup.params.field_cache_mib)
    graphs = {robot.id: RobotGraph.for_robot(setup.grid, robot) for robot in setup.robots}
    tasks = tuple(release.cell for release in setup.releases if release.release <= 0)
    request = CostRequest(1, tasks, {robot.id: RouteStart(robot.start) for robot in setup.robots})
    began = time.perf_counter()
    matrices = LocalCostSource(graphs).gather(request)
    problem = AssignmentProblem(tuple(matrices[robot.id] for robot in setup.robots))
    costs_s = time.perf_counter() - began
    began = time.perf_counter()
    reach_bound(problem), omega_bound(problem)
    return {"robots": robots, "tasks": len(tasks), "setup_s": setup_s, "costs_s": costs_s,
            "bounds_s": time.perf_counter() - began,
            "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def run_one(root: str, robots: int, first_round: bool = False) -> dict:
    env = dict(os.environ, PYTHONPATH=root)
    done = subprocess.run([sys.executable, os.path.abspath(__file__), "--worker", str(robots)]
                          + (["--first-round"] if first_round else []), env=env, capture_output=True, text=True)
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["exit code %d" % done.returncode])[-1]
        return {"robots": robots, "failed": last[:200]}
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", nargs="+", type=int, default=[100, 200, 500, 1000])
    parser.add_argument("--baseline", help="a checkout of other code, run side by side")
    parser.add_argument("--first-round", action="store_true",
                        help="only set-up and the first cost round (memory and time of costs), not the mission")
    parser.add_argument("--worker", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--launch", nargs=argparse.REMAINDER,
                        help="the launch rows instead (scripts/bench_scale_launch.py; the options after it are its own)")
    args = parser.parse_args(argv)
    if args.launch is not None:
        from bench_scale_launch import main as launch_main
        return launch_main(["--sizes", *map(str, args.sizes), *args.launch])
    if args.worker is not None:
        print(json.dumps((first_round_worker if args.first_round else worker)(args.worker)))
        return 0
    codes = {"this": os.path.dirname(os.path.dirname(os.path.abspath(__file__)))}
    if args.baseline:
        codes = {"baseline": os.path.abspath(args.baseline), **codes}
    if args.first_round:
        return first_round_table(codes, args.sizes)
    print("| robots | code | set-up s | computation s | µs per robot-timestep | initial s | largest decision s "
          "| peak MiB | makespan | J/Ω₀ initial |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for robots in args.sizes:
        for name, root in codes.items():
            row = run_one(root, robots)
            if "failed" in row:
                print(f"| {robots} | {name} | failed: {row['failed']} |||||||", flush=True)
                continue
            ratio = f"{row['j_over_omega']:.2f}" if row["j_over_omega"] else "–"
            print(f"| {robots} | {name} | {row['setup_s']:.2f} | {row['computation_s']:.1f} "
                  f"| {row['per_robot_timestep_us']:.0f} | {row['initial_s']:.2f} | {row['largest_decision_s']:.2f} "
                  f"| {row['peak_mib']:.0f} | {row['makespan']}{'' if row['completed'] else ' (not completed)'} "
                  f"| {ratio} |", flush=True)
    print(f"\nLoad average at the end (1, 5, 15 min): {', '.join(f'{v:.1f}' for v in os.getloadavg())} "
          f"on {os.cpu_count()} cores.")
    return 0


def first_round_table(codes: dict, sizes: list[int]) -> int:
    print("| robots | tasks | code | set-up s | first cost round s | reach and ω bounds s | peak MiB |")
    print("|---|---|---|---|---|---|---|")
    for robots in sizes:
        for name, root in codes.items():
            row = run_one(root, robots, first_round=True)
            if "failed" in row:
                print(f"| {robots} | | {name} | failed: {row['failed']} ||||", flush=True)
                continue
            print(f"| {robots} | {row['tasks']} | {name} | {row['setup_s']:.2f} | {row['costs_s']:.2f} "
                  f"| {row['bounds_s']:.2f} | {row['peak_mib']:.0f} |", flush=True)
    print(f"\nLoad average at the end (1, 5, 15 min): {', '.join(f'{v:.1f}' for v in os.getloadavg())} "
          f"on {os.cpu_count()} cores.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
