"""The Start-Kit's output file (v2.1.2 ``Input_Output_Format.md``): what a run did, in its own terms.

`RunLog` is filled by the rules engine as the run goes; `to_json` lays it out with the Start-Kit's keys so
that its tools (PlanViz, ``--evaluationMode``) can read it. Paths are comma-separated action letters
(``T`` = the implicit wait of a timed-out step), schedules are comma-separated ``timestep:task`` changes,
``start`` is [row, col, heading letter] and a task is [id, revealed at, [row1, col1, row2, col2, ...]].
``sumOfCost`` (listed in the format, absent from v2.1.2's writer) is the sum of the per-robot costs whose
maximum is ``makespan``: timesteps a robot spent with a task to do.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..paths.heading import HEADINGS
from .problem import LorrProblem

ACTION_MODEL = "MAPF_T"
VERSION = "2024 LoRR"


@dataclass
class RunLog:
    """Everything the output file reports, appended to by the rules engine."""

    team_size: int
    actual: list[list[str]] = field(default_factory=list)        # per robot, one letter per timestep
    planned: list[list[str]] = field(default_factory=list)
    planner_times: list[float] = field(default_factory=list)
    errors: list[tuple[int, int, int, str]] = field(default_factory=list)          # robot1, robot2, t, what
    actual_schedule: list[list[tuple[int, int]]] = field(default_factory=list)     # per robot (t, task)
    planner_schedule: list[list[tuple[int, int]]] = field(default_factory=list)
    schedule_errors: list[tuple[int, int, int, int, str]] = field(default_factory=list)  # task, r1, r2, t, what
    events: list[tuple[int, int, int, int]] = field(default_factory=list)          # t, robot, task, errands done
    tasks: list[tuple[int, int, tuple[int, ...]]] = field(default_factory=list)    # id, revealed at, cells
    finished: int = 0
    timeouts: int = 0
    costs: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        for name in ("actual", "planned", "actual_schedule", "planner_schedule"):
            if not getattr(self, name):
                setattr(self, name, [[] for _ in range(self.team_size)])
        if not self.costs:
            self.costs = [0] * self.team_size


def _joined_schedule(changes: list[tuple[int, int]]) -> str:
    return ",".join(f"{t}:{task}" for t, task in changes)


def to_json(problem: LorrProblem, log: RunLog, headings: list[int] | None = None) -> dict:
    """The output file's object, keys in the Start-Kit's order (full detail, its ``--outputScreen 1``)."""
    cols = problem.map.cols
    headings = headings or [0] * problem.team_size
    return {
        "actionModel": ACTION_MODEL,
        "version": VERSION,
        "teamSize": problem.team_size,
        "numTaskFinished": log.finished,
        "sumOfCost": sum(log.costs),
        "makespan": max(log.costs, default=0),
        "numPlannerErrors": len(log.errors),
        "numScheduleErrors": len(log.schedule_errors),
        "numEntryTimeouts": log.timeouts,
        "start": [[cell // cols, cell % cols, HEADINGS[h]] for cell, h in zip(problem.starts, headings)],
        "actualPaths": [",".join(path) for path in log.actual],
        "plannerPaths": [",".join(path) for path in log.planned],
        "plannerTimes": log.planner_times,
        "errors": [[r1, r2, t, what] for r1, r2, t, what in log.errors],
        "actualSchedule": [_joined_schedule(s) for s in log.actual_schedule],
        "plannerSchedule": [_joined_schedule(s) for s in log.planner_schedule],
        "scheduleErrors": [[task, r1, r2, t, what] for task, r1, r2, t, what in log.schedule_errors],
        "events": [list(event) for event in log.events],
        "tasks": [[tid, revealed, [v for cell in cells for v in divmod(cell, cols)]] for tid, revealed, cells in log.tasks],
    }
