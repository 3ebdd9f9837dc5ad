"""``tsotan assign INSTANCE.json``: one task-assignment solve, answer JSON on stdout (docs/assignment.md).

``--time-limit S`` is the command's whole budget, from the process's start to
its answer: reading and checking the instance (100 robots × 400 tasks is 16
million numbers, read through numpy when the file holds nothing numpy would
read differently) comes out of it, and the solve gets what is left.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import time

# Kept back from the solve's share of the budget for writing the answer.
_ANSWER_RESERVE_S = 0.05
# The least a solve is given, even when reading the instance used up the budget (greedy and a glance).
_MIN_SOLVE_S = 0.01

from ..cli import UserError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("instance", metavar="INSTANCE.json",
                        help='{"costs": [robot (M+1)x(M+1) matrices], "previous": [[tasks], ...] (optional)}')
    parser.add_argument("--mu", type=float, default=1.0, help="suboptimality bound μ >= 1 (default 1: exact)")
    parser.add_argument("--method", choices=("optimal", "greedy"), default="optimal",
                        help="optimal: Algorithm 1, makespan within --mu of the optimum; greedy: each task appended "
                             "to the robot that then finishes first, no bound (default optimal)")
    parser.add_argument("--time-limit", type=float, default=10.0, metavar="S",
                        help="seconds for the whole command, reading the instance included (default 10)")


def load_instance(path: str):
    """(problem, previous or None) from an instance file; UserError with one line on any defect."""
    from ..assignment import AssignmentProblem, check_previous
    try:
        with open(path, encoding="utf-8") as handle:
            text = handle.read()
        data = json.loads(text)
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
    fast = _fast_matrices(text, costs)
    if fast is not None:
        try:
            problem = AssignmentProblem(tuple(fast))
        except ValueError as error:
            raise UserError(f"{path}: {error}") from None
    else:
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


# JSON literals numpy would take for numbers although they are not costs here (true, false) or read
# differently (NaN, Infinity), and strings other than the instance's own keys and "inf".
_NOT_PLAIN = ("true", "false", "NaN", "Infinity")
_STRING = re.compile(r'"([^"\\]*)"')
_PLAIN_STRINGS = {"costs", "previous", "inf"}


def _fast_matrices(text: str, costs: list):
    """Every robot's matrix through numpy (None and "inf": inf), or None when the file holds anything the
    item-by-item check must look at (it then gives the exact one-line error)."""
    import numpy as np
    if any(word in text for word in _NOT_PLAIN) or not set(_STRING.findall(text)) <= _PLAIN_STRINGS:
        return None
    matrices = []
    for matrix in costs:
        if not isinstance(matrix, list) or not matrix:
            return None
        try:
            array = np.array(matrix, dtype=float)
        except (TypeError, ValueError):   # ragged rows, nested lists, ...
            return None
        if array.ndim != 2:
            return None
        array[np.isnan(array)] = math.inf     # null
        if not (array >= 0).all():
            return None
        matrices.append(array)
    return matrices


def _since_process_start() -> float:
    """Seconds since this process started (Linux: from /proc; elsewhere 0, i.e. from when it is asked)."""
    try:
        with open("/proc/self/stat", encoding="ascii") as stat, open("/proc/uptime", encoding="ascii") as up:
            started = int(stat.read().rsplit(")", 1)[1].split()[19]) / os.sysconf("SC_CLK_TCK")
            return max(0.0, float(up.read().split()[0]) - started)
    except (OSError, ValueError, IndexError):
        return 0.0


def _is_cost(value) -> bool:
    return value is None or value == "inf" or (isinstance(value, (int, float)) and not isinstance(value, bool))


def _cost(value) -> float:
    return math.inf if value is None or value == "inf" else float(value)


def run(args: argparse.Namespace) -> int:
    began = time.perf_counter() - _since_process_start()   # the budget runs from the process's start
    from ..assignment import greedy_assign, partial_assign, solve
    if not (math.isfinite(args.mu) and args.mu >= 1.0):
        raise UserError(f"--mu must be >= 1, got {args.mu}")
    if not (math.isfinite(args.time_limit) and args.time_limit > 0):
        raise UserError(f"--time-limit must be > 0, got {args.time_limit}")
    problem, previous = load_instance(args.instance)
    left = max(_MIN_SOLVE_S, args.time_limit - (time.perf_counter() - began) - _ANSWER_RESERVE_S)
    try:
        if args.method == "greedy":
            result = greedy_assign(problem, previous)
        elif previous is not None and any(previous):
            result = partial_assign(problem, previous, mu=args.mu, time_limit_s=left)
        else:
            result = solve(problem, mu=args.mu, time_limit_s=left)
    except ValueError as error:
        raise UserError(f"{args.instance}: {error}") from None
    print(result.to_json())
    return 0
