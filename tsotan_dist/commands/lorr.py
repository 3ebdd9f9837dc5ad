"""``tsotan lorr PROBLEM.json``: run a LoRR 2024 instance by its rules and write the Start-Kit output file."""

from __future__ import annotations

import json
import sys

from ..cli import UserError
from ..lorr.best_known import BEST_KNOWN
from ..lorr.output import to_json
from ..lorr.problem import LorrError, load_problem, makespan_problem
from ..lorr.run import GUIDANCES, METHODS, LorrRun, LorrSettings, run_lorr

MAKESPAN_CAP = 100_000          # makespan mode without --steps: the most timesteps run


def add_arguments(parser) -> None:
    parser.add_argument("problem", help="LoRR problem JSON (its map, agents and tasks files beside it)")
    parser.add_argument("--steps", type=int, default=None, metavar="T",
                        help="timesteps to run (default: the problem's entry in a simulation_time.json "
                             "beside its folder)")
    parser.add_argument("--step-budget-ms", type=float, default=1000.0, metavar="MS",
                        help="wall-clock budget of one decision; each whole budget a decision overruns is a "
                             "timed-out step where every robot waits (default 1000, LoRR's)")
    parser.add_argument("--method", choices=METHODS, default="minsum",
                        help="task scheduler: greedy (the Start-Kit default scheduler's rule), minsum (all "
                             "robots without an opened task matched to the unopened tasks at least total cost, "
                             "each timestep) or tsotan (the project's min-makespan assignment solve on an errand "
                             "cost matrix); default minsum")
    parser.add_argument("--guidance", choices=GUIDANCES, default="highway",
                        help="what the planner steers by: highway (every row and column a one-way lane, moves "
                             "against it dearer; default) or none (fewest actions)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the planner's tie-breaking (default 0)")
    parser.add_argument("--out", default=None, metavar="OUTPUT.json", help="write the Start-Kit output file here")
    parser.add_argument("--result", default=None, metavar="RESULT.json",
                        help="also write the project's own result (tsotan.result/1), viewable in tsotan view")
    parser.add_argument("--tasks", type=int, default=None, metavar="N",
                        help="makespan mode: only the first N tasks, all known at t = 0 (or revealed LoRR's way "
                             "with --reveal); runs until the last is done (--steps caps it, default 100000) and "
                             "reports the makespan beside TSOTAN's proven lower bound Omega_0")
    parser.add_argument("--reveal", action="store_true",
                        help="with --tasks: reveal the tasks LoRR's way (the pool kept at its size)")
    parser.add_argument("--quiet", action="store_true", help="no live progress on stderr")


def _line(run: LorrRun, steps: int, best: int | None) -> str:
    world = run.world
    share = f" ({100 * world.log.finished / best:.1f}% of best-known {best})" if best else ""
    return (f"t={world.t}/{steps} tasks finished {world.log.finished}{share}, step p50 {run.percentile_ms(50):.1f} ms "
            f"p99 {run.percentile_ms(99):.1f} ms max {run.percentile_ms(100):.1f} ms, late steps {run.late_steps}")


def run(args) -> int:
    try:
        problem = load_problem(args.problem)
    except LorrError as error:
        raise UserError(str(error)) from None
    if args.reveal and args.tasks is None:
        raise UserError("--reveal needs --tasks N (the makespan mode)")
    if args.tasks is not None:
        try:
            problem = makespan_problem(problem, args.tasks, args.reveal)
        except LorrError as error:
            raise UserError(str(error)) from None
    steps = args.steps if args.steps is not None else (MAKESPAN_CAP if args.tasks is not None else problem.horizon)
    if steps is None:
        raise UserError(f"{args.problem}: no simulation_time.json entry for {problem.name}; give --steps")
    try:
        settings = LorrSettings(steps=steps, step_budget_ms=args.step_budget_ms, method=args.method, seed=args.seed,
                               guidance=args.guidance)
    except ValueError as error:
        raise UserError(str(error)) from None
    best = BEST_KNOWN.get(problem.name) if args.tasks is None else None     # makespan mode: no such table
    progress = None if args.quiet else (lambda r: print(_line(r, steps, best), file=sys.stderr, flush=True))
    result = run_lorr(problem, settings, progress=progress)
    world = result.world
    if progress is not None:
        progress(result)                                  # the last line: the run's end
    if args.out:
        try:
            with open(args.out, "w", encoding="utf-8") as handle:
                json.dump(to_json(problem, world.log), handle)
        except OSError as error:
            raise UserError(f"cannot write {args.out}: {error.strerror}") from None
    if args.result:
        from ..lorr.result import to_result
        try:
            with open(args.result, "w", encoding="utf-8") as handle:
                json.dump(to_result(problem, result, settings.method, settings.seed, settings.step_budget_ms), handle)
        except OSError as error:
            raise UserError(f"cannot write {args.result}: {error.strerror}") from None
    summary = {
        "problem": problem.name, "method": settings.method, "guidance": settings.guidance, "steps": world.t, "robots": problem.team_size,
        "tasks_finished": world.log.finished, "best_known": best,
        "percent_of_best_known": round(100 * world.log.finished / best, 2) if best else None,
        "step_ms_p50": round(result.percentile_ms(50), 2), "step_ms_p99": round(result.percentile_ms(99), 2),
        "step_ms_max": round(result.percentile_ms(100), 2), "late_steps": result.late_steps,
        "timed_out_steps": world.log.timeouts, "planner_errors": len(world.log.errors),
        "schedule_errors": len(world.log.schedule_errors), "peak_rss_mib": round(result.peak_rss_mib, 1),
        "wall_s": round(result.wall_s, 2), "preprocess_s": round(result.preprocess_s, 2), "step_budget_ms": settings.step_budget_ms,
    }
    if problem.task_limit is not None:
        summary.update(makespan_summary(problem, world, settings))
    print(json.dumps(summary))
    return 0


def makespan_summary(problem, world, settings) -> dict:
    """Makespan mode: the timestep the last task was finished (None if the cap came first) and Omega_0."""
    from ..lorr.schedulers import TaskCosts
    from ..lorr.tsotan_scheduler import omega_zero
    from ..paths.heading import HeadingDistances

    done = world.log.finished == problem.task_limit
    makespan = max(world.finished_at) if done else None
    omega = omega_zero(TaskCosts(HeadingDistances(world.grid)), problem)
    return {"tasks": problem.task_limit, "reveal": problem.pool is None, "all_done": done, "makespan": makespan,
            "omega_0": omega, "makespan_over_omega_0": round(makespan / omega, 3) if done and omega > 0 else None}
