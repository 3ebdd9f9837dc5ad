"""Decisions beside execution: the fleet keeps moving while the next window is decided.

In lockstep (the default without a wall clock) the mission stops at each
window end while the policy decides. Deciding *ahead* instead, the decision
for the window that starts at t' (the current window's end) is computed while
the robots execute the plan in force: a `fork` of the policy is advanced along
that plan to t' — the plan is collision-free and checked for h ≥ T_e
timesteps, so the state at t' is known — and decides there, in the
background (`ThreadedDecisions`), or at once with its wall time charged in
timesteps (`ChargedDecisions`, the simulator's model of it). It starts as
late as it can while still finishing in time — 1.5 times the longest of
the last few decisions, in ticks, plus one, at most T_e before t' (T_e
before any decision was timed) — so that
it sees as many of the tasks released meanwhile as it can. Its assignment
solves get half of a window's time, T_e × tick_s / 2, when that is less than
`solve_time_limit_s` (they are anytime: at their budget they return their best
assignment with its proven bound).

At t' the decision is spliced in if the robots are where it assumed (every
report on plan, nobody lost or back). A decision not ready by t', or made
from a state that did not come true, leaves every robot standing where it is
at t' (a fleet standing still is always collision-free) until one made from
the real state is ready: those are **late ticks**. A robot lost or back
holds the fleet at once, as its plan may assume the lost robot moving, and a
decision from the real state is made.

Why Ω stays a proof. The fork's Ω is a bound for the state it decided from.
When it is spliced in at t', the real state is that state plus the tasks
released since the fork was made; more tasks never lower the optimum, so Ω
still bounds it. When it is spliced in k ticks late, the fleet stood still
for those k ticks: the state is the same one (plus new tasks), so Ω holds
without subtracting k, and the next window's Ω − T_e counts from the splice.
Tasks released after the fork was made join the pool and the next decision.

A complete reassignment that needs longer than its budget (it came back
without its μ-proof) goes on in the background: the splice that puts the
fork's decision in force starts the same solve, with the time until the
fork for the window after next starts (`BACKGROUND_WINDOWS`; at most
`solve_time_limit_s`), from the state the fork
decided from (the fleet stood in it while the splice was late), in a process
of its own (`ThreadedDecisions`; `background.SolverProcess`) or at once with
its wall time charged in ticks (`ChargedDecisions`). One runs at a time. Its
answer is handed to the next fork made after it is back, which weighs it
(`TsotanPolicy._weigh_background`: still valid? bound taken as
max(Ω, Ω_bg − elapsed), routes adopted if better); counts go into the
result's `clock.background`.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable, Protocol

from .assignment import AssignmentResult
from .background import BackgroundSolve, SolverProcess
from .coords import Coord
from .policy import Event, TsotanPolicy

log = logging.getLogger("tsotan.realtime")


class DecisionRunner(Protocol):
    """Where a forked decision runs; `tick_s` converts its runtime into ticks for the lead."""

    tick_s: float

    def start(self, t: int, decide) -> None:
        """Run `decide()` (it returns its computation time) for a decision started at tick t."""
        ...

    def ready(self, t: int) -> bool:
        """Whether the decision started last is finished by tick t."""
        ...

    def wait(self) -> None:
        """Block until the decision started last is finished."""
        ...

    def start_solve(self, t: int, job: BackgroundSolve) -> None:
        """Start a background solve at tick t (one at a time)."""
        ...

    def solved(self, t: int) -> AssignmentResult | None:
        """The background solve's answer if it is back by tick t (once), else None."""
        ...

    def close(self) -> None:
        """The mission is over: drop a background solve still running."""
        ...


class ThreadedDecisions:
    """The decision runs in a thread of its own while the mission loop goes on ticking."""

    def __init__(self, tick_s: float) -> None:
        if not tick_s > 0:
            raise ValueError(f"deciding ahead in real time needs tick_s > 0, got {tick_s!r}")
        self.tick_s = tick_s
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._solver = SolverProcess()    # a process: a solve in a thread would hold the GIL against the clock

    def start(self, t: int, decide) -> None:
        def run() -> None:
            try:
                decide()
            except BaseException as error:   # noqa: BLE001 - re-raised in the mission loop by wait/ready
                self._error = error
        self._thread = threading.Thread(target=run, name=f"decision@{t}", daemon=True)
        self._thread.start()

    def ready(self, t: int) -> bool:
        done = self._thread is None or not self._thread.is_alive()
        if done:
            self._raise()
        return done

    def wait(self) -> None:
        if self._thread is not None:
            self._thread.join()
        self._raise()

    def _raise(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    def start_solve(self, t: int, job: BackgroundSolve) -> None:
        self._solver.submit(job)

    def solved(self, t: int) -> AssignmentResult | None:
        return self._solver.answer()

    def close(self) -> None:
        self._solver.close()


class ChargedDecisions:
    """The simulator's model: the decision runs at once, and is ready ceil(runtime / step_s) ticks later.

    A background solve too runs at once, timed on `clock`, and is back ceil(its time / step_s)
    ticks later."""

    def __init__(self, step_s: float, clock: Callable[[], float] = time.perf_counter) -> None:
        if not step_s > 0:
            raise ValueError(f"step_s must be > 0, got {step_s!r}")
        self.tick_s = step_s
        self.clock = clock
        self._ready_at = -1
        self._solved: tuple[int, AssignmentResult] | None = None

    def start(self, t: int, decide) -> None:
        self._ready_at = t + math.ceil(decide() / self.tick_s)

    def ready(self, t: int) -> bool:
        return t >= self._ready_at

    def wait(self) -> None:
        return None

    def start_solve(self, t: int, job: BackgroundSolve) -> None:
        began = self.clock()
        answer = job.solve()
        self._solved = (t + math.ceil((self.clock() - began) / self.tick_s), answer)

    def solved(self, t: int) -> AssignmentResult | None:
        if self._solved is None or t < self._solved[0]:
            return None
        answer, self._solved = self._solved[1], None
        return answer

    def close(self) -> None:
        self._solved = None


RUNTIMES_KEPT = 8      # decisions the lead is sized on
SOLVE_SHARE = 0.5      # of the time before the splice, what the assignment solves may take
MIN_SOLVE_S = 0.05
# A background solve's answer is meant for the fork of the window this many windows after it starts
# (the next fork starts about when it does): an answer much older than that is for a state long gone
# (tasks done, robots elsewhere), and its bound is worth that much less.
BACKGROUND_WINDOWS = 2


@dataclass
class _Pending:
    fork: TsotanPolicy
    target: int            # the timestep it decides for
    events_from: int       # the fork's events from here on are its decision's
    valid: bool = True     # every robot did what the fork assumed
    spent_s: float = 0.0
    answer: bool = False   # a background answer was handed to the fork


class AheadDecisions:
    """Drives the policy's window-end decisions ahead of time (see the module docstring)."""

    def __init__(self, policy: TsotanPolicy, runner: DecisionRunner, background: bool = True) -> None:
        self.policy = policy
        self.runner = runner
        self.background_solves = background     # False: an unproven complete reassignment stays as it is
        self.pending: _Pending | None = None
        self.late_ticks = 0
        self.strayed_ticks = 0      # of which: re-deciding, the robots not where the decision assumed (late, lost)
        self._runtimes_s: deque[float] = deque(maxlen=RUNTIMES_KEPT)
        # The background solve (one at a time) and its answer until a spliced decision weighed it.
        self.solving: BackgroundSolve | None = None
        self.answer: tuple[BackgroundSolve, AssignmentResult] | None = None
        self.background = {"started": 0, "adopted": 0, "discarded": 0, "gained": 0.0}

    @property
    def horizon(self) -> int:
        return self.policy.params.execution_horizon

    def lead(self) -> int:
        """How many ticks before the window's end a decision starts: the longest of the last few
        decisions, with half of it again and a tick to spare (decisions grow with the open tasks);
        a whole window before any decision was timed."""
        if not self._runtimes_s:
            return self.horizon        # nothing known yet: as early as possible
        longest = max(self._runtimes_s)
        ticks = math.ceil(1.5 * longest / self.runner.tick_s) + 1
        return max(1, min(self.horizon, ticks))

    def after_step(self, t: int, cells: dict[str, Coord], urgent: bool) -> bool:
        """Called once the policy took in timestep t; returns True when a decision was spliced in."""
        if self.solving is not None:
            answer = self.runner.solved(t)
            if answer is not None:
                self.answer, self.solving = (self.solving, answer), None
        pending = self.pending
        if pending is not None and (urgent or self._strayed(pending.fork, t, cells)):
            pending.valid = False
        if urgent:
            # The plan in force may assume a robot that is gone: everybody stands still from now on.
            if pending is not None:
                pending.target = min(pending.target, t)
            else:
                self._start(t, t)
        if self.pending is None:
            target = self.policy.window_start + self.horizon
            if t >= target - self.lead():
                self._start(t, max(target, t))
        pending = self.pending
        if pending is None or t < pending.target:
            return False
        if not self.runner.ready(t):
            self._hold(t, strayed=not pending.valid)
            return False
        if not pending.valid:
            # Made from a state that did not come true: decide again from the real one, which is t's.
            self._start(t, t)
            pending = self.pending
            if not self.runner.ready(t):
                self._hold(t, strayed=True)
                return False
        self.pending = None
        self.policy.adopt(pending.fork, pending.events_from, shift=t - pending.target)
        self._runtimes_s.append(pending.spent_s)
        self._background(t, pending)
        return True

    def finish(self) -> None:
        """The mission is over: let a decision still running end before its cost source and planner go;
        a background solve still running is dropped."""
        if self.pending is not None:
            self.runner.wait()
            self.pending = None
        self.runner.close()

    def _background(self, t: int, spliced: _Pending) -> None:
        """After a splice: count the background answer the decision weighed, and start the solve it
        asked for (from the state it decided from, which the fleet stood in while the splice was late)."""
        fork = spliced.fork
        if spliced.answer and fork.background_answer is None:
            verdict = fork.background_verdict or {}
            if verdict.get("adopted"):
                self.background["adopted"] += 1
                self.background["gained"] += verdict["in_force"] - verdict["makespan"]
            else:
                self.background["discarded"] += 1
            self.answer = None
        job = fork.background_request
        if job is None or self.solving is not None or self.answer is not None:
            return
        job = dataclasses.replace(job, t=t)
        self.runner.start_solve(t, job)
        self.solving = job
        self.background["started"] += 1
        detail = {"robots": len(job.robots), "tasks": len(job.tasks), "makespan": job.upper, "omega": job.omega,
                  "time_limit_s": job.time_limit_s}
        log.info("t=%d: complete reassignment unproven within its budget (J = %g, Omega = %g): solving it in the "
                 "background for up to %g s", t, job.upper, job.omega, job.time_limit_s)
        self.policy.events.append(Event(t, "background_started", detail))

    @staticmethod
    def _strayed(fork: TsotanPolicy, t: int, cells: dict[str, Coord]) -> bool:
        """Whether a robot the fork counts on is not where it assumed at t: along the plan in force
        up to the timestep it decides for, standing still after."""
        for robot in fork.live_robots():
            assumed = robot.path[t] if t < len(robot.path) else robot.cell
            if robot.id in cells and cells[robot.id] != assumed:
                return True
        return False

    def _start(self, t: int, target: int) -> None:
        fork = self.policy.fork()
        # Its solves get a share of a window's time; the rest is for the gather and the paths. (The lead
        # then grows to fit a decision that takes its whole budget.)
        budget_s = max(MIN_SOLVE_S, SOLVE_SHARE * self.horizon * self.runner.tick_s)
        if budget_s < fork.params.solve_time_limit_s:
            # A complete reassignment this budget leaves unproven may go on in the background (one at a time).
            if self.background_solves and self.solving is None and self.answer is None:
                fork.background_limit_s = min(fork.params.solve_time_limit_s, self._background_s())
            fork.params = dataclasses.replace(fork.params, solve_time_limit_s=budget_s)
        fork.background_answer = self.answer
        # Advance the fork along the plan in force to the timestep it decides for.
        for step in range(t + 1, target + 1):
            fork.observe(step, {robot.id: fork.planned_cell(robot.id, step) for robot in fork.live_robots()})
        pending = _Pending(fork, target, len(fork.events), answer=self.answer is not None)

        def decide() -> float:
            pending.spent_s = fork.end_window(target)
            return pending.spent_s

        self.pending = pending
        self.runner.start(t, decide)

    def _background_s(self) -> float:
        """A background solve's time: it starts at a window's start and must be back before the fork
        for the window `BACKGROUND_WINDOWS` later starts (`lead` ticks before that window's end)."""
        ticks = BACKGROUND_WINDOWS * self.horizon - self.lead() - 1
        return max(ticks, 0) * self.runner.tick_s

    def _hold(self, t: int, strayed: bool) -> None:
        self.policy.stand_still(t)
        self.late_ticks += 1
        self.strayed_ticks += strayed
