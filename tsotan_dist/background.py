"""A complete reassignment that needs longer than its window's budget, solved beside the mission.

Deciding ahead (tsotan_dist/realtime.py), a window's assignment solves get
only part of a window's time. When a complete reassignment comes back from
that budget without its μ-proof, the policy hands its problem over as a
`BackgroundSolve`: the same solve with the full `solve_time_limit_s`, from
the state it was made at (timestep `t`). Its answer is weighed at a later
window end (`TsotanPolicy` does that, see its `_weigh_background`).

On a wall clock the solve runs in a `SolverProcess` (a process of its own:
the solvers are largely Python, and in a thread they would hold the GIL
against the ticking clock). Run as ``python -m tsotan_dist.background`` it is
that process: pickled jobs in on stdin, pickled answers out on stdout; it
runs at a lower priority (`NICENESS`) than the mission's processes.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import threading
from dataclasses import dataclass

from .assignment import AssignmentProblem, AssignmentResult, solve


NICENESS = 10   # the solver process's priority, below the mission's


@dataclass(frozen=True)
class BackgroundSolve:
    """The complete reassignment of the state at timestep `t`: row i of `problem` is robot
    `robots[i]`, column k + 1 is task `tasks[k]`; `omega` is Ω there (a proven lower bound),
    `upper` and `hint` the best assignment the window's budget found."""

    t: int
    problem: AssignmentProblem
    robots: tuple[str, ...]
    tasks: tuple[str, ...]
    omega: float
    upper: float
    hint: tuple[tuple[int, ...], ...]
    mu: float
    time_limit_s: float

    def solve(self) -> AssignmentResult:
        return solve(self.problem, mu=self.mu, time_limit_s=self.time_limit_s, lower=self.omega,
                     upper=self.upper, hint=self.hint)

    def routes_by_robot(self, answer: AssignmentResult) -> dict[str, list[str]]:
        """The answer's routes as task ids, by robot id."""
        return {robot: [self.tasks[k - 1] for k in route] for robot, route in zip(self.robots, answer.routes)}


def late_bound(omega: float, proven: float, elapsed: int) -> float:
    """Ω after adopting a bound `proven` for the state `elapsed` timesteps ago (TsotanPolicy's
    docstring proves it): the optimum can have fallen by at most the elapsed timesteps."""
    return max(omega, proven - elapsed)


class SolverProcess:
    """One background solve at a time, in a child process started at the first job."""

    def __init__(self) -> None:
        self._child: subprocess.Popen | None = None
        self._thread: threading.Thread | None = None
        self._answer: AssignmentResult | None = None
        self._error: BaseException | None = None

    def submit(self, job: BackgroundSolve) -> None:
        if self.busy:
            raise RuntimeError("a background solve is already running")
        self._answer = self._error = None
        # Starting the child, sending the job (megabytes of matrices at fleet scale) and waiting for
        # the answer all happen in this thread, so the caller never blocks on the pipe.
        self._thread = threading.Thread(target=self._exchange, args=(job,), name=f"background@{job.t}", daemon=True)
        self._thread.start()

    @property
    def busy(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def answer(self) -> AssignmentResult | None:
        """The answer once it came back (then None until the next job); a failed solve raises here."""
        if self.busy or self._thread is None:
            return None
        self._thread = None
        if self._error is not None:
            error, self._error = self._error, None
            raise error
        return self._answer

    def close(self) -> None:
        """End the child (a solve still running is dropped)."""
        if self._child is not None:
            self._child.kill()
            self._child.wait()
            for pipe in (self._child.stdin, self._child.stdout):
                pipe.close()
            self._child = None

    def _exchange(self, job: BackgroundSolve) -> None:
        try:
            if self._child is None:
                self._child = subprocess.Popen([sys.executable, "-m", "tsotan_dist.background"],
                                               stdin=subprocess.PIPE, stdout=subprocess.PIPE)
            child = self._child
            pickle.dump(job, child.stdin, protocol=pickle.HIGHEST_PROTOCOL)
            child.stdin.flush()
            status, payload = pickle.load(child.stdout)
        except (OSError, EOFError, pickle.UnpicklingError, AttributeError) as error:
            # AttributeError: the child was closed under us (the mission ended).
            self._error = RuntimeError(f"background solver process failed: {error}")
            return
        if status == "ok":
            self._answer = payload
        else:
            self._error = RuntimeError(f"background solve failed: {payload}")


def serve() -> None:
    """The child's loop: a job in, its answer (or the error) out, until stdin closes."""
    import traceback

    # Opportunistic work: the mission (coordinator and robots, on the same cores) goes first.
    os.nice(NICENESS)
    jobs = os.fdopen(os.dup(0), "rb")
    answers = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)          # anything a solver prints goes to stderr, never into the answers
    while True:
        try:
            job = pickle.load(jobs)
        except EOFError:
            return
        try:
            reply = ("ok", job.solve())
        except Exception:   # noqa: BLE001 - reported to the mission, which raises it
            reply = ("error", traceback.format_exc(limit=3))
        pickle.dump(reply, answers, protocol=pickle.HIGHEST_PROTOCOL)
        answers.flush()


if __name__ == "__main__":
    serve()
