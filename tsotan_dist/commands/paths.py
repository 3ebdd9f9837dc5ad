"""``tsotan paths INSTANCE.json``: one windowed path-finding run (docs/paths.md)."""

from __future__ import annotations

import json

from ..cli import UserError
from ..paths import DeadlockDetector, make_planner, run_windowed
from ..paths.instance import InstanceError, parse_instance
from ..paths.registry import PLANNER_NAMES


def add_arguments(parser) -> None:
    parser.add_argument("instance", help="path-finding instance JSON (map rows, agents, window, horizon)")
    parser.add_argument("--planner", choices=PLANNER_NAMES, default="pbs", help="high-level search (default pbs)")
    parser.add_argument("--time-limit", type=float, default=None, metavar="S",
                        help="planning budget in seconds before falling back: per window for pbs, cbs and "
                             "lacam+pbs (default 1), per search for lacam (default 10)")
    parser.add_argument("--max-timesteps", type=int, default=10_000, help="stop after this many timesteps")
    parser.add_argument("--patience", type=int, default=2,
                        help="windows without progress before an agent is judged deadlocked (default 2)")


def run(args) -> int:
    if args.time_limit is not None and not args.time_limit > 0:
        raise UserError("--time-limit must be positive")
    if args.max_timesteps < 1 or args.patience < 1:
        raise UserError("--max-timesteps and --patience must be positive")
    try:
        with open(args.instance, encoding="utf-8") as handle:
            data = json.load(handle)
    except OSError as error:
        raise UserError(f"cannot read {args.instance}: {error.strerror}") from None
    except json.JSONDecodeError as error:
        raise UserError(f"{args.instance} is not valid JSON: {error.msg} (line {error.lineno})") from None
    try:
        instance = parse_instance(data)
    except InstanceError as error:
        raise UserError(f"{args.instance}: {error}") from None
    planner = make_planner(args.planner, **({} if args.time_limit is None else {"time_limit_s": args.time_limit}))
    result = run_windowed(instance.agents, planner, instance.window, instance.horizon,
                          max_timesteps=args.max_timesteps, deadlock=DeadlockDetector(args.patience))
    print(json.dumps({
        "paths": [[list(cell) for cell in path] for path in result.paths],
        "makespan": result.makespan,
        "sum_of_costs": result.sum_of_costs,
        "first_visit_makespan": result.first_visit_makespan,
        "first_visit_sum_of_costs": result.first_visit_sum_of_costs,
        "runtime_s": round(result.runtime_s, 6),
        "completed": result.completed,
        "deadlocked": list(result.deadlocked),
        "window_times_s": [round(s, 6) for s in result.window_times_s],
        "methods": result.methods,
    }))
    return 0 if result.completed else 1
