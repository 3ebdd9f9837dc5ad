"""An independent replay of a Start-Kit output file against its problem (``tsotan lorr-check``).

It shares nothing with the rules engine but the problem reader and the motion primitives. From the problem's
starts (checked against ``start``) it replays ``actualPaths`` step by step and reports every forward move into
an obstacle or off the grid, every vertex conflict (two robots in one cell) and every edge conflict (two
robots swapping cells). A step where every robot's action is ``T`` is a timed-out step (the Start-Kit then
updates no task); their number must equal ``numEntryTimeouts``. When ``plannerPaths`` are given, a step whose
planned actions are valid must have been executed as planned, and one whose planned actions are invalid must
have been executed as all-wait; the invalid steps must number ``numPlannerErrors``.

When ``actualSchedule`` is given it replays the tasks too, in LoRR's order at each timestep t >= 1 after the
move: the schedule changes of t (each assigned task revealed and not finished, no task on two robots, a robot
whose task is opened keeps it), then every robot standing on its task's next errand advances it (the task is
finished at its last errand and the robot is free), then the pool is refilled to ``int(numTasksReveal *
teamSize)`` tasks, task k being line k mod m. The recount of finished tasks must equal ``numTaskFinished``,
and ``events`` and ``tasks``, when given, must equal the replay's. Without a schedule, tasks cannot be
recounted (the best-known files of larger instances carry only ``start`` and ``actualPaths``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..paths.heading import HEADINGS, HeadingGrid
from .problem import LorrError, LorrProblem

MAX_LISTED = 20


@dataclass
class CheckReport:
    steps: int
    errors: list[str] = field(default_factory=list)
    error_count: int = 0
    recount: int | None = None            # None: no schedule to recount from
    claimed: int | None = None
    timeouts: int = 0
    notes: list[str] = field(default_factory=list)

    def error(self, message: str) -> None:
        self.error_count += 1
        if len(self.errors) < MAX_LISTED:
            self.errors.append(message)

    @property
    def ok(self) -> bool:
        return self.error_count == 0


def _paths(data: dict, key: str, team: int) -> list[list[str]] | None:
    if key not in data:
        return None
    paths = data[key]
    if not isinstance(paths, list) or len(paths) != team or not all(isinstance(p, str) for p in paths):
        raise LorrError(f"{key!r} must be a list of {team} strings")
    return [p.split(",") if p else [] for p in paths]


def _schedule(data: dict, team: int) -> list[list[tuple[int, int]]] | None:
    if "actualSchedule" not in data:
        return None
    rows = data["actualSchedule"]
    if not isinstance(rows, list) or len(rows) != team:
        raise LorrError(f"'actualSchedule' must be a list of {team} strings")
    out = []
    for robot, text in enumerate(rows):
        changes = []
        for part in (text.split(",") if text else []):
            try:
                t, task = part.split(":")
                changes.append((int(t), int(task)))
            except ValueError:
                raise LorrError(f"actualSchedule of robot {robot}: {part!r} is not timestep:task") from None
        out.append(changes)
    return out


def _int_field(data: dict, key: str) -> int | None:
    value = data.get(key)
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def _step(grid: HeadingGrid, cells, headings, actions, timestep: int) -> tuple[list, list, list[str]]:
    """Next cells and headings, and the faults of this set of actions (empty when valid)."""
    faults: list[str] = []
    nxt_cells, nxt_headings = list(cells), list(headings)
    for robot, action in enumerate(actions):
        state = grid.step(cells[robot], headings[robot], action) if len(action) == 1 and action in "FRCWT" else "bad"
        if state == "bad":
            faults.append(f"t={timestep} robot {robot}: unknown action {action!r}")
        elif state is None:
            faults.append(f"t={timestep} robot {robot}: unallowed move (forward from cell {cells[robot]} "
                          f"facing {HEADINGS[headings[robot]]} leaves the grid or enters an obstacle)")
        else:
            nxt_cells[robot], nxt_headings[robot] = state
    occupied: dict[int, int] = {}
    for robot, cell in enumerate(nxt_cells):
        if cell in occupied:
            faults.append(f"t={timestep} vertex conflict: robots {occupied[cell]} and {robot} in cell {cell}")
        occupied[cell] = robot
    moving = {(cells[r], nxt_cells[r]): r for r in range(len(cells)) if cells[r] != nxt_cells[r]}
    for (a, b), robot in moving.items():
        other = moving.get((b, a))
        if other is not None and robot < other:
            faults.append(f"t={timestep} edge conflict: robots {robot} and {other} swap cells {a} and {b}")
    return nxt_cells, nxt_headings, faults


class _TaskReplay:
    """LoRR's task rules, replayed from the actual schedule."""

    def __init__(self, problem: LorrProblem, report: CheckReport) -> None:
        self.problem, self.report = problem, report
        self.next_id = 0
        self.ongoing: dict[int, list] = {}        # id -> [cells, errands done]
        self.current = [-1] * problem.team_size
        self.finished = 0
        self.events: list[list[int]] = []
        self.tasks: list[list] = []
        self.reveal(0)

    def reveal(self, t: int) -> None:
        while len(self.ongoing) < self.problem.pool_size and self.problem.may_reveal(self.next_id):
            cells = self.problem.task_line(self.next_id)
            self.ongoing[self.next_id] = [cells, 0]
            cols = self.problem.map.cols
            self.tasks.append([self.next_id, t, [v for c in cells for v in divmod(c, cols)]])
            self.next_id += 1

    def update(self, t: int, changes: dict[int, int], cells: list[int]) -> None:
        proposed = list(self.current)
        for robot, task in changes.items():
            proposed[robot] = task
        holder: dict[int, int] = {}
        for robot, task in enumerate(proposed):
            now = self.current[robot]
            if now != -1 and self.ongoing[now][1] > 0 and task != now:
                self.report.error(f"t={t} schedule: robot {robot} leaves task {now}, which it has opened")
            if task == -1:
                continue
            if task not in self.ongoing:
                state = "not revealed yet" if task >= self.next_id else "already finished"
                self.report.error(f"t={t} schedule: robot {robot} is given task {task}, {state}")
                proposed[robot] = -1
                continue
            if task in holder:
                self.report.error(f"t={t} schedule: task {task} is given to robots {holder[task]} and {robot}")
                proposed[robot] = -1
                continue
            holder[task] = robot
        self.current = proposed
        for robot, task in enumerate(self.current):
            if task == -1:
                continue
            entry = self.ongoing[task]
            if cells[robot] == entry[0][entry[1]]:
                entry[1] += 1
                if entry[1] == len(entry[0]):
                    del self.ongoing[task]
                    self.current[robot] = -1
                    self.finished += 1
                self.events.append([t, robot, task, entry[1]])
        self.reveal(t)


def check_output(problem: LorrProblem, data: dict) -> CheckReport:
    """Replay ``data`` (a parsed output file) on ``problem``; structural faults raise `LorrError`."""
    if not isinstance(data, dict):
        raise LorrError("an output file is a JSON object")
    team = problem.team_size
    if data.get("teamSize") != team:
        raise LorrError(f"teamSize is {data.get('teamSize')!r}, the problem has {team} robots")
    if data.get("actionModel", "MAPF_T") != "MAPF_T":
        raise LorrError(f"actionModel {data.get('actionModel')!r} is not MAPF_T")
    actual = _paths(data, "actualPaths", team)
    if actual is None:
        raise LorrError("no 'actualPaths'")
    steps = len(actual[0]) if actual else 0
    if any(len(p) != steps for p in actual):
        raise LorrError("the actualPaths do not all have the same number of actions")
    report = CheckReport(steps=steps, claimed=_int_field(data, "numTaskFinished"))
    starts = data.get("start")
    if not isinstance(starts, list) or len(starts) != team:
        raise LorrError(f"'start' must list {team} [row, col, heading] entries")
    cols = problem.map.cols
    cells, headings = list(problem.starts), [0] * team
    for robot, entry in enumerate(starts):
        if not (isinstance(entry, list) and len(entry) == 3 and entry[2] in HEADINGS):
            raise LorrError(f"start of robot {robot} is {entry!r}, not [row, col, heading]")
        if entry[0] * cols + entry[1] != problem.starts[robot]:
            report.error(f"robot {robot} starts at {entry[:2]}, the agents file says cell {problem.starts[robot]}")
        headings[robot] = HEADINGS.index(entry[2])
    planned = _paths(data, "plannerPaths", team)
    if planned is not None and any(len(p) != steps for p in planned):
        raise LorrError("plannerPaths and actualPaths have different lengths")
    schedule = _schedule(data, team)
    replay = _TaskReplay(problem, report) if schedule is not None else None
    pending = [{} for _ in range(steps + 2)]
    for robot, changes in enumerate(schedule or []):
        for t, task in changes:
            if not 1 <= t <= steps:
                report.error(f"robot {robot}: schedule change at t={t}, outside 1..{steps}")
            else:
                pending[t][robot] = task
    grid = HeadingGrid(problem.map.free, problem.map.rows, problem.map.cols)
    planner_invalid = 0
    for t in range(steps):
        actions = [path[t] for path in actual]
        timed_out = all(a == "T" for a in actions)
        report.timeouts += timed_out
        if planned is not None and not timed_out:
            wanted = [path[t] for path in planned]
            if wanted != actions:
                _, _, faults = _step(grid, cells, headings, wanted, t + 1)
                if not faults and "T" not in wanted:
                    report.error(f"t={t + 1}: the planned actions are valid but were not executed")
                elif any(a not in "WT" for a in actions):
                    report.error(f"t={t + 1}: the planned actions are invalid but the robots did not all wait")
                if faults or "T" in wanted:
                    planner_invalid += 1
        cells, headings, faults = _step(grid, cells, headings, actions, t + 1)
        for fault in faults:
            report.error(fault)
        if replay is not None and not timed_out:
            replay.update(t + 1, pending[t + 1], cells)
    claimed_timeouts = _int_field(data, "numEntryTimeouts")
    if claimed_timeouts is not None and claimed_timeouts != report.timeouts:
        report.error(f"numEntryTimeouts is {claimed_timeouts}, the paths have {report.timeouts} timed-out steps")
    claimed_errors = _int_field(data, "numPlannerErrors")
    if planned is not None and claimed_errors is not None and claimed_errors != planner_invalid:
        report.error(f"numPlannerErrors is {claimed_errors}, the replay finds {planner_invalid} invalid planned steps")
    if replay is None:
        report.notes.append("no actualSchedule: tasks finished cannot be recounted; moves checked only")
        return report
    report.recount = replay.finished
    if report.claimed is not None and report.claimed != replay.finished:
        report.error(f"numTaskFinished is {report.claimed}, the replay counts {replay.finished}")
    if "events" in data and [list(e) for e in data["events"]] != replay.events:
        report.error(f"events differ from the replay's ({len(data['events'])} given, {len(replay.events)} replayed)")
    if "tasks" in data and [list(x) for x in data["tasks"]] != replay.tasks:
        report.error(f"tasks differ from the replay's ({len(data['tasks'])} given, {len(replay.tasks)} revealed)")
    return report
