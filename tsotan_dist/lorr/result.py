"""A LoRR run as the project's own result (``tsotan.result/1``, docs/result.md), for `tsotan view` and the
project's path validator: the map, every robot's cell at every timestep (turns and waits keep it), every
revealed task with its errands and the timesteps they were reached, who finished it and when.

LoRR's cells (row, col) become the result's [x, y] = [col, row]. Headings are not part of that format (a
robot is a disc): they stay in the Start-Kit output. A task's ``cell`` is its last errand (where it is
finished, as the project's errand tasks do); tasks revealed and not finished are ``unfinished``. The
policy's own fields (gamma, reassignments, bounds, gathers) are there with neutral values, as the schema
asks; the clock is the step budget with the decisions that overran it.
"""

from __future__ import annotations

from ..paths.heading import HeadingGrid
from .problem import LorrProblem
from .run import LorrRun

SCHEMA = "tsotan.result/1"
RADIUS = 0.3                   # a robot is drawn and validated as a disc inside its cell


def _xy(problem: LorrProblem, cell: int) -> list[int]:
    row, col = divmod(cell, problem.map.cols)
    return [col, row]


def to_result(problem: LorrProblem, run: LorrRun, method: str, seed: int, budget_ms: float) -> dict:
    world = run.world
    grid = HeadingGrid(problem.map.free, problem.map.rows, problem.map.cols)
    robots = []
    for r, start in enumerate(problem.starts):
        cell, heading = start, 0
        path = [cell]
        for action in world.log.actual[r]:
            cell, heading = grid.step(cell, heading, action)
            path.append(cell)
        while len(path) > 1 and path[-1] == path[-2]:
            path.pop()
        robots.append({"id": f"r{r}", "radius": RADIUS, "speed": 1.0, "connectivity": 4,
                       "path": [_xy(problem, c) for c in path], "failed_at": None})
    reached: dict[int, dict[int, tuple[int, int]]] = {}       # task -> errand index -> (t, robot)
    for t, robot, task, done in world.log.events:
        reached.setdefault(task, {})[done - 1] = (t, robot)
    tasks = []
    for task_id, revealed, cells in world.log.tasks:
        times = reached.get(task_id, {})
        entry = {"id": str(task_id), "cell": _xy(problem, cells[-1]), "released_at": revealed,
                 "errands": [{"cell": _xy(problem, c), "reached_at": times.get(k, (None,))[0]}
                             for k, c in enumerate(cells)]}
        if len(times) == len(cells):
            t, robot = times[len(cells) - 1]
            entry.update(status="completed", completed_at=t, completed_by=f"r{robot}")
        else:
            entry.update(status="unfinished", reason=f"not completed: the run stopped at t={world.t}")
        tasks.append(entry)
    all_done = problem.task_limit is not None and world.log.finished == problem.task_limit
    return {
        "schema": SCHEMA, "method": f"lorr-{method}", "seed": seed, "mission": problem.name,
        "map": {"width": problem.map.cols, "height": problem.map.rows,
                "rows": ["".join("." if problem.map.free[r * problem.map.cols + c] else "@"
                                 for c in range(problem.map.cols)) for r in range(problem.map.rows)]},
        "robots": robots, "tasks": tasks,
        "makespan": max(world.finished_at) if all_done else None,
        "completed": all_done,
        "stopped_reason": None if all_done else f"LoRR horizon of {world.t} timesteps",
        "runtime_s": round(sum(run.step_times_s), 6), "initial_runtime_s": round(run.preprocess_s, 6),
        "wall_s": round(run.wall_s, 6),
        # The project's policy fields a LoRR run has no use for: no gamma test, no reassignment of the
        # paper's kinds, no cost gathers; the clock is the step budget and its late decisions.
        "gamma": 1.0,
        "reassignments": {"partial": 0, "complete": 0, "greedy": 0},
        "deadlocks": 0, "bounds": [],
        "gathers": {"count": 0, "asked": 0, "missing_replies": 0, "with_missing": 0, "total_s": 0.0, "max_s": 0.0},
        "clock": {"tick_s": budget_ms / 1000.0, "ticks": world.t, "late_ticks": run.late_steps,
                  "max_tick_lateness_s": round(max([0.0] + [s - budget_ms / 1000.0 for s in run.step_times_s]), 6),
                  "background": {"started": 0, "adopted": 0, "discarded": 0, "gained": 0.0}},
        "events": [],
    }
