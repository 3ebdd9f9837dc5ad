"""The TSOTAN policy: when to extend the assignment, when to recompute it, and the
tracked lower bound Ω that makes the choice.

Transport-free: cost matrices come from a `CostSource`, paths from a `Planner`,
positions and failures from whoever drives the mission (the one-process
simulator or the Zenoh coordinator), so both run exactly this code.

Ω is a proven lower bound on the optimal *remaining* makespan (timesteps from
now until every known task is done):

* after a window of T_e timesteps, Ω − T_e is still a lower bound, because
  any schedule from the new state, prefixed by the window just executed, is a
  schedule from the old one;
* adding tasks or losing robots can only raise the optimum, so Ω stays valid;
* cancelling an open task can lower it (a robot has one stop fewer), so Ω
  restarts from 0, a bound of any state, and the next round raises it to the
  reach bound again, as when a robot comes back (docs/assignment.md);
* the reach bound (the farthest task from its nearest robot) is a lower bound
  at any time, so Ω is raised to it when that is higher;
* after a μ-bounded complete solve, Ω is reset to that solve's proven bound;
* a bound Ω_bg proven by a background solve for the state at an earlier
  timestep t0 (`BackgroundSolve`, deciding ahead) is taken at t1 as
  max(Ω, Ω_bg − (t1 − t0)), provided the team is the same one and no robot
  failed, came back or deadlocked since t0. Proof: let S0, S1 be the states at
  t0 and t1, and σ an optimal schedule from S1. Every task open at t0 is either
  done by t1 or still open at t1 (tasks added since are extra). Prefix σ with
  what the robots actually did between t0 and t1: a schedule from S0 that does
  every task of S0 — those done on the way, the others in σ (a route that skips
  the extra tasks is never longer: direct-path costs obey the triangle
  inequality) — in (t1 − t0) + OPT(S1). So OPT(S0) ≤ (t1 − t0) + OPT(S1), and
  OPT(S1) ≥ OPT(S0) − (t1 − t0) ≥ Ω_bg − (t1 − t0). New tasks never lower
  OPT(S1); a robot lost or deadlocked since (fewer robots, one obstacle more)
  would not either, but one back, or unparked, could (more robots, one obstacle
  less), so any of these changes drops the answer and its bound together.

A task of several errands is *opened* when its robot reaches the first: it
stays first on that robot's route (out of the problem; the robot's row 0 starts
at its last errand, `_route_starts`), so Ω bounds the optimum over schedules
that respect that. A robot that fails or deadlocks with an opened task hands
it back with its errands restarting at the first; that frees a task the
optimum had to leave with the robot, which can lower it, so Ω restarts from
the reach bound (docs/assignment.md, "Tasks of several errands").

The partial assignment's makespan O is compared with γ·Ω; above it, a complete
reassignment searches within Ω ≤ J ≤ O.

The team Ω bounds is every robot that can take tasks now (alive, not parked),
whether or not its cost matrix arrived. A robot whose matrix is missing from a
gather (a late or lost reply; only its liveliness or the step timeout fail a
robot) keeps its route exactly as it is and takes no new task that round.
Then no bound is computed at all: the reach bound and a solve's bound over the
robots that answered say nothing about the whole team's optimum, since the
missing robot might be the one closest to a task. Ω goes on as Ω − T_e, which
is still a proof, and a complete reassignment waits for a round in which
every robot answered. After every decision the policy checks that each open
task is on at most one route and that Ω ≤ J (the assignment's makespan, an
upper bound on the optimum); should an input ever break either, it logs an
``invariant_violated`` event with the reason and repairs the state (the
task's later copies are dropped; Ω is lowered to J) instead of failing.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from .assignment import (AssignmentProblem, AssignmentResult, greedy_assign, load_bound, partial_assign, reach_bound,
                         read_only, solve)
from .assignment.problem import make_result
from .assignment.tsp import best_order
from .background import BackgroundSolve, late_bound
from .config import TsotanParams
from .coords import Coord, as_coord
from .cost_source import CostRequest, CostSource, RouteStart
from .errands import walk_time
from .graphs import RobotGraph, RobotSpec
from .incidents import IncidentLog
from .maps import GridMap
from .paths import DeadlockDetector, PlanningAgent, Planner, UnreachableGoal, make_planner
from .shared_block import as_costs, select

log = logging.getLogger("tsotan.policy")


@dataclass
class Task:
    """A task: its errands (``cell`` is the first; a one-cell task has just that one), visited in
    order by one robot. ``reached`` holds the timestep each errand was reached, so far; a task whose
    first errand was reached is *opened* and stays with its robot (see `TsotanPolicy`)."""

    id: str
    cell: Coord
    released_at: int
    status: str = "pending"          # pending -> assigned -> completed; or rejected; or cancelled while open
    robot: str | None = None
    completed_at: int | None = None
    completed_by: str | None = None
    reason: str | None = None
    cancelled_at: int | None = None
    errands: tuple[Coord, ...] = ()
    reached: tuple[int, ...] = ()
    restarts: tuple[int, ...] = ()   # timesteps its robot handed it back opened (errands restarted at the first)

    def __post_init__(self) -> None:
        if not self.errands and self.cell is not None:
            self.errands = (self.cell,)

    @property
    def open(self) -> bool:
        return self.status in ("pending", "assigned")

    @property
    def opened(self) -> bool:
        """Its robot reached its first errand and it is not done: it goes on with that robot only."""
        return self.status == "assigned" and 0 < len(self.reached) < len(self.errands)

    @property
    def remaining(self) -> tuple[Coord, ...]:
        """The errands still to visit, in order."""
        return self.errands[len(self.reached):]

    @property
    def chained(self) -> bool:
        """More than one errand (the result and the journal then say each one)."""
        return len(self.errands) > 1


@dataclass
class Robot:
    spec: RobotSpec
    graph: RobotGraph
    cell: Coord
    path: list[Coord]
    route: list[str] = field(default_factory=list)
    failed_at: int | None = None
    parked_until: int = -1           # deadlocked: no tasks and an obstacle for others until this timestep
    plan: list[Coord] = field(default_factory=list)
    plan_t: int = 0
    completed: int = 0
    errands_reached: int = 0         # errands reached that did not finish a task (deadlock progress)
    watched: tuple[int, str | None] = (0, None)   # (completed, next task) at the last deadlock check

    @property
    def id(self) -> str:
        return self.spec.id

    @property
    def alive(self) -> bool:
        return self.failed_at is None


@dataclass(frozen=True)
class Event:
    t: int
    kind: str
    detail: dict

    def to_json(self) -> dict:
        return {"t": self.t, "type": self.kind, **self.detail}


@dataclass
class GatherTally:
    """Every cost gather of a mission, summed up: how many, how many robots' replies were missing."""

    count: int = 0
    asked: int = 0
    missing: int = 0
    with_missing: int = 0
    total_s: float = 0.0
    max_s: float = 0.0

    def add(self, asked: int, missing: Sequence[str], seconds: float) -> None:
        self.count += 1
        self.asked += asked
        self.missing += len(missing)
        self.with_missing += bool(missing)
        self.total_s += seconds
        self.max_s = max(self.max_s, seconds)

    def to_json(self) -> dict:
        return {"count": self.count, "asked": self.asked, "missing_replies": self.missing,
                "with_missing": self.with_missing, "total_s": round(self.total_s, 6), "max_s": round(self.max_s, 6)}


class TsotanPolicy:
    """One mission's decisions. Call `begin`, then per timestep `observe`, and
    `end_window` whenever `window_due(t)` (or at once after a failure)."""

    def __init__(self, params: TsotanParams, grid: GridMap, robots: Sequence[RobotSpec],
                 cost_source: CostSource, planner: Planner | None = None,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        self.params = params
        self.grid = grid
        self.cost_source = cost_source
        self.planner = planner or make_planner(params.planner, time_limit_s=params.planner_time_limit_s)
        self.clock = clock
        self.robots = {spec.id: Robot(spec, RobotGraph.for_robot(grid, spec), spec.start, [spec.start]) for spec in robots}
        self.tasks: dict[str, Task] = {}
        self.unassigned: list[str] = []
        self.omega = 0.0
        self.window_start = 0
        self.round = 0
        self.bounds: list[dict] = []
        self.events: list[Event] = []
        self.counts = {"partial": 0, "complete": 0, "greedy": 0}
        self.deadlocks = 0
        self.incidents = IncidentLog()   # failures a decision survived (tsotan_dist/incidents.py)
        self.runtime_s = 0.0
        self.initial_runtime_s = 0.0
        self.gathers = GatherTally()
        self.detector = DeadlockDetector(patience_windows=params.deadlock_patience)
        self._team: frozenset[str] | None = None
        self._started = False
        # Deciding ahead (realtime.py) sets these on a fork: a complete reassignment left without its
        # proof asks for a background solve of `background_limit_s` (0: never); an answer handed in is
        # weighed at the next reassignment, which leaves what it weighed in `background_verdict`.
        self.background_limit_s = 0.0
        self.background_request: BackgroundSolve | None = None
        self.background_answer: tuple[BackgroundSolve, AssignmentResult] | None = None
        self.background_verdict: dict | None = None
        self._resequence: set[str] = set()   # robots a cancellation took a task from: re-ordered next round

    # -- what the driver reads --------------------------------------------------
    @property
    def occupied(self) -> tuple[Coord, ...]:
        """Cells blocked for everyone's cost generation and planning: failed and deadlocked robots."""
        return tuple(sorted({r.cell for r in self.robots.values() if not r.alive or r.parked_until > self.window_start}))

    def live_robots(self) -> list[Robot]:
        return [r for r in self.robots.values() if r.alive]

    def planned_cell(self, robot_id: str, t: int) -> Coord:
        robot = self.robots[robot_id]
        if not robot.plan:
            return robot.cell
        return robot.plan[min(max(t - robot.plan_t, 0), len(robot.plan) - 1)]

    def window_due(self, t: int) -> bool:
        return t - self.window_start >= self.params.execution_horizon

    @property
    def open_tasks(self) -> list[Task]:
        return [task for task in self.tasks.values() if task.open]

    def assignment_makespan(self) -> float:
        """Remaining makespan of the current assignment along direct paths (what O measures)."""
        return max((self._route_time(robot) for robot in self.live_robots()), default=0.0)

    def _route_time(self, robot: Robot) -> float:
        cell, total = robot.cell, 0.0
        for task_id in robot.route:
            for target in self.tasks[task_id].remaining:
                total += robot.graph.travel_time(robot.graph.moves_between(cell, target))
                cell = target
        return total

    # -- what the driver tells ----------------------------------------------------
    def add_task(self, task_id: str, cell: Coord, t: int, errands: Sequence[Coord] = ()) -> Task:
        """A task joins the mission; ``errands`` (first one ``cell``) when it has more than one."""
        task = Task(task_id, cell, t, errands=tuple(errands))
        self.tasks[task_id] = task
        bad = next(((k, c) for k, c in enumerate(task.errands) if not self.grid.in_bounds(c)
                    or not any(self.grid.is_free(c, r.spec.terrain) for r in self.robots.values())), None)
        if bad is not None:
            k, c = bad
            which = f"errand {k + 1} of {len(task.errands)}: " if task.chained else ""
            if not self.grid.in_bounds(c):
                self._reject(task, t, f"{which}cell {list(c)} is outside the {self.grid.width}x{self.grid.height} map")
            else:
                self._reject(task, t, f"{which}cell {list(c)} is an obstacle")
        else:
            self.unassigned.append(task_id)
            if task.chained:
                self._log(t, "task_accepted", task=task_id, cell=list(cell), errands=[list(c) for c in task.errands])
            else:
                self._log(t, "task_accepted", task=task_id, cell=list(cell))
        return task

    def record_rejected(self, task_id: str, cell: Coord, t: int, reason: str,
                        errands: Sequence[Coord] = ()) -> Task:
        """A task refused before it joined the mission (e.g. a bad submission), kept for the result."""
        if task_id in self.tasks:
            raise ValueError(f"task id {task_id} is already in the mission")
        task = Task(task_id, cell, t, errands=tuple(errands))
        self.tasks[task_id] = task
        self._reject(task, t, reason)
        return task

    def observe(self, t: int, cells: dict[str, Coord]) -> list[str]:
        """Record where the live robots stand at timestep t; returns the tasks completed at t."""
        done: list[str] = []
        for robot_id, cell in cells.items():
            robot = self.robots[robot_id]
            if not robot.alive:
                continue
            robot.cell = cell
            robot.path.extend([robot.path[-1]] * (t - len(robot.path)))
            robot.path.append(cell)
            done += self._complete_arrivals(robot, t)
        return done

    def fail(self, robot_id: str, t: int, reason: str = "lost") -> None:
        """A robot stopped for good at timestep t: it becomes an obstacle and its tasks return to the pool."""
        robot = self.robots[robot_id]
        if not robot.alive:
            return
        robot.failed_at = t
        del robot.path[t + 1:]
        self._release_route(robot, t)
        self.detector.forget(robot_id)
        self._log(t, "robot_failed", robot=robot_id, cell=list(robot.cell), reason=reason)

    def rejoin(self, robot_id: str, t: int, cell: Coord) -> None:
        """A failed robot is back, standing at `cell`: it takes tasks again at the next reassignment."""
        robot = self.robots[robot_id]
        if robot.alive:
            return
        robot.failed_at = None
        robot.cell = cell
        robot.path.extend([robot.path[-1]] * (t - len(robot.path)))
        robot.path.append(cell)
        robot.plan, robot.plan_t = [cell], t
        self._log(t, "robot_rejoined", robot=robot_id, cell=list(cell))

    def cancel(self, task_id: str, t: int) -> str:
        """Cancel task `task_id` at timestep t: ``"cancelled"`` (now or earlier), ``"done"`` (it was
        completed before) or ``"unknown"`` (no such task in the mission, or a rejected one).

        An open task leaves the pool or its robot's route (that robot's remaining tasks are
        re-sequenced by the single-robot step at the next round); it is never reached as a task
        afterwards. Ω restarts from 0 (the module docstring says why)."""
        task = self.tasks.get(task_id)
        if task is None or task.status == "rejected":
            return "unknown"
        if task.status == "completed":
            return "done"
        if task.status == "cancelled":
            return "cancelled"
        robot_id = task.robot
        if task_id in self.unassigned:
            self.unassigned.remove(task_id)
        if robot_id is not None and task_id in self.robots[robot_id].route:
            self.robots[robot_id].route.remove(task_id)
            self._resequence.add(robot_id)
        task.status, task.robot, task.cancelled_at = "cancelled", None, t
        self._log(t, "task_cancelled", task=task_id, robot=robot_id)
        self._restart_omega(t, f"task {task_id} cancelled", [], quiet=True)
        return "cancelled"

    # -- decisions ------------------------------------------------------------------
    def begin(self, t: int = 0) -> None:
        """The initial assignment of the tasks known now, and the first window's paths."""
        start = self.clock()
        decided = self._reassign_safely(t, initial=True)
        self.initial_runtime_s = self.clock() - start
        start = self.clock()
        self._plan_safely(t)
        planned = self.clock() - start
        self.runtime_s += planned
        self._close_decision(decided, planned)
        self.window_start = t
        self._started = True

    def end_window(self, t: int) -> float:
        """The window-end routine at timestep t; returns the computation time it took."""
        start = self.clock()
        elapsed = t - self.window_start
        self.omega = max(self.omega - elapsed, 0.0)
        self.window_start = t
        self._detect_deadlocks(t)
        decided = self._reassign_safely(t, initial=False)
        planning = self.clock()
        self._plan_safely(t)
        self._close_decision(decided, self.clock() - planning)
        spent = self.clock() - start
        self.runtime_s += spent
        return spent

    def hold(self, t: int, steps: int) -> None:
        """Keep every robot still for `steps` timesteps from t (planning time charged to the mission)."""
        for robot in self.live_robots():
            offset = t - robot.plan_t
            robot.plan = robot.plan[:offset + 1] + [self.planned_cell(robot.id, t)] * steps + robot.plan[offset + 1:]
        self.window_start += steps

    def stand_still(self, t: int) -> None:
        """Every live robot stays where it stands at t until its next plan (a still fleet never collides)."""
        for robot in self.live_robots():
            if robot.plan != [robot.cell]:     # a one-cell plan already keeps it there for good
                robot.plan, robot.plan_t = [robot.cell], t

    # -- deciding ahead (tsotan_dist/realtime.py) ---------------------------------------------
    def fork(self) -> TsotanPolicy:
        """A copy that can decide on its own while this policy goes on taking in timesteps.

        It shares what does not change between decisions (parameters, map, cost source,
        planner, the robots' graphs); everything a decision changes is its own."""
        twin = copy.copy(self)
        twin.robots = {robot_id: dataclasses.replace(robot, path=list(robot.path), route=list(robot.route),
                                                     plan=list(robot.plan))
                       for robot_id, robot in self.robots.items()}
        twin.tasks = {task_id: dataclasses.replace(task) for task_id, task in self.tasks.items()}
        twin.unassigned = list(self.unassigned)
        twin._resequence = set(self._resequence)
        twin.bounds, twin.events = list(self.bounds), list(self.events)
        twin.counts, twin.gathers = dict(self.counts), dataclasses.replace(self.gathers)
        twin.incidents = self.incidents.copy()
        twin.detector = DeadlockDetector(patience_windows=self.params.deadlock_patience)
        twin.detector.restore(self.detector.state())
        return twin

    def adopt(self, decided: TsotanPolicy, events_from: int, shift: int = 0) -> None:
        """Take the decision `decided` (a `fork` of this policy) made, `shift` timesteps after the
        timestep it was made for, during which every robot stood still.

        The fork's own events from index `events_from` on (its decision's) are appended; tasks
        released here after the fork joined the pool and stay there, for the next decision."""
        self.omega, self.round, self.deadlocks = decided.omega, decided.round, decided.deadlocks
        self.window_start = decided.window_start + shift
        self.counts, self.gathers, self._team = dict(decided.counts), decided.gathers, decided._team
        self.incidents = decided.incidents.copy()
        self.runtime_s = decided.runtime_s
        self.detector.restore(decided.detector.state())
        self.bounds.extend(decided.bounds[len(self.bounds):])
        self.events.extend(decided.events[events_from:])
        # Tasks cancelled here since the fork stay cancelled: off the pool and the routes the fork made.
        cancelled = {task_id for task_id, task in self.tasks.items()
                     if task.status == "cancelled" and decided.tasks.get(task_id, task).status != "cancelled"}
        for task_id, task in decided.tasks.items():
            if task_id in cancelled:
                continue
            mine = self.tasks[task_id]
            mine.status, mine.robot, mine.reason = task.status, task.robot, task.reason
            mine.completed_at, mine.completed_by = task.completed_at, task.completed_by
            mine.reached, mine.restarts = task.reached, task.restarts
        self.unassigned = [task_id for task_id in decided.unassigned if task_id not in cancelled] + [
            task_id for task_id in self.unassigned if task_id not in decided.tasks]
        self._resequence = set(decided._resequence) | self._resequence
        for robot_id, robot in decided.robots.items():
            mine = self.robots[robot_id]
            route = [task_id for task_id in robot.route if task_id not in cancelled]
            if len(route) < len(robot.route):
                self._resequence.add(robot_id)
            mine.route, mine.plan, mine.plan_t = route, list(robot.plan), robot.plan_t + shift
            mine.errands_reached = robot.errands_reached
            mine.parked_until = robot.parked_until + shift if robot.parked_until >= 0 else robot.parked_until
            mine.watched = robot.watched

    # -- journaling (coordinator crash recovery) ---------------------------------------------
    def checkpoint_state(self) -> dict:
        """The state that changes in place, as JSON-safe data.

        Together with the append-only parts (`events`, `bounds`, each robot's
        `path`), which a journal stores incrementally, it is everything
        `restore` needs to continue the mission exactly where it was.
        """
        return {
            "window_start": self.window_start, "round": self.round, "omega": float(self.omega),
            "counts": dict(self.counts), "deadlocks": self.deadlocks, "runtime_s": self.runtime_s,
            "initial_runtime_s": self.initial_runtime_s, "started": self._started,
            "unassigned": list(self.unassigned), "detector": self.detector.state(),
            "events": len(self.events), "bounds": len(self.bounds), "gathers": dataclasses.asdict(self.gathers),
            "incidents": self.incidents.to_json(),
            "team": sorted(self._team) if self._team is not None else None,
            "resequence": sorted(self._resequence),
            # A refused submission may have no readable cell.
            "tasks": [{"id": task.id, "cell": list(task.cell) if task.cell is not None else None,
                       "released_at": task.released_at,
                       "status": task.status, "robot": task.robot, "completed_at": task.completed_at,
                       "completed_by": task.completed_by, "reason": task.reason, "cancelled_at": task.cancelled_at,
                       **_progress_state(task)}
                      for task in self.tasks.values()],
            "robots": [{"id": robot.id, "cell": list(robot.cell), "route": list(robot.route),
                        "failed_at": robot.failed_at, "parked_until": robot.parked_until,
                        "plan": [list(c) for c in robot.plan], "plan_t": robot.plan_t, "completed": robot.completed,
                        **({"errands_reached": robot.errands_reached} if robot.errands_reached else {}),
                        "watched": list(robot.watched), "path_length": len(robot.path),
                        "occupied": sorted(list(c) for c in robot.graph.occupied)}
                       for robot in self.robots.values()],
        }

    def restore(self, state: dict, paths: dict[str, Sequence[Coord]], events: Sequence[Event],
                bounds: Sequence[dict]) -> None:
        """Continue from `checkpoint_state()`'s data and the append-only parts saved with it."""
        self.window_start, self.round, self.omega = state["window_start"], state["round"], float(state["omega"])
        self.counts = dict(state["counts"])
        self.deadlocks, self.runtime_s = state["deadlocks"], state["runtime_s"]
        self.initial_runtime_s, self._started = state["initial_runtime_s"], state["started"]
        self.unassigned = list(state["unassigned"])
        self.detector.restore(state["detector"])
        self.gathers = GatherTally(**state["gathers"])
        self.incidents = IncidentLog.from_json(state.get("incidents"))   # journals written before had none
        self._team = frozenset(state["team"]) if state["team"] is not None else None
        self._resequence = set(state.get("resequence", ()))
        self.events = list(events)[:state["events"]]
        self.bounds = list(bounds)[:state["bounds"]]
        self.tasks = {}
        for entry in state["tasks"]:
            cell = as_coord(entry["cell"]) if entry["cell"] is not None else None
            self.tasks[entry["id"]] = Task(entry["id"], cell, entry["released_at"], entry["status"],
                                           entry["robot"], entry["completed_at"], entry["completed_by"],
                                           entry["reason"], entry.get("cancelled_at"),
                                           tuple(as_coord(c) for c in entry.get("errands", ())),
                                           tuple(entry.get("reached", ())), tuple(entry.get("restarts", ())))
        for entry in state["robots"]:
            robot = self.robots[entry["id"]]
            robot.cell = as_coord(entry["cell"])
            robot.route = list(entry["route"])
            robot.failed_at, robot.parked_until = entry["failed_at"], entry["parked_until"]
            robot.plan, robot.plan_t = [as_coord(c) for c in entry["plan"]], entry["plan_t"]
            robot.completed = entry["completed"]
            robot.errands_reached = entry.get("errands_reached", 0)
            robot.watched = (entry["watched"][0], entry["watched"][1])
            # The deadlock check measures distances on the graph as it was last planned on.
            robot.graph.set_occupied(as_coord(c) for c in entry["occupied"])
            robot.path = [as_coord(c) for c in paths[robot.id]][:entry["path_length"]]
            if len(robot.path) != entry["path_length"]:
                raise ValueError(f"robot {robot.id}: {len(robot.path)} path cells saved, {entry['path_length']} expected")

    # -- internals ----------------------------------------------------------------------
    def _log(self, t: int, kind: str, **detail) -> None:
        self.events.append(Event(t, kind, detail))

    def _reject(self, task: Task, t: int, reason: str) -> None:
        task.status, task.reason, task.robot = "rejected", reason, None
        if task.id in self.unassigned:
            self.unassigned.remove(task.id)
        self._log(t, "task_rejected", task=task.id, reason=reason)

    def _release_route(self, robot: Robot, t: int) -> None:
        for task_id in list(robot.route):
            self._unassign(task_id, t)
        robot.route = []

    def _unassign(self, task_id: str, t: int) -> None:
        """The task goes back to the pool (its robot failed, deadlocked or can no longer reach it).

        An opened task goes back with its errands restarting at the first (the load went with the
        robot). That frees a task the optimum Ω bounds had to leave with its robot, which can lower
        the optimum, so Ω restarts from the reach bound."""
        task = self.tasks[task_id]
        if task.opened:
            robot_id = task.robot
            task.reached, task.restarts = (), task.restarts + (t,)
            self._log(t, "task_reopened", task=task_id, robot=robot_id)
            self._restart_omega(t, f"opened task {task_id} handed back by {robot_id}", [robot_id])
        task.status, task.robot = "pending", None
        self.unassigned.append(task_id)
        self._log(t, "assigned", task=task_id, robot=None)

    def _complete_arrivals(self, robot: Robot, t: int) -> list[str]:
        """Errands reached at t, in route order: a task whose last errand is reached is done."""
        done = []
        while robot.route:
            task = self.tasks[robot.route[0]]
            if task.errands[len(task.reached)] != robot.cell:
                break
            if task.chained:     # a one-cell task's progress is its completion alone
                task.reached += (t,)
                if len(task.reached) < len(task.errands):
                    robot.errands_reached += 1
                    self._log(t, "errand_reached", task=task.id, robot=robot.id, errand=len(task.reached))
                    continue
            robot.route.pop(0)
            task.status, task.completed_at, task.completed_by = "completed", t, robot.id
            robot.completed += 1
            done.append(task.id)
            self._log(t, "task_completed", task=task.id, robot=robot.id)
        return done

    def _detect_deadlocks(self, t: int) -> None:
        # Progress is measured on tasks *completed* (not tasks left, which grows when tasks are
        # appended) and on the distance to the next task; a next task that changed without a
        # completion (a reassignment) starts a fresh record.
        progress = {}
        for robot in self.live_robots():
            if not robot.route:
                self.detector.forget(robot.id)
                robot.watched = (robot.completed, None)
                continue
            if robot.watched[0] == robot.completed and robot.watched[1] != robot.route[0]:
                self.detector.forget(robot.id)
            robot.watched = (robot.completed, robot.route[0])
            target = self.tasks[robot.route[0]].remaining[0]
            progress[robot.id] = (-(robot.completed + robot.errands_reached),
                                  robot.graph.moves_between(robot.cell, target))
        for robot_id in sorted(self.detector.update(progress)):
            robot = self.robots[robot_id]
            self.deadlocks += 1
            robot.parked_until = t + self.params.deadlock_patience * self.params.execution_horizon
            self._log(t, "deadlock", robot=robot_id, cell=list(robot.cell), tasks=list(robot.route))
            self._release_route(robot, t)
            self.detector.forget(robot_id)

    def _available(self, t: int) -> list[Robot]:
        return [r for r in self.live_robots() if r.parked_until <= t]

    def _reassign(self, t: int, initial: bool) -> dict | None:
        """Gather costs, update Ω, and extend or recompute the assignment as the method says.

        Returns the decision's entry in `bounds` (its split still lacks the planning time), or None."""
        robots = self._available(t)
        # Robots that cannot take tasks (failed or parked) hand theirs back first.
        for robot in self.live_robots():
            if robot not in robots and robot.route:
                self._release_route(robot, t)
        # A robot in `starts` keeps its opened task first: `route[robot.id in starts:]` is what is reassigned.
        starts = self._route_starts(t, robots)
        order = [task_id for robot in robots for task_id in robot.route[robot.id in starts:]] + list(self.unassigned)
        if not robots or not order:
            if self.unassigned:
                self._log(t, "no_robot", tasks=list(self.unassigned))
            return None
        self.round += 1
        request = CostRequest(self.round, tuple(self.tasks[i].cell for i in order),
                              {r.id: starts.get(r.id) or RouteStart(r.cell) for r in robots}, self.occupied,
                              tuple(self.tasks[i].errands[1:] for i in order))
        began = self.clock()
        matrices = self.cost_source.gather(request)
        gather_s = self.clock() - began
        answered = [r for r in robots if r.id in matrices]
        missing = [r.id for r in robots if r.id not in matrices]
        self.gathers.add(len(robots), missing, gather_s)
        self._track_team(t, robots)
        if missing:
            log.warning("t=%d: no costs from %s (%d of %d robots): their routes are kept, Omega is not raised "
                        "this round", t, ", ".join(missing), len(missing), len(robots))
            self._log(t, "costs_missing", round=self.round, robots=missing)
        if not answered:
            self._log(t, "no_costs", round=self.round)
            return None
        costs = [as_costs(matrices[r.id]) for r in answered]
        column = {task_id: k + 1 for k, task_id in enumerate(order)}
        held = self._drop_unreachable(t, answered, costs, column, starts)
        # A robot that did not answer keeps its tasks: they are not in this round's problem.
        kept = {task_id for robot in robots if robot.id in missing for task_id in robot.route}
        tasks = [task_id for task_id in order if task_id not in held and task_id not in kept]
        if not tasks:
            return None
        # Nothing held or kept: the matrices as gathered, not copied (at 100 robots × 300 tasks a copy of
        # each was 72 MB a round). The views are read-only; nothing here writes the gathered matrices.
        whole = len(tasks) == len(order)
        index = [0] + [column[task_id] for task_id in tasks]
        # A robot with an opened task finishes it before anything else, even given no task this round.
        idle = tuple(starts[r.id].remaining_cost if r.id in starts else 0.0 for r in answered) if starts else ()
        problem = AssignmentProblem(tuple(read_only(m) for m in (costs if whole else select(costs, index))), idle)
        if not missing:
            self.omega = max(self.omega, reach_bound(problem))
        # Tasks of several errands: their chains make the makespan a matter of load, which the reach
        # bound misses; the load bound (proved in assignment/bounds.py) is taken too, then.
        chained = not missing and any(self.tasks[task_id].chained for task_id in tasks)
        floor = load_bound(problem) if chained else None
        if floor is not None:
            self.omega = max(self.omega, floor)
        position = {task_id: k + 1 for k, task_id in enumerate(tasks)}
        solving = self.clock()
        in_force = [tuple(position[task_id] for task_id in robot.route[robot.id in starts:]) for robot in answered]
        adopted, weighed = self._weigh_background(t, problem, position, answered, missing, in_force)
        reordered = any(robot.id in self._resequence for robot in answered)   # a cancellation shortened a route
        if adopted is None and (not self.unassigned or set(self.unassigned) <= held) and not reordered:
            return None
        previous = adopted[0] if adopted else in_force
        result, decision, reason = self._decide(problem, previous, initial, missing, floor)
        if adopted:
            # The background answer is the plan in force now; the window still decides from it (γ test).
            decision, reason = ("background" if decision == "partial" else decision), f"{adopted[1]}; then {reason}"
        result = self._resequence_cancelled(problem, answered, result, decision)
        solve_s = self.clock() - solving
        if decision == "complete":
            self._ask_background(t, problem, tasks, answered, result)
        for robot, route in zip(answered, result.routes):
            robot.route = robot.route[:robot.id in starts] + [tasks[k - 1] for k in route]
            for task_id in robot.route:
                task = self.tasks[task_id]
                if task.robot != robot.id:
                    self._log(t, "assigned", task=task_id, robot=robot.id)
                task.status, task.robot = "assigned", robot.id
        assigned = {task_id for robot in answered for task_id in robot.route}
        self.unassigned = [task_id for task_id in self.unassigned if task_id not in assigned]
        makespan = float(result.makespan)
        if missing:
            makespan = max([makespan] + [self._route_time(r) for r in robots if r.id in missing])
        self._check_invariants(t, makespan)
        entry = {"t": t, "omega": round(float(self.omega), 6), "assignment_makespan": round(makespan, 6),
                 "decision": decision, "reason": reason, "missing": missing,
                 "split": {"gather": round(gather_s, 6), "solve": round(solve_s, 6)}}
        if decision in ("initial", "complete") and not missing:
            # μ's promise, checked: Ω is now the solve's proven bound (Ω <= J*), so J <= μ·Ω proves
            # J <= μ·J*. False when the budget ran out first (the answer is then the best found).
            entry["within_mu"] = bool(makespan <= self.params.mu * self.omega * (1 + 1e-12) + 1e-9)
            if not entry["within_mu"]:
                log.info("t=%d: %s assignment J = %g is not proven within mu = %g of the optimum (Omega = %g) "
                         "in its %g s budget", t, decision, makespan, self.params.mu, self.omega,
                         self.params.solve_time_limit_s)
        if weighed is not None:
            entry["background"] = weighed
        self.bounds.append(entry)
        self._log(t, "assignment", decision=decision, reason=reason, makespan=makespan,
                  omega=float(self.omega), routes={r.id: list(r.route) for r in answered})
        for robot in answered:
            self._complete_arrivals(robot, t)
        return entry

    def _reassign_safely(self, t: int, initial: bool) -> dict | None:
        """`_reassign`, or, if it raises, no decision: the routes in force are kept (an incident)."""
        try:
            return self._reassign(t, initial)
        except Exception as error:   # noqa: BLE001 - no failure in a decision may end the mission
            entry = self.incidents.record(t, "assignment", error, "the routes in force are kept",
                                          initial=initial, round=self.round)
            self._log_incident(entry)
            return None

    def _log_incident(self, entry: dict) -> None:
        self._log(entry["t"], "incident", **{key: value for key, value in entry.items() if key != "t"})

    def _plan_safely(self, t: int) -> None:
        """`_plan`, surviving what the planner raises.

        A robot whose goals the planner finds unreachable hands its tasks back
        (as a deadlocked robot does: they go to the pool for the next
        reassignment) and the window is planned again; any other failure
        leaves every robot standing still until the next window (a still
        fleet never collides). Each is an incident."""
        for _ in range(len(self.robots) + 1):
            try:
                self._plan(t)
                return
            except UnreachableGoal as error:
                robot = self.robots.get(error.agent_id) if error.agent_id is not None else None
                if robot is None or not robot.route:
                    break_error: Exception = error
                    break
                entry = self.incidents.record(t, "planning", error, f"robot {robot.id} hands its tasks back",
                                              robot=robot.id, tasks=list(robot.route))
                self._log_incident(entry)
                self._release_route(robot, t)
            except Exception as error:   # noqa: BLE001 - no failure in a decision may end the mission
                break_error = error
                break
        else:
            break_error = RuntimeError("the planner kept failing after every robot's tasks were handed back")
        entry = self.incidents.record(t, "planning", break_error, "every robot stands still until the next window")
        self._log_incident(entry)
        self.stand_still(t)
    def _resequence_cancelled(self, problem: AssignmentProblem, answered: list[Robot], result: AssignmentResult,
                              decision: str) -> AssignmentResult:
        """The single-robot step (exact open-path TSP, never worse than the order kept) for every robot
        a cancellation took a task from; a complete solve has already ordered every route afresh."""
        touched = [k for k, robot in enumerate(answered) if robot.id in self._resequence]
        for robot in answered:
            self._resequence.discard(robot.id)
        if not touched or decision in ("initial", "complete"):
            return result
        routes = [list(route) for route in result.routes]
        budget = self.params.solve_time_limit_s / len(touched)
        for k in touched:
            if len(routes[k]) > 1:
                routes[k] = list(best_order(problem.costs[k], routes[k], budget, fallback=routes[k])[0])
        return make_result(problem, routes, result.lower_bound, result.runtime_s, result.method,
                           **result.stats)

    def _close_decision(self, entry: dict | None, plan_s: float) -> None:
        """The decision's planning time, and its whole runtime, go into its `bounds` entry."""
        if entry is None:
            return
        split = entry["split"]
        split["plan"] = round(plan_s, 6)
        entry["runtime_s"] = round(sum(split.values()), 6)

    def _check_invariants(self, t: int, makespan: float) -> None:
        """Each open task on at most one route and Ω ≤ J; an input that broke one is logged and repaired."""
        seen: set[str] = set()
        for robot in self.live_robots():
            route, copies = [], []
            for task_id in robot.route:
                (copies if task_id in seen else route).append(task_id)
                seen.add(task_id)
            if copies:
                robot.route = route
                self._violated(t, f"tasks {', '.join(copies)} were on two routes: dropped from {robot.id}'s")
        doubled = [task_id for task_id in self.unassigned if task_id in seen]
        if doubled:
            self.unassigned = [task_id for task_id in self.unassigned if task_id not in seen]
            self._violated(t, f"tasks {', '.join(doubled)} were both assigned and in the pool")
        if self.omega > makespan + 1e-6:
            self._violated(t, f"Omega = {self.omega:g} above the assignment's makespan J = {makespan:g}: "
                              f"lowered to J")
            self.omega = makespan

    def _violated(self, t: int, reason: str) -> None:
        log.error("t=%d: %s", t, reason)
        self._log(t, "invariant_violated", reason=reason)

    def _restart_omega(self, t: int, why: str, robots: list[str], quiet: bool = False) -> None:
        """Ω restarts from 0 (a bound of any state; the next round raises it to its reach bound): something
        (``why``) may have lowered the optimum, so no bound carried over stays a proof. ``quiet``: no
        `omega_reset` event when Ω was 0 already."""
        if not (quiet and self.omega <= 0):
            self._log(t, "omega_reset", reason=f"{why}: Omega restarts from the reach bound", robots=robots)
        self.omega = 0.0

    def _track_team(self, t: int, robots: list[Robot]) -> None:
        """Ω bounds the optimum of the robots that can take tasks; a robot more (one back from a
        failure or a deadlock) can lower that optimum, so Ω restarts from the reach bound."""
        team = frozenset(r.id for r in robots)
        if self._team is not None and not team <= self._team:
            self._restart_omega(t, "robots joined the team", sorted(team - self._team))
        self._team = team

    def _route_starts(self, t: int, robots: list[Robot]) -> dict[str, RouteStart]:
        """The route starts of robots whose first task is opened: its last errand, with the travel
        through its remaining errands as the remaining cost (a modified matrix), so the task stays
        first on that robot's route and out of the problem. One whose remaining errands it can no
        longer reach (on its graph with this round's occupied cells) hands the task back."""
        starts = {}
        for robot in robots:
            if not (robot.route and self.tasks[robot.route[0]].opened):
                continue
            task = self.tasks[robot.route[0]]
            robot.graph.set_occupied(c for c in self.occupied if c != robot.cell)
            remaining = walk_time(robot.graph, robot.cell, task.remaining)
            if np.isfinite(remaining):
                starts[robot.id] = RouteStart(task.errands[-1], remaining, modified=True, standing=robot.cell)
            else:
                robot.route.pop(0)
                self._unassign(task.id, t)
        return starts

    def _drop_unreachable(self, t: int, answered: list[Robot], costs: list[np.ndarray],
                          column: dict[str, int], starts: dict[str, RouteStart]) -> set[str]:
        """Robots give back tasks they can no longer reach; pool tasks nobody can reach are held
        for a later round, or rejected when nothing temporary (a deadlock, a missed reply) blocks them."""
        for robot, matrix in zip(answered, costs):
            for task_id in [task_id for task_id in robot.route[robot.id in starts:]
                            if not np.isfinite(matrix[0, column[task_id]])]:
                robot.route.remove(task_id)
                self._unassign(task_id, t)
        permanent = len(answered) == len(self.live_robots()) and all(r.parked_until <= t for r in answered)
        held = set()
        for task_id in list(self.unassigned):
            if any(np.isfinite(matrix[0, column[task_id]]) for matrix in costs):
                continue
            if permanent:
                self._reject(self.tasks[task_id], t, "unreachable: no robot can get to this cell")
                # An accepted task leaving the mission can lower the optimum, as a cancellation does.
                self._restart_omega(t, f"task {task_id} rejected as unreachable", [], quiet=True)
            else:
                self._log(t, "task_held", task=task_id, reason="unreachable this round")
            held.add(task_id)
        return held

    def _decide(self, problem: AssignmentProblem, previous: list[tuple[int, ...]], initial: bool,
                missing: list[str], floor: float | None = None) -> tuple[AssignmentResult, str, str]:
        """The assignment of `problem` (the robots that answered), and why.

        With robots `missing`, the problem is only part of the team's: its bounds prove nothing
        about the team, so Ω is left as it is, and the tsotan method defers a complete reassignment."""
        params = self.params
        budget = params.solve_time_limit_s
        partly = f" (no costs from {', '.join(missing)}: Omega kept)" if missing else ""
        if params.method == "greedy":
            self.counts["greedy"] += 1
            result = greedy_assign(problem, None if initial else previous)
            return result, "greedy", "greedy baseline appends each new task to the robot finishing first"
        if initial or params.method == "complete":
            lower = None if missing else (floor if initial else self.omega)
            result = solve(problem, mu=params.mu, time_limit_s=budget, lower=lower)
            if not missing:
                self.omega = max(self.omega, result.lower_bound) if not initial else \
                    max(result.lower_bound, floor or 0.0)
            if not initial:
                self.counts["complete"] += 1
            return result, "initial" if initial else "complete", (
                "initial assignment" if initial else "complete method reoptimizes at every reassignment") + partly
        partial = partial_assign(problem, previous, mu=params.mu, time_limit_s=budget)
        self.counts["partial"] += 1
        limit = params.gamma * self.omega
        if partial.makespan <= limit + 1e-9:
            return partial, "partial", f"O = {partial.makespan:g} <= gamma*Omega = {limit:g}"
        if missing:
            return partial, "partial", (f"O = {partial.makespan:g} > gamma*Omega = {limit:g}, complete reassignment "
                                        f"deferred: no costs from {', '.join(missing)}")
        complete = solve(problem, mu=params.mu, time_limit_s=budget, lower=self.omega, upper=partial.makespan,
                         hint=partial.routes)
        self.counts["complete"] += 1
        self.omega = max(self.omega, complete.lower_bound)
        best = complete if complete.makespan <= partial.makespan else partial
        return best, "complete", f"O = {partial.makespan:g} > gamma*Omega = {limit:g}"

    def _ask_background(self, t: int, problem: AssignmentProblem, tasks: list[str], answered: list[Robot],
                        result: AssignmentResult) -> None:
        """A complete reassignment its budget left without the μ-proof, while a longer solve is
        allowed (deciding ahead): its problem, to go on in the background (tsotan_dist/background.py)."""
        if self.background_limit_s <= self.params.solve_time_limit_s:
            return
        if result.makespan <= self.params.mu * self.omega + 1e-9:
            return          # proven: a longer solve cannot do better than μ
        self.background_request = BackgroundSolve(
            t, problem, tuple(robot.id for robot in answered), tuple(tasks), float(self.omega),
            float(result.makespan), tuple(tuple(route) for route in result.routes), self.params.mu,
            self.background_limit_s)

    def _weigh_background(self, t: int, problem: AssignmentProblem, position: dict[str, int],
                          answered: list[Robot], missing: list[str], in_force: list[tuple[int, ...]]
                          ) -> tuple[tuple[tuple[tuple[int, ...], ...], str] | None, dict | None]:
        """The background answer handed in, if any: when the state it was solved for still holds
        (see `_background_changed`), its bound raises Ω (`late_bound`, proved in the module
        docstring) and its routes — tasks done since dropped, tasks added since joined by partial
        reassignment, costed on this round's matrices — replace the plan in force (with the same
        tasks joined the same way) if their makespan is lower; ``in_force`` is that plan as task
        positions. Returns those routes (every task on one) and why, or None, and what was weighed
        (for the decision's `bounds` entry)."""
        if self.background_answer is None:
            return None, None
        job, answer = self.background_answer
        self.background_answer = None
        weighed = {"from_t": job.t, "omega": round(float(answer.lower_bound), 6),
                   "makespan_then": round(float(answer.makespan), 6)}
        why_not = self._background_changed(job, t, answered, missing)
        if why_not is None:
            self.omega = late_bound(self.omega, float(answer.lower_bound), t - job.t)
            routes = job.routes_by_robot(answer)
            theirs = [tuple(position[task_id] for task_id in routes[robot.id] if task_id in position)
                      for robot in answered]
            budget, mu = self.params.solve_time_limit_s, self.params.mu
            theirs_result = partial_assign(problem, theirs, mu=mu, time_limit_s=budget)
            ours_result = partial_assign(problem, in_force, mu=mu, time_limit_s=budget)
            weighed.update(makespan=round(float(theirs_result.makespan), 6),
                           in_force=round(float(ours_result.makespan), 6), omega_now=round(float(self.omega), 6))
            if theirs_result.makespan < ours_result.makespan - 1e-9:
                weighed["adopted"] = True
                self.background_verdict = weighed
                reason = (f"background complete reassignment from t={job.t}: J = {theirs_result.makespan:g} beats "
                          f"{ours_result.makespan:g} of the plan in force; Omega = max(Omega, "
                          f"{answer.lower_bound:g} - {t - job.t})")
                log.info("t=%d: %s", t, reason)
                self._log(t, "background_adopted", from_t=job.t, makespan=float(theirs_result.makespan),
                          in_force=float(ours_result.makespan), omega=float(self.omega))
                return (theirs_result.routes, reason), weighed
            why_not = (f"its J = {theirs_result.makespan:g} does not beat {ours_result.makespan:g} of the plan in "
                       f"force (its bound was taken: Omega = {self.omega:g})")
        weighed.update(adopted=False, why_not=why_not)
        self.background_verdict = weighed
        log.info("t=%d: background answer from t=%d discarded: %s", t, job.t, why_not)
        self._log(t, "background_discarded", from_t=job.t, reason=why_not)
        return None, weighed

    def _background_changed(self, job: BackgroundSolve, t: int, answered: list[Robot],
                            missing: list[str]) -> str | None:
        """Why the state a background solve started from no longer holds at t, or None if it does:
        the same team answered, and no robot failed, came back or deadlocked since."""
        if missing:
            return f"no costs from {', '.join(missing)}"
        for event in self.events:
            if event.t > job.t and event.kind in ("robot_failed", "robot_rejoined", "deadlock", "task_reopened"):
                return f"{event.kind.replace('_', ' ')}: {event.detail.get('robot')} at t={event.t}"
            if event.t > job.t and event.kind == "task_cancelled":   # the optimum may have dropped
                return f"task {event.detail['task']} cancelled at t={event.t}"
            if event.t > job.t and event.kind == "task_rejected" and event.detail["task"] in job.tasks:
                return f"task {event.detail['task']} rejected at t={event.t}"
        team, then = {robot.id for robot in answered}, set(job.robots)
        if team != then:
            return f"the team changed (joined: {sorted(team - then)}, gone: {sorted(then - team)})"
        return None

    def _plan(self, t: int) -> None:
        occupied = self.occupied
        agents = []
        for robot in self.live_robots():
            robot.graph.set_occupied(c for c in occupied if c != robot.cell)
            goals = tuple(cell for task_id in robot.route for cell in self.tasks[task_id].remaining)
            agents.append(PlanningAgent(robot.id, robot.graph, robot.cell, goals, robot.spec.radius))
        if not agents:
            return
        paths = self.planner.plan(agents, self.params.planning_window)
        for agent, path in zip(agents, paths):
            robot = self.robots[agent.id]
            robot.plan, robot.plan_t = list(path), t


def _progress_state(task: Task) -> dict:
    """A task's errands and progress for a checkpoint, when it has more than one errand or was handed back."""
    if not task.chained and not task.restarts:
        return {}
    return {"errands": [list(c) for c in task.errands], "reached": list(task.reached), "restarts": list(task.restarts)}
