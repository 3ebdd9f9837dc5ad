"""A dense TSOTAN mission in the simulator, with what the path planner did.

Prints the makespan, tasks completed, deadlocks reported per 1,000 robot-timesteps, the number
of windows each planning method produced (no method plans a window by making everybody wait),
the independent validator's violations over the executed paths, and wall and CPU seconds.

    python scripts/bench_crowd_mission.py configs/crowd-warehouse-150.toml --planners pbs pibt lacam+pbs
"""

from __future__ import annotations

import argparse
import sys
import time

from tsotan_dist.config import load_config
from tsotan_dist.result_validation import executed_path_violations
from tsotan_dist.runner import mission_result
from tsotan_dist.simulator import simulate


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("config")
    parser.add_argument("--planners", nargs="+", default=["pbs", "lacam+pbs"])
    parser.add_argument("--seed", type=int, default=None)
    args = parser.parse_args(argv)
    total_violations = 0
    for planner in args.planners:
        spec = load_config(args.config).with_overrides(planner=planner)
        began, cpu = time.perf_counter(), time.process_time()
        outcome = simulate(spec, args.seed)
        result = mission_result(outcome)
        wall, cpu = time.perf_counter() - began, time.process_time() - cpu
        violations = len(executed_path_violations(result))
        total_violations += violations
        robots = len(result["robots"])
        done = sum(task["status"] == "completed" for task in result["tasks"])
        per_thousand = 1000 * result["deadlocks"] / max(1, robots * outcome.end_t)
        print(f"{planner:<10} robots {robots} makespan {result['makespan']} tasks {done}/{len(result['tasks'])} "
              f"deadlocks {result['deadlocks']} ({per_thousand:.3f} per 1,000 robot-timesteps) "
              f"windows {dict(outcome.policy.planner.counts)} violations {violations} wall {wall:.1f} s "
              f"cpu {cpu:.1f} s", flush=True)
    return 1 if total_violations else 0


if __name__ == "__main__":
    sys.exit(main())
