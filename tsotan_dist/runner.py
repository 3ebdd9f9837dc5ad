"""The mission loop, shared by the one-process simulator and the Zenoh coordinator.

A `World` is whatever executes the plans: the simulator moves robots through
their drivers in-process; the coordinator sends the plans to robot processes
and reads back where they are. Each tick, `Execution` (tsotan_dist/execution.py)
releases the moves the plans' order of passage allows, given which robots
their drivers say are stalled. Everything else — when windows end, which tasks
join, what failures do — happens here and in the policy, identically for both.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Protocol

from .coords import Coord
from .execution import Execution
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

    def cancellations(self, t: int) -> list[str]:
        """Ids of the tasks whose cancellation was asked by timestep t (each returned once)."""
        ...

    def stalled(self, t: int) -> dict[str, int]:
        """The robots that cannot move at timestep t, each with the ticks from t on it stays put
        (what their drivers said, tsotan_dist/drivers.py); robots not named can move."""
        ...

    def step(self, t: int, planned: dict[str, Coord], policy: TsotanPolicy) -> dict[str, Coord]:
        """Advance to timestep t: every live robot is told its cell for t; returns where they stand."""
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

    def late_ticks(self) -> int:
        """Ticks that went out later than their wall-clock schedule by more than the world's tolerance."""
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
    cancelled: tuple[str, ...] = ()


def apply_step(policy: TsotanPolicy, step: StepInputs) -> None:
    """The policy takes in one timestep, in the order the mission loop always uses (a task reached at
    t is done before a cancellation taken in at t can cancel it)."""
    policy.observe(step.t, step.cells)
    for release in step.released:
        policy.add_task(release.id, release.cell, step.t, release.errands)
    for task_id in step.cancelled:
        policy.cancel(task_id, step.t)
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
    execution: dict = field(default_factory=dict)  # driver, dependency_graph, per robot delay and waited ticks


def unstarted_outcome(policy: TsotanPolicy, setup: MissionSetup, stopped: str) -> MissionOutcome:
    """The outcome of a mission stopped before its first timestep (e.g. a signal while the robots come
    up): every robot at its start, no tick sent, nothing executed."""
    clock = {"tick_s": setup.mission.tick_s, "ticks": 0, "late_ticks": 0, "late_ticks_strayed": 0,
             "max_tick_lateness_s": 0.0, "background": {"started": 0, "adopted": 0, "discarded": 0, "gained": 0.0}}
    executed = {"driver": setup.execution.driver, "dependency_graph": setup.execution.dependency_graph,
                **Execution(setup.execution, [robot.id for robot in setup.robots]).to_json()}
    return MissionOutcome(policy, setup, 0, stopped, 0.0, clock=clock, execution=executed)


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
    execution = Execution(setup.execution, [robot.id for robot in setup.robots])

    def advance(t: int, cells: dict[str, Coord], back: dict[str, Coord], replan: bool) -> None:
        step = StepInputs(t, cells, tuple(world.releases(t)), tuple(world.failures(t)), {**world.rejoins(t), **back},
                          tuple(world.cancellations(t)))
        if journal is not None:
            journal.record_step(step)
        # A robot heading for a task cancelled off its route replans at once.
        rerouted = any(task_id in policy.tasks and policy.tasks[task_id].status == "assigned"
                       for task_id in step.cancelled)
        apply_step(policy, step)
        urgent = bool(replan or step.lost or step.back or rerouted)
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
        step = StepInputs(0, {}, tuple(world.releases(0)), cancelled=tuple(world.cancellations(0)))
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
        planned = execution.release(t + 1, policy, world.stalled(t + 1))
        t += 1
        cells = world.step(t, planned, policy)
        execution.observe(t, cells)
        advance(t, cells, {}, replan=False)
    if decider is not None:
        decider.finish()
    # Late ticks, whatever the cause: held for a late decision, or sent late (a slow loop, a flood, ...).
    held = decider.late_ticks if decider is not None else 0
    clock = {"tick_s": mission.tick_s, "ticks": t, "late_ticks": held + world.late_ticks(),
             # Of the ticks held for a late decision, those spent deciding again because the robots were not
             # where the decision made ahead assumed (late robots, robots lost or back); the others waited
             # on the coordinator.
             "late_ticks_strayed": decider.strayed_ticks if decider is not None else 0,
             "max_tick_lateness_s": round(world.tick_lateness_s(), 6),
             # Complete reassignments solved beside the mission (deciding ahead): started, adopted,
             # discarded, and the makespan the adopted ones gained over the plan in force.
             "background": dict(decider.background) if decider is not None else
             {"started": 0, "adopted": 0, "discarded": 0, "gained": 0.0}}
    executed = {"driver": setup.execution.driver, "dependency_graph": setup.execution.dependency_graph,
                **execution.to_json()}
    return MissionOutcome(policy, setup, t, stopped, time.perf_counter() - wall_start, clock=clock,
                          execution=executed)


def progress_snapshot(policy: TsotanPolicy, t: int) -> dict:
    """The mission at ``t``; ``decision`` is the split of the last finished decision (`bounds[].split`)."""
    statuses = [task.status for task in policy.tasks.values()]
    snapshot = {
        "t": t,
        "done": statuses.count("completed"),
        "pending": statuses.count("pending") + statuses.count("assigned"),
        "rejected": statuses.count("rejected"),
        "cancelled": statuses.count("cancelled"),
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
    if snapshot.get("cancelled"):
        line += f"  cancelled {snapshot['cancelled']}"
    if "late_ticks" in snapshot:
        line += f"  late ticks {snapshot['late_ticks']}"
    decision = snapshot.get("decision")
    if decision is not None:
        ms = {part: round(1000 * decision.get(part, 0.0)) for part in ("runtime_s", "gather", "solve", "plan")}
        line += (f"  decision t={decision['t']} {ms['runtime_s']} ms = gather {ms['gather']} + solve {ms['solve']}"
                 f" + plan {ms['plan']}")
    return line


def mission_result(outcome: MissionOutcome) -> dict:
    """The result JSON, ``tsotan.result/1`` (docs/result.md)."""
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
        elif task.status == "rejected":
            entry["reason"] = task.reason or "rejected"
        elif task.status == "cancelled":
            entry["cancelled_at"] = task.cancelled_at
        else:
            # Still open (pending or assigned) when the mission stopped: nobody refused it (docs/result.md).
            entry["status"] = "unfinished"
            entry["reason"] = f"not completed: the mission stopped ({outcome.stopped})"
        if task.chained:
            # Each errand, with the timestep its robot reached it (the last robot to hold the task).
            entry["errands"] = [{"cell": list(cell), "reached_at": reached}
                                for cell, reached in itertools.zip_longest(task.errands, task.reached)]
        if task.restarts:
            entry["restarted_at"] = list(task.restarts)
        tasks.append(entry)
    completed = [task.completed_at for task in policy.tasks.values() if task.status == "completed"]
    # A mission that stopped before its end has no makespan: the last completion would understate it.
    makespan = max(completed, default=0) if outcome.stopped is None else None
    return {
        "schema": RESULT_SCHEMA,
        "method": setup.params.method,
        "gamma": setup.params.gamma,
        "seed": setup.seed,
        "mission": setup.name,
        "map": {"width": setup.grid.width, "height": setup.grid.height, "rows": setup.grid.plain_rows()},
        "robots": robots,
        "tasks": tasks,
        "makespan": makespan,
        "completed": outcome.stopped is None,
        "stopped_reason": outcome.stopped,
        "runtime_s": round(policy.runtime_s, 6),
        "initial_runtime_s": round(policy.initial_runtime_s, 6),
        "wall_s": round(outcome.wall_s, 6),
        "reassignments": {"partial": policy.counts["partial"], "complete": policy.counts["complete"],
                          "greedy": policy.counts["greedy"]},
        "deadlocks": policy.deadlocks,
        # Failures decisions survived (tsotan_dist/incidents.py): {"count", "list"}.
        "incidents": policy.incidents.to_json(),
        "bounds": policy.bounds,
        "gathers": policy.gathers.to_json(),
        "clock": outcome.clock,
        "execution": outcome.execution,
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
