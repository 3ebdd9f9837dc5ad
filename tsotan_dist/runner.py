"""The mission loop, shared by the one-process simulator and the Zenoh coordinator.

A `World` is whatever executes the plans: the simulator moves robots exactly
as planned; the coordinator sends the plans to robot processes and reads back
where they are. Everything else — when windows end, which tasks join, what
failures do — happens here and in the policy, identically for both.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Protocol

from .coords import Coord
from .mission import MissionSetup, TaskRelease
from .policy import TsotanPolicy
from .realtime import AheadDecisions, DecisionRunner

RESULT_SCHEMA = "tsotan.result/1"


class World(Protocol):
    def releases(self, t: int) -> list[TaskRelease]:
        """Tasks that became known by timestep t (each returned once)."""
        ...

    def failures(self, t: int) -> list[str]:
        """Robots lost by timestep t (each returned once)."""
        ...

    def rejoins(self, t: int) -> dict[str, Coord]:
        """Failed robots that are back by timestep t, with the cell they report."""
        ...

    def step(self, t: int, planned: dict[str, Coord], policy: TsotanPolicy) -> dict[str, Coord]:
        """Advance to timestep t: every live robot moves to its planned cell; returns where they stand."""
        ...

    def more_tasks_expected(self, t: int) -> bool:
        """Whether tasks may still be released after t (the mission may not end before)."""
        ...

    def interrupted(self) -> str | None:
        """Why the mission must stop now (e.g. a signal), or None to go on."""
        ...

    def tick_lateness_s(self) -> float:
        """The largest delay of a tick behind its wall-clock schedule so far (0 without a wall clock)."""
        ...


class MissionJournal(Protocol):
    """Where a mission is written down as it runs, so that it can be resumed after a crash."""

    def record_step(self, step: StepInputs) -> None:
        """What timestep `step.t` brought, before the policy takes it in."""
        ...

    def record_window(self, policy: TsotanPolicy, t: int) -> None:
        """The policy's state right after a window-end routine (or the initial assignment) at t."""
        ...


@dataclass(frozen=True)
class StepInputs:
    """Everything the world told the mission at one timestep; replaying these on a policy restored
    from the last window checkpoint gives back the exact state."""

    t: int
    cells: dict[str, Coord]
    released: tuple[TaskRelease, ...] = ()
    lost: tuple[str, ...] = ()
    back: dict[str, Coord] = field(default_factory=dict)


def apply_step(policy: TsotanPolicy, step: StepInputs) -> None:
    """The policy takes in one timestep, in the order the mission loop always uses."""
    policy.observe(step.t, step.cells)
    for release in step.released:
        policy.add_task(release.id, release.cell, step.t, release.errands)
    for robot_id in step.lost:
        policy.fail(robot_id, step.t)
    for robot_id, cell in step.back.items():
        policy.rejoin(robot_id, step.t, cell)


@dataclass(frozen=True)
class ResumePoint:
    """Where a restored mission continues: timestep `t` (one after the journal's last), the cells the
    robots report now, and the failed robots that are back."""

    t: int
    cells: dict[str, Coord]
    back: dict[str, Coord] = field(default_factory=dict)


@dataclass
class MissionOutcome:
    policy: TsotanPolicy
    setup: MissionSetup
    end_t: int
    stopped: str | None              # None when every task was done; otherwise why the mission stopped
    wall_s: float
    progress: list[dict] = field(default_factory=list)
    clock: dict = field(default_factory=dict)    # tick_s, ticks, late_ticks, max_tick_lateness_s, background


ProgressHook = Callable[[dict], None]


def run_mission(setup: MissionSetup, policy: TsotanPolicy, world: World,
                on_progress: ProgressHook | None = None, *, journal: MissionJournal | None = None,
                resume: ResumePoint | None = None, ahead: DecisionRunner | None = None) -> MissionOutcome:
    """Run the mission to its end; with `resume`, continue a `policy` restored from a journal.

    Window-end decisions stop the mission while they run (lockstep), or with `ahead` they are made
    beside execution (tsotan_dist/realtime.py)."""
    params, mission = setup.params, setup.mission
    wall_start = time.perf_counter()
    decider = AheadDecisions(policy, ahead, mission.background_solves) if ahead is not None else None

    def advance(t: int, cells: dict[str, Coord], back: dict[str, Coord], replan: bool) -> None:
        step = StepInputs(t, cells, tuple(world.releases(t)), tuple(world.failures(t)), {**world.rejoins(t), **back})
        if journal is not None:
            journal.record_step(step)
        apply_step(policy, step)
        urgent = bool(replan or step.lost or step.back)
        if decider is not None:
            decided = decider.after_step(t, step.cells, urgent)
        elif urgent or policy.window_due(t):
            spent = policy.end_window(t)
            if mission.planning_costs_time:
                policy.hold(t, math.ceil(spent / mission.step_s))
            decided = True
        else:
            decided = False
        if decided:
            if journal is not None:
                journal.record_window(policy, t)
            if on_progress is not None:
                snapshot = progress_snapshot(policy, t)
                if decider is not None:
                    snapshot["late_ticks"] = decider.late_ticks
                on_progress(snapshot)

    if resume is None:
        t = 0
        step = StepInputs(0, {}, tuple(world.releases(0)))
        if journal is not None:
            journal.record_step(step)
        apply_step(policy, step)
        policy.begin(0)
        if journal is not None:
            journal.record_window(policy, 0)
    else:
        # The robots stood still while nobody drove them: plan afresh from where they are.
        t = resume.t
        advance(t, resume.cells, resume.back, replan=True)
    stopped = None
    while True:
        if not policy.open_tasks and not world.more_tasks_expected(t):
            break
        if t >= mission.max_timesteps:
            stopped = f"reached mission.max_timesteps = {mission.max_timesteps}"
            break
        if policy.runtime_s + policy.initial_runtime_s > params.time_limit_s:
            stopped = f"computation exceeded tsotan.time_limit_s = {params.time_limit_s:g} s"
            break
        stopped = world.interrupted()
        if stopped is not None:
            break
        planned = {r.id: policy.planned_cell(r.id, t + 1) for r in policy.live_robots()}
        t += 1
        advance(t, world.step(t, planned, policy), {}, replan=False)
    if decider is not None:
        decider.finish()
    clock = {"tick_s": mission.tick_s, "ticks": t, "late_ticks": decider.late_ticks if decider is not None else 0,
             "max_tick_lateness_s": round(world.tick_lateness_s(), 6),
             # Complete reassignments solved beside the mission (deciding ahead): started, adopted,
             # discarded, and the makespan the adopted ones gained over the plan in force.
             "background": dict(decider.background) if decider is not None else
             {"started": 0, "adopted": 0, "discarded": 0, "gained": 0.0}}
    return MissionOutcome(policy, setup, t, stopped, time.perf_counter() - wall_start, clock=clock)


def progress_snapshot(policy: TsotanPolicy, t: int) -> dict:
    """The mission at ``t``; ``decision`` is the split of the last finished decision (`bounds[].split`)."""
    statuses = [task.status for task in policy.tasks.values()]
    snapshot = {
        "t": t,
        "done": statuses.count("completed"),
        "pending": statuses.count("pending") + statuses.count("assigned"),
        "rejected": statuses.count("rejected"),
        "J": policy.assignment_makespan(),
        "omega": round(policy.omega, 3),
    }
    last = next((entry for entry in reversed(policy.bounds) if "runtime_s" in entry), None)
    if last is not None:
        snapshot["decision"] = {"t": last["t"], "runtime_s": last["runtime_s"], **last["split"]}
    return snapshot


def progress_line(snapshot: dict) -> str:
    """One progress line of `tsotan simulate` / `tsotan launch`: the mission, then where the last
    decision's time went, e.g. ``decision t=40 212 ms = gather 95 + solve 110 + plan 7``."""
    line = (f"t={snapshot['t']:>4}  done {snapshot['done']}  pending {snapshot['pending']}  "
            f"rejected {snapshot['rejected']}  J={snapshot['J']}  Omega={snapshot['omega']}")
    if "late_ticks" in snapshot:
        line += f"  late ticks {snapshot['late_ticks']}"
    decision = snapshot.get("decision")
    if decision is not None:
        ms = {part: round(1000 * decision.get(part, 0.0)) for part in ("runtime_s", "gather", "solve", "plan")}
        line += (f"  decision t={decision['t']} {ms['runtime_s']} ms = gather {ms['gather']} + solve {ms['solve']}"
                 f" + plan {ms['plan']}")
    return line


def mission_result(outcome: MissionOutcome) -> dict:
    """The result JSON of CONTRACT section 3."""
    policy, setup = outcome.policy, outcome.setup
    end = outcome.end_t
    robots = []
    for robot in policy.robots.values():
        path = list(robot.path)
        if robot.alive:
            path.extend([path[-1]] * (end + 1 - len(path)))
        # A robot that stops keeps its last cell: trailing repeats are trimmed to keep files small.
        while len(path) > 1 and path[-1] == path[-2]:
            path.pop()
        robots.append({"id": robot.id, "radius": robot.spec.radius, "speed": robot.spec.speed,
                       "connectivity": robot.spec.connectivity, "path": [list(c) for c in path],
                       "failed_at": robot.failed_at})
    tasks = []
    for task in policy.tasks.values():
        # A refused submission may name no readable cell (e.g. malformed msgpack): its cell is null.
        entry = {"id": task.id, "cell": list(task.cell) if task.cell is not None else None, "released_at": task.released_at, "status": task.status}
        if task.status == "completed":
            entry.update(completed_at=task.completed_at, completed_by=task.completed_by)
        else:
            entry["status"] = "rejected"
            entry["reason"] = task.reason or f"not completed: the mission stopped ({outcome.stopped})"
        if task.chained:
            # Each errand, with the timestep its robot reached it (the last robot to hold the task).
            entry["errands"] = [{"cell": list(cell), "reached_at": reached}
                                for cell, reached in itertools.zip_longest(task.errands, task.reached)]
        if task.restarts:
            entry["restarted_at"] = list(task.restarts)
        tasks.append(entry)
    completed = [task.completed_at for task in policy.tasks.values() if task.status == "completed"]
    return {
        "schema": RESULT_SCHEMA,
        "method": setup.params.method,
        "gamma": setup.params.gamma,
        "seed": setup.seed,
        "mission": setup.name,
        "map": {"width": setup.grid.width, "height": setup.grid.height, "rows": setup.grid.plain_rows()},
        "robots": robots,
        "tasks": tasks,
        "makespan": max(completed, default=0),
        "completed": outcome.stopped is None,
        "stopped_reason": outcome.stopped,
        "runtime_s": round(policy.runtime_s, 6),
        "initial_runtime_s": round(policy.initial_runtime_s, 6),
        "wall_s": round(outcome.wall_s, 6),
        "reassignments": {"partial": policy.counts["partial"], "complete": policy.counts["complete"],
                          "greedy": policy.counts["greedy"]},
        "deadlocks": policy.deadlocks,
        "bounds": policy.bounds,
        "gathers": policy.gathers.to_json(),
        "clock": outcome.clock,
        "events": [event.to_json() for event in policy.events],
    }


# Wall-clock measurements in a result: they differ between two runs that decide exactly the same.
RESULT_TIMINGS = ("runtime_s", "initial_runtime_s", "wall_s")
BOUND_TIMINGS = ("runtime_s", "split")
GATHER_TIMINGS = ("total_s", "max_s")
CLOCK_TIMINGS = ("max_tick_lateness_s",)


def without_timings(result: dict) -> dict:
    """`result` less its wall-clock fields: what two runs of the same mission must agree on."""
    kept = {key: value for key, value in result.items() if key not in RESULT_TIMINGS}
    kept["bounds"] = [{key: value for key, value in bound.items() if key not in BOUND_TIMINGS}
                      for bound in result.get("bounds", [])]
    if "gathers" in result:
        kept["gathers"] = {key: value for key, value in result["gathers"].items() if key not in GATHER_TIMINGS}
    if "clock" in result:
        kept["clock"] = {key: value for key, value in result["clock"].items() if key not in CLOCK_TIMINGS}
    return kept
