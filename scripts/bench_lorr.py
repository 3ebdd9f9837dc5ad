"""Benchmark of the LoRR adapter on the 2024 main-round instances: every method side by side in one run.

For each instance and method it runs ``tsotan lorr`` in its own process (so peak memory is that run's),
replays the output with ``tsotan lorr-check`` (errors, recount against numTaskFinished) and prints one
markdown row: tasks finished, % of the best-known, ratio to greedy's in the same run, decision time per
timestep p50/p99/max, late steps (decisions over budget) and timed-out steps, peak RSS, wall time.

    python scripts/bench_lorr.py                                   # RANDOM-01, greedy minsum tsotan
    python scripts/bench_lorr.py --instances RANDOM-01 RANDOM-02 --methods greedy minsum
    python scripts/bench_lorr.py --tasks 600 --methods minsum tsotan     # makespan mode: makespan, Omega_0, ratio
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

LORR = Path(__file__).resolve().parents[1].parent / "shared" / "benchmarks" / "lorr-2024"   # ../shared beside the checkout
DOMAINS = {"RANDOM": "random.domain", "CITY": "city.domain", "GAME": "game.domain",
           "WAREHOUSE": "warehouse.domain", "SORTATION": "warehouse.domain"}


def problem_path(name: str) -> Path:
    return LORR / DOMAINS[name.split("-")[0]] / f"{name}.json"


def tsotan(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tsotan_dist", *args], capture_output=True, text=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--instances", nargs="+", default=["RANDOM-01"])
    parser.add_argument("--methods", nargs="+", default=["greedy", "minsum", "tsotan"])
    parser.add_argument("--steps", type=int, default=None, help="override T (default: simulation_time.json)")
    parser.add_argument("--step-budget-ms", default="1000")
    parser.add_argument("--seed", default="0")
    parser.add_argument("--guidance", default="highway", help="the planner's guidance (highway or none)")
    parser.add_argument("--tasks", type=int, default=None, help="makespan mode: the first N tasks")
    parser.add_argument("--reveal", action="store_true", help="makespan mode: revealed LoRR's way")
    args = parser.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}",
          flush=True)
    if args.tasks is not None:
        return makespan_table(args)
    print("| instance | robots | T | method | tasks finished | % of best-known | × greedy | step ms p50 / p99 / max "
          "| late steps | timed-out steps | lorr-check errors | recount = claimed | peak MiB | wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|", flush=True)
    with tempfile.TemporaryDirectory(prefix="bench-lorr-") as folder:
        for name in args.instances:
            path = problem_path(name)
            greedy = None
            for method in args.methods:
                out = Path(folder) / f"{name}-{method}.json"
                extra = ["--steps", str(args.steps)] if args.steps else []
                run = tsotan("lorr", str(path), "--method", method, "--step-budget-ms", args.step_budget_ms,
                             "--seed", args.seed, "--guidance", args.guidance, "--quiet", "--out", str(out), *extra)
                if run.returncode != 0:
                    print(f"| {name} | | | {method} | failed: {run.stderr.strip()} |", flush=True)
                    continue
                s = json.loads(run.stdout)
                check = json.loads(tsotan("lorr-check", str(path), str(out), "--json").stdout)
                if method == "greedy":
                    greedy = s["tasks_finished"]
                ratio = f"{s['tasks_finished'] / greedy:.2f}" if greedy else "–"
                best = f"{s['percent_of_best_known']:.1f}" if s["percent_of_best_known"] is not None else "–"
                print(f"| {name} | {s['robots']} | {s['steps']} | {method} | {s['tasks_finished']} | {best} | {ratio} "
                      f"| {s['step_ms_p50']:.1f} / {s['step_ms_p99']:.1f} / {s['step_ms_max']:.1f} "
                      f"| {s['late_steps']} | {s['timed_out_steps']} | {check['errors']} "
                      f"| {'yes' if check['recount'] == check['claimed'] else 'NO'} | {s['peak_rss_mib']:.0f} "
                      f"| {s['wall_s']:.1f} |", flush=True)
    print(f"load average at end: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    return 0


def makespan_table(args) -> int:
    """Makespan mode: per instance and method, the makespan of the first N tasks beside Omega_0."""
    print("| instance | robots | tasks | reveal | method | all done | makespan | Omega_0 | makespan / Omega_0 "
          "| step ms p99 | late steps | lorr-check errors | recount | wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|", flush=True)
    mode = ["--tasks", str(args.tasks)] + (["--reveal"] if args.reveal else [])
    with tempfile.TemporaryDirectory(prefix="bench-lorr-") as folder:
        for name in args.instances:
            path = problem_path(name)
            for method in args.methods:
                out = Path(folder) / f"{name}-{method}.json"
                extra = ["--steps", str(args.steps)] if args.steps else []
                run = tsotan("lorr", str(path), "--method", method, "--step-budget-ms", args.step_budget_ms,
                             "--seed", args.seed, "--guidance", args.guidance, "--quiet", "--out", str(out),
                             *mode, *extra)
                if run.returncode != 0:
                    print(f"| {name} | | {args.tasks} | | {method} | failed: {run.stderr.strip()} |", flush=True)
                    continue
                s = json.loads(run.stdout)
                check = json.loads(tsotan("lorr-check", str(path), str(out), "--json", *mode).stdout)
                ratio = f"{s['makespan_over_omega_0']:.2f}" if s["makespan_over_omega_0"] is not None else "–"
                print(f"| {name} | {s['robots']} | {args.tasks} | {'yes' if args.reveal else 'no'} | {method} "
                      f"| {'yes' if s['all_done'] else 'NO'} | {s['makespan'] if s['makespan'] is not None else '–'} "
                      f"| {s['omega_0']:g} | {ratio} | {s['step_ms_p99']:.1f} | {s['late_steps']} | {check['errors']} "
                      f"| {check['recount']} | {s['wall_s']:.1f} |", flush=True)
    print(f"load average at end: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
