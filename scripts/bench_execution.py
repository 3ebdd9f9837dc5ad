"""Robots that are late: delayed missions with and without the action dependency graph.

For each mission and delay probability (delays of 1-5 ticks, LoRR 2026 style), the same seed is
simulated without delays, with delays executed by the plans' order of passage (the default), and
with delays executed by the clock (`dependency_graph = false`). Prints collisions in the executed
trajectories (the independent continuous swept-disc checker), tasks done, deadlocks, makespan and
throughput against no delays, delay and dependency-wait ticks, and the collisions without
dependencies. `--launch` then launches configs/delays-launch-20.toml over Zenoh and compares it with
`simulate` of the same seed.

    python scripts/bench_execution.py                      # every mission
    python scripts/bench_execution.py --missions paper-office --probabilities 0.05
    python scripts/bench_execution.py --missions --launch  # only the launched check
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tsotan_dist.config import ExecutionConfig, load_config, spec_from_dict
from tsotan_dist.result_validation import executed_path_violations
from tsotan_dist.runner import mission_result
from tsotan_dist.simulator import simulate

REPO = Path(__file__).resolve().parent.parent

# A small dense mission, to show what late robots do where robots do meet: 24 robots on a 16x16 map.
DENSE = {"seed": 0, "map": {"generator": "random", "width": 16, "height": 16, "obstacle_density": 0.1, "seed": 2},
         "robots": {"count": 24}, "tasks": {"initial": 24, "queued": 120, "probability": 1.0},
         "mission": {"name": "dense-16-24"}}


def missions() -> dict:
    warehouse = load_config(REPO / "configs/crowd-warehouse-150.toml")
    return {
        "paper-office": lambda: load_config(REPO / "configs/paper-office.toml"),
        "paper-random": lambda: load_config(REPO / "configs/paper-random.toml"),
        "paper-forest": lambda: load_config(REPO / "configs/paper-forest.toml"),
        # 50 robots x 300 tasks (50 at the start, 250 released one a timestep) on the crowd's warehouse.
        "warehouse-50x300": lambda: dataclasses.replace(
            warehouse, robots=dataclasses.replace(warehouse.robots, count=50),
            tasks=dataclasses.replace(warehouse.tasks, initial=50, queued=250),
            mission=dataclasses.replace(warehouse.mission, name="warehouse-50x300")),
        "crowd-warehouse-150": lambda: warehouse,
        "dense-16-24": lambda: spec_from_dict(DENSE),
    }


def run(spec, execution: ExecutionConfig) -> dict:
    began = time.perf_counter()
    result = mission_result(simulate(dataclasses.replace(spec, execution=execution)))
    violations = executed_path_violations(result)
    done = sum(task["status"] == "completed" for task in result["tasks"])
    return {"makespan": result["makespan"], "done": done, "tasks": len(result["tasks"]),
            "completed": result["completed"], "deadlocks": result["deadlocks"],
            "collisions": sum(v.kind == "collision" for v in violations),
            "other_violations": sum(v.kind != "collision" for v in violations),
            "delay_ticks": sum(result["execution"]["delay_ticks"].values()),
            "waited_ticks": sum(result["execution"]["waited_ticks"].values()),
            "wall_s": time.perf_counter() - began}


def pct(value: float, base: float) -> str:
    return f"{100 * (value - base) / base:+.1f} %" if base else "n/a"


def simulated(names, probabilities) -> int:
    bad = 0
    print("| mission | p | collisions | tasks done | deadlocks | makespan (no delays) | makespan Δ | throughput Δ "
          "| delay ticks | waited ticks | collisions without dependencies | wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    table = missions()
    for name in names:
        spec = table[name]()
        base = run(spec, ExecutionConfig())
        print(f"| {name} | 0 | {base['collisions']} | {base['done']}/{base['tasks']} | {base['deadlocks']} | "
              f"{base['makespan']} | | | 0 | 0 | | {base['wall_s']:.1f} |", flush=True)
        for p in probabilities:
            delayed = ExecutionConfig(driver="delayed", delay_probability=p, delay_ticks=(1, 5))
            ordered = run(spec, delayed)
            clocked = run(spec, dataclasses.replace(delayed, dependency_graph=False))
            thr, thr_base = ordered["done"] / max(ordered["makespan"], 1), base["done"] / max(base["makespan"], 1)
            print(f"| {name} | {p:g} | {ordered['collisions']} | {ordered['done']}/{ordered['tasks']} | "
                  f"{ordered['deadlocks']} | {ordered['makespan']} ({base['makespan']}) | "
                  f"{pct(ordered['makespan'], base['makespan'])} | {pct(thr, thr_base)} | {ordered['delay_ticks']} | "
                  f"{ordered['waited_ticks']} | {clocked['collisions']} | {ordered['wall_s']:.1f} |", flush=True)
            bad += ordered["collisions"] + ordered["other_violations"] + (not ordered["completed"])
    return bad


def launched(config: Path) -> int:
    """Launch `config` over Zenoh (loopback unix socket), then simulate it; compare."""
    simulated_result = mission_result(simulate(load_config(config)))
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "launched.json"
        mission = f"bench-exec-{os.getpid()}"
        command = [sys.executable, "-m", "tsotan_dist", "launch", str(config), "--listen",
                   f"unixsock-stream/{folder}/hub.sock", "--mission", mission, "--out", str(out)]
        began = time.perf_counter()
        done = subprocess.run(command, capture_output=True, text=True, timeout=1800)
        wall = time.perf_counter() - began
        if done.returncode != 0:
            print(f"launch failed ({done.returncode}): {done.stderr.strip().splitlines()[-1:]}")
            return 1
        result = json.loads(out.read_text())
    violations = executed_path_violations(result)
    clock = result["clock"]
    spread = abs(result["makespan"] - simulated_result["makespan"]) / simulated_result["makespan"]
    print(f"launched {config.name}: makespan {result['makespan']} (simulate {simulated_result['makespan']}, "
          f"{100 * spread:.1f} % apart), tasks {sum(t['status'] == 'completed' for t in result['tasks'])}/"
          f"{len(result['tasks'])}, collisions {sum(v.kind == 'collision' for v in violations)}, "
          f"other violations {sum(v.kind != 'collision' for v in violations)}, late ticks {clock['late_ticks']} "
          f"(strayed robots {clock.get('late_ticks_strayed', 0)}, waiting on the coordinator "
          f"{clock['late_ticks'] - clock.get('late_ticks_strayed', 0)}), max tick lateness "
          f"{clock['max_tick_lateness_s']:.3f} s, delay ticks {sum(result['execution']['delay_ticks'].values())} "
          f"(simulate {sum(simulated_result['execution']['delay_ticks'].values())}), waited ticks "
          f"{sum(result['execution']['waited_ticks'].values())}, wall {wall:.0f} s")
    return int(bool(violations) or spread > 0.05)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--missions", nargs="*", default=list(missions()), choices=list(missions()))
    parser.add_argument("--probabilities", nargs="+", type=float, default=[0.01, 0.05, 0.1])
    parser.add_argument("--launch", action="store_true", help="also launch configs/delays-launch-20.toml")
    args = parser.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}, "
          f"{os.cpu_count()} cores", flush=True)
    bad = simulated(args.missions, args.probabilities) if args.missions else 0
    if args.launch:
        bad += launched(REPO / "configs/delays-launch-20.toml")
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
