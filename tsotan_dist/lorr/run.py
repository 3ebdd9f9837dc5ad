"""One LoRR run: the rules engine, a scheduler and the heading-aware planner, under a step budget.

Each timestep the decision (schedule, then actions for the goals it gives: each robot's next errand) is
computed on the current state and timed on the wall clock. Before timestep 0 the distance tables of the first
pool's errands are built untimed, as the Start-Kit gives an entry its preprocessing time. A decision that took k whole budgets makes k
timesteps time out before its actions are applied, exactly as the Start-Kit's ``plan`` loop counts them (it
waits one budget at a time while the entry keeps computing, and every robot waits ``T`` meanwhile).
The planner steers by the one-way highway costs of `guidance.py` unless ``guidance`` is "none".
In makespan mode (a problem with a ``task_limit``) the run ends at the timestep its last task is finished.
"""

from __future__ import annotations

import resource
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..paths.heading import HeadingDistances
from .guidance import HighwayDistances
from .planner import HeadingPIBT
from .problem import LorrProblem
from .rules import LorrWorld
from .schedulers import GreedyScheduler, MinSumScheduler, TaskCosts

METHODS = ("greedy", "minsum", "tsotan")
GUIDANCES = ("highway", "none")
TABLE_BYTES = 512 * 2**20        # distance tables kept (least recently used dropped beyond)


@dataclass(frozen=True)
class LorrSettings:
    steps: int
    step_budget_ms: float = 1000.0
    method: str = "greedy"
    seed: int = 0
    guidance: str = "highway"

    def __post_init__(self) -> None:
        if not isinstance(self.steps, int) or self.steps < 1:
            raise ValueError(f"steps must be a positive integer, got {self.steps!r}")
        if not self.step_budget_ms > 0:
            raise ValueError(f"the step budget must be positive, got {self.step_budget_ms!r} ms")
        if self.method not in METHODS:
            raise ValueError(f"unknown method {self.method!r}: choose {' or '.join(METHODS)}")
        if self.guidance not in GUIDANCES:
            raise ValueError(f"unknown guidance {self.guidance!r}: choose {' or '.join(GUIDANCES)}")


@dataclass
class LorrRun:
    world: LorrWorld
    step_times_s: list[float] = field(default_factory=list)
    late_steps: int = 0
    preprocess_s: float = 0.0
    wall_s: float = 0.0
    peak_rss_mib: float = 0.0

    def percentile_ms(self, q: float) -> float:
        return float(np.percentile(self.step_times_s, q) * 1000) if self.step_times_s else 0.0


def make_scheduler(method: str, costs: TaskCosts, problem: LorrProblem, budget_ms: float):
    if method == "greedy":
        return GreedyScheduler(costs)
    if method == "minsum":
        return MinSumScheduler(costs)
    from .tsotan_scheduler import TsotanScheduler   # the assignment solver is loaded only when asked for
    return TsotanScheduler(costs, problem, budget_ms)


def run_lorr(problem: LorrProblem, settings: LorrSettings,
             progress: Callable[[LorrRun], None] | None = None, progress_every_s: float = 1.0) -> LorrRun:
    world = LorrWorld(problem)
    capacity = max(64, TABLE_BYTES // (problem.map.size * 4 * 4))
    distances = HeadingDistances(world.grid, capacity=capacity)
    costs = TaskCosts(distances)
    scheduler = make_scheduler(settings.method, costs, problem, settings.step_budget_ms)
    guide = HighwayDistances(world.grid, capacity=capacity) if settings.guidance == "highway" else None
    planner = HeadingPIBT(world.grid, distances, problem.team_size, np.random.default_rng(settings.seed), guide=guide)
    run = LorrRun(world)
    warm = time.perf_counter()
    for task in world.pool.values():       # the Start-Kit's untimed preprocessing before timestep 0
        for cell in task.cells:
            distances.table(cell)
            if guide is not None:
                guide.table(cell)
    run.preprocess_s = time.perf_counter() - warm
    began = last_report = time.perf_counter()
    budget_s = settings.step_budget_ms / 1000.0
    limit = problem.task_limit            # makespan mode: the run ends when its last task is done
    while world.t < settings.steps and (limit is None or world.log.finished < limit):
        start = time.perf_counter()
        new_free, new_tasks = world.take_news()
        proposed = scheduler.schedule(world, new_free, new_tasks)
        goals = [world.pool[task].next_cell if task != -1 else -1 for task in proposed]
        actions = planner.plan(world.cells, world.headings, goals)
        elapsed = time.perf_counter() - start
        run.step_times_s.append(elapsed)
        late = int(elapsed // budget_s)
        run.late_steps += late > 0
        for _ in range(late):
            if world.t < settings.steps:
                world.timeout()
        if world.t < settings.steps:
            world.step(actions, proposed, elapsed)
        now = time.perf_counter()
        if progress is not None and now - last_report >= progress_every_s:
            last_report = now
            run.wall_s = now - began
            progress(run)
    run.wall_s = time.perf_counter() - began
    run.peak_rss_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return run
