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
that process: jobs in on stdin, answers out on stdout, each one frame of a
JSON header and raw little-endian float64 matrices (`write_frame` /
`read_frame`: no pickle, nothing in a frame can run code); it runs at a lower
priority (`NICENESS`) than the mission's processes.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import threading
from dataclasses import dataclass
from typing import BinaryIO

import numpy as np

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

    def to_frame(self) -> tuple[dict, list[np.ndarray]]:
        header = {"t": self.t, "robots": list(self.robots), "tasks": list(self.tasks), "omega": self.omega,
                  "upper": self.upper, "hint": [list(route) for route in self.hint], "mu": self.mu,
                  "time_limit_s": self.time_limit_s, "idle_cost": list(self.problem.idle_cost)}
        return header, list(self.problem.costs)

    @classmethod
    def from_frame(cls, header: dict, matrices: list[np.ndarray]) -> BackgroundSolve:
        problem = AssignmentProblem(tuple(matrices), tuple(header["idle_cost"]))
        return cls(int(header["t"]), problem, tuple(header["robots"]), tuple(header["tasks"]),
                   float(header["omega"]), float(header["upper"]), tuple(tuple(r) for r in header["hint"]),
                   float(header["mu"]), float(header["time_limit_s"]))


def _result_header(result: AssignmentResult) -> dict:
    return {"routes": [list(map(int, route)) for route in result.routes], "makespan": float(result.makespan),
            "sum_of_costs": float(result.sum_of_costs), "lower_bound": float(result.lower_bound),
            "optimal": bool(result.optimal), "runtime_s": float(result.runtime_s), "method": result.method}


def _result_from_header(header: dict) -> AssignmentResult:
    return AssignmentResult(tuple(tuple(route) for route in header["routes"]), header["makespan"],
                            header["sum_of_costs"], header["lower_bound"], header["optimal"], header["runtime_s"],
                            header["method"])


_LENGTH = struct.Struct("<I")


def write_frame(stream: BinaryIO, header: dict, matrices: list[np.ndarray] = ()) -> None:
    """One frame: the JSON header's length and text (with the matrices' shapes), then each matrix's bytes."""
    arrays = [np.ascontiguousarray(m, dtype="<f8") for m in matrices]
    text = json.dumps({**header, "shapes": [list(a.shape) for a in arrays]}).encode()
    stream.write(_LENGTH.pack(len(text)) + text)
    for array in arrays:
        stream.write(array.tobytes())
    stream.flush()


def read_frame(stream: BinaryIO) -> tuple[dict, list[np.ndarray]]:
    """A frame written by `write_frame`; EOFError at the end of the stream or inside a frame."""
    def exactly(size: int) -> bytes:
        data = stream.read(size)
        if len(data) != size:
            raise EOFError("the stream ended inside a frame")
        return data

    (length,) = _LENGTH.unpack(exactly(_LENGTH.size))
    header = json.loads(exactly(length))
    matrices = []
    for shape in header.pop("shapes"):
        rows, cols = (int(side) for side in shape)
        matrices.append(np.frombuffer(exactly(rows * cols * 8), dtype="<f8").reshape(rows, cols))
    return header, matrices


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
            write_frame(child.stdin, *job.to_frame())
            reply, _ = read_frame(child.stdout)
        except (OSError, EOFError, ValueError, AttributeError) as error:
            # AttributeError: the child was closed under us (the mission ended).
            self._error = RuntimeError(f"background solver process failed: {error}")
            return
        if "error" in reply:
            self._error = RuntimeError(f"background solve failed: {reply['error']}")
        else:
            self._answer = _result_from_header(reply)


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
            job = BackgroundSolve.from_frame(*read_frame(jobs))
        except EOFError:
            return
        try:
            reply = _result_header(job.solve())
        except Exception:   # noqa: BLE001 - reported to the mission, which raises it
            reply = {"error": traceback.format_exc(limit=3)}
        write_frame(answers, reply)


if __name__ == "__main__":
    serve()
