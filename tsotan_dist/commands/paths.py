"""``tsotan paths INSTANCE.json``: one windowed path-finding run (docs/paths.md)."""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from ..cli import UserError
from ..paths import DeadlockDetector, make_planner, run_windowed
from ..paths.instance import InstanceError, parse_instance
from ..paths.registry import PLANNER_NAMES


def add_arguments(parser) -> None:
    parser.add_argument("instance", help="path-finding instance JSON (map rows, agents, window, horizon)")
    parser.add_argument("--planner", choices=PLANNER_NAMES, default="auto",
                        help="high-level search (default auto: pbs for a small sparse crowd, lacam otherwise; "
                             "see docs/paths.md)")
    parser.add_argument("--seed", type=int, default=0, help="random seed: the same instance and seed give the "
                                                            "same paths (lacam's budgets are counted in work)")
    parser.add_argument("--node-limit", type=int, default=None, metavar="N",
                        help="lacam: configurations per search before falling back on PIBT (default 2,000,000, "
                             "capped by memory)")
    parser.add_argument("--refine-trials", type=int, default=None, metavar="N",
                        help="lacam: neighbourhoods tried to improve a solution (default: none in the classic "
                             "model, whose first solutions follow guide paths; else half the agent count)")
    parser.add_argument("--time-limit", type=float, default=None, metavar="S",
                        help="wall-clock budget in seconds before falling back: per window for pbs, cbs and "
                             "lacam+pbs (default 1); for lacam only an outer cap per search (default 60)")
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
    if instance.motion == "rotate" and args.planner not in ("auto", "lacam"):
        raise UserError(f"--planner {args.planner} does not plan headings (motion \"rotate\") yet: use lacam or auto")
    if args.node_limit is not None and args.node_limit < 1:
        raise UserError("--node-limit must be positive")
    params = {"rng": np.random.default_rng(args.seed)}
    if args.time_limit is not None:
        params["time_limit_s"] = args.time_limit
    if args.refine_trials is not None and args.refine_trials < 0:
        raise UserError("--refine-trials must be >= 0")
    if args.planner in ("auto", "lacam"):
        if args.node_limit is not None:
            params["node_limit"] = args.node_limit
        if args.refine_trials is not None:
            params["refine_trials"] = args.refine_trials
    planner = make_planner(args.planner, **params)
    if hasattr(planner, "progress"):
        planner.progress = _Progress()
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
        **({"headings": result.headings} if result.headings is not None else {}),
    }))
    return 0 if result.completed else 1


class _Progress:
    """A line on stderr every few seconds of a long LaCAM search: work done and the best so far."""

    EVERY_S = 2.0

    def __init__(self) -> None:
        self.search = None
        self.began = self.last = 0.0

    def __call__(self, search) -> None:
        now = time.perf_counter()
        if search is not self.search:
            self.search, self.began, self.last = search, now, now
        if now - self.last >= self.EVERY_S:
            self.last = now
            print(f"lacam: {search.configurations:,} configurations, {search.iterations:,} iterations, "
                  f"best {search.best_off_goal} of {search.n} agents off their goals, {now - self.began:.0f} s",
                  file=sys.stderr, flush=True)
