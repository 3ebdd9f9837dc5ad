"""A dense TSOTAN mission in the simulator, with what the path planner did.

Prints the makespan, tasks completed, deadlocks reported per 1,000 robot-timesteps and the number
of windows each planning method produced (no method plans a window by making everybody wait).

    python scripts/bench_crowd_mission.py configs/crowd-office-150.toml --planners pbs lacam+pbs
"""

from __future__ import annotations

import argparse
import sys
import time

from tsotan_dist.config import load_config
from tsotan_dist.runner import mission_result
from tsotan_dist.simulator import simulate


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("config")
    parser.add_argument("--planners", nargs="+", default=["pbs", "lacam+pbs"])
    parser.add_argument("--seed", type=int, default=None)
    args = parser.parse_args(argv)
    for planner in args.planners:
        spec = load_config(args.config).with_overrides(planner=planner)
        began = time.perf_counter()
        outcome = simulate(spec, args.seed)
        result = mission_result(outcome)
        robots = len(result["robots"])
        done = sum(task["status"] == "completed" for task in result["tasks"])
        per_thousand = 1000 * result["deadlocks"] / max(1, robots * outcome.end_t)
        print(f"{planner:<10} robots {robots} makespan {result['makespan']} tasks {done}/{len(result['tasks'])} "
              f"deadlocks {result['deadlocks']} ({per_thousand:.3f} per 1,000 robot-timesteps) "
              f"windows {dict(outcome.policy.planner.counts)} wall {time.perf_counter() - began:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
