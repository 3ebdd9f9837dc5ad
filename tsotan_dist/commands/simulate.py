"""``tsotan simulate CONFIG``: the mission in one process, no Zenoh."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..cli import UserError
from ..config import METHODS, ConfigError, load_config
from ..runner import mission_result, progress_line
from ..simulator import simulate


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", help="mission config (TOML, see configs/)")
    parser.add_argument("--method", choices=METHODS, help="override [tsotan].method")
    parser.add_argument("--seed", type=int, help="mission seed (default: the config's `seed`, else 0)")
    parser.add_argument("--gamma", type=float, help="override [tsotan].gamma")
    parser.add_argument("--mu", type=float, help="override [tsotan].mu")
    parser.add_argument("--out", type=Path, help="write the result JSON here")
    parser.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


def summary_line(result: dict) -> str:
    statuses = [task["status"] for task in result["tasks"]]
    counts = result["reassignments"]
    state = "completed" if result["completed"] else f"STOPPED: {result['stopped_reason']}"
    makespan = "none (unfinished)" if result["makespan"] is None else result["makespan"]
    open_tasks = f", {statuses.count('unfinished')} unfinished" if "unfinished" in statuses else ""
    execution = result.get("execution", {})
    late = ""
    if execution.get("driver", "perfect") != "perfect":     # late robots: what it cost them
        late = (f", delays {sum(execution['delay_ticks'].values())} robot-ticks, waited on dependencies "
                f"{sum(execution['waited_ticks'].values())}")
    return (f"{result['method']}: makespan {makespan}, {statuses.count('completed')}/{len(statuses)} tasks done"
            f" ({statuses.count('rejected')} rejected{open_tasks}), runtime {result['runtime_s']:.3f} s"
            f" (initial {result['initial_runtime_s']:.3f} s), partial {counts['partial']}, complete {counts['complete']},"
            f" deadlocks {result['deadlocks']}{late} [{state}]")


def run(args: argparse.Namespace) -> int:
    try:
        spec = load_config(args.config).with_overrides(method=args.method, gamma=args.gamma, mu=args.mu)
    except ConfigError as error:
        raise UserError(str(error)) from None

    def show(progress: dict) -> None:
        print(progress_line(progress), file=sys.stderr)

    try:
        outcome = simulate(spec, args.seed, None if args.quiet else show)
    except ConfigError as error:
        raise UserError(str(error)) from None
    result = mission_result(outcome)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result) + "\n", encoding="utf-8")
    print(summary_line(result))
    if args.out:
        print(f"result written to {args.out}")
    return 0 if result["completed"] else 1
