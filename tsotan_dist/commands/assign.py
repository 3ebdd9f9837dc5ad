"""``tsotan assign INSTANCE.json``: one task-assignment solve, answer JSON on stdout (docs/assignment.md)."""

from __future__ import annotations

import argparse
import json
import math

from ..cli import UserError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("instance", metavar="INSTANCE.json",
                        help='{"costs": [robot (M+1)x(M+1) matrices], "previous": [[tasks], ...] (optional)}')
    parser.add_argument("--mu", type=float, default=1.0, help="suboptimality bound μ >= 1 (default 1: exact)")
    parser.add_argument("--method", choices=("optimal", "greedy"), default="optimal",
                        help="optimal: Algorithm 1, makespan within --mu of the optimum; greedy: each task appended "
                             "to the robot that then finishes first, no bound (default optimal)")
    parser.add_argument("--time-limit", type=float, default=10.0, metavar="S", help="seconds (default 10)")


def load_instance(path: str):
    """(problem, previous or None) from an instance file; UserError with one line on any defect."""
    from ..assignment import AssignmentProblem, check_previous
    try:
        with open(path, encoding="utf-8") as handle:
            data = json.load(handle)
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise UserError(f"{path}: cannot read ({error})") from None
    except json.JSONDecodeError as error:
        raise UserError(f"{path}: invalid JSON ({error.msg} at line {error.lineno})") from None
    if not isinstance(data, dict) or "costs" not in data:
        raise UserError(f'{path}: an instance is an object with a "costs" list')
    costs = data["costs"]
    if not isinstance(costs, list) or not costs:
        raise UserError(f'{path}: "costs" must be a non-empty list of matrices, one per robot')
    for i, matrix in enumerate(costs):
        if not isinstance(matrix, list) or not matrix:
            raise UserError(f"{path}: costs[{i}] must be a non-empty list of rows")
        for row in matrix:
            if not isinstance(row, list) or any(not _is_cost(v) for v in row):
                raise UserError(f"{path}: costs[{i}] must hold rows of numbers (null or \"inf\": impossible)")
    try:
        problem = AssignmentProblem.from_lists([[[_cost(v) for v in row] for row in m] for m in costs])
    except ValueError as error:
        raise UserError(f"{path}: {error}") from None
    previous = data.get("previous")
    if previous is None:
        return problem, None
    if not isinstance(previous, list) or any(not isinstance(r, list) for r in previous):
        raise UserError(f'{path}: "previous" must be a list of task lists, one per robot')
    try:
        return problem, check_previous(problem, previous)
    except ValueError as error:
        raise UserError(f"{path}: {error}") from None


def _is_cost(value) -> bool:
    return value is None or value == "inf" or (isinstance(value, (int, float)) and not isinstance(value, bool))


def _cost(value) -> float:
    return math.inf if value is None or value == "inf" else float(value)


def run(args: argparse.Namespace) -> int:
    from ..assignment import greedy_assign, partial_assign, solve
    if not (math.isfinite(args.mu) and args.mu >= 1.0):
        raise UserError(f"--mu must be >= 1, got {args.mu}")
    if not (math.isfinite(args.time_limit) and args.time_limit > 0):
        raise UserError(f"--time-limit must be > 0, got {args.time_limit}")
    problem, previous = load_instance(args.instance)
    try:
        if args.method == "greedy":
            result = greedy_assign(problem, previous)
        elif previous is not None and any(previous):
            result = partial_assign(problem, previous, mu=args.mu, time_limit_s=args.time_limit)
        else:
            result = solve(problem, mu=args.mu, time_limit_s=args.time_limit)
    except ValueError as error:
        raise UserError(f"{args.instance}: {error}") from None
    print(result.to_json())
    return 0
