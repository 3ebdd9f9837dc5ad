"""Reading a LoRR instance: the problem JSON, its MovingAI map, agents file and tasks file.

Files follow the Start-Kit v2.1.2 readers: lines starting with ``#`` are comments anywhere; the first other
line is a count; then one entry per line, cells written ``row * width + col`` and, for tasks, the errands of
one task separated by commas (the 2023 format has one errand per line, the 2024 format several). The agents
file may hold more starts than ``teamSize``: the first ``teamSize`` are used. Paths in the problem JSON are
relative to the JSON's folder. The horizon comes from a ``simulation_time.json`` beside the problem's folder
(keyed by the problem's file stem), when there is one.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

OBSTACLES = "@T"
FREE = ".ES"


class LorrError(ValueError):
    """A LoRR input that cannot be used; its message is one line naming the file and the fault."""


@dataclass(frozen=True)
class LorrMap:
    """A grid: ``free[cell]`` for cell = row * cols + col."""

    name: str
    rows: int
    cols: int
    free: np.ndarray

    def cell(self, row: int, col: int) -> int:
        return row * self.cols + col

    def row_col(self, cell: int) -> tuple[int, int]:
        return divmod(cell, self.cols)

    @property
    def size(self) -> int:
        return self.rows * self.cols


@dataclass(frozen=True)
class LorrProblem:
    """One instance: map, robot starts (all facing east, as the Start-Kit starts them) and the task lines."""

    name: str
    map: LorrMap
    starts: tuple[int, ...]
    tasks: tuple[tuple[int, ...], ...]
    num_tasks_reveal: float
    version: str
    horizon: int | None
    task_limit: int | None = None     # makespan mode: only tasks 0 .. task_limit - 1 are ever revealed
    pool: int | None = None           # makespan mode: the revealed pool's size, instead of LoRR's

    @property
    def team_size(self) -> int:
        return len(self.starts)

    @property
    def pool_size(self) -> int:
        """Tasks kept revealed: the Start-Kit stores ``numTasksReveal * teamSize`` in an int (truncated)."""
        return self.pool if self.pool is not None else int(self.num_tasks_reveal * self.team_size)

    def may_reveal(self, task_id: int) -> bool:
        """Whether task ``task_id`` exists (every id in LoRR's lifelong setting; the first N in makespan mode)."""
        return self.task_limit is None or task_id < self.task_limit

    def task_line(self, task_id: int) -> tuple[int, ...]:
        """Task k is line k mod m of the task file."""
        return self.tasks[task_id % len(self.tasks)]


def _data_lines(path: Path) -> list[tuple[int, str]]:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise LorrError(f"cannot read {path}: {error.strerror}") from None
    except UnicodeDecodeError:
        raise LorrError(f"{path} is not a text file") from None
    return [(number, line.strip()) for number, line in enumerate(text.splitlines(), 1)
            if line.strip() and not line.lstrip().startswith("#")]


def read_map(path: str | Path) -> LorrMap:
    """A MovingAI map (``type``, ``height``, ``width``, ``map`` header; ``@ T`` obstacles, ``. E S`` free)."""
    path = Path(path)
    lines = _data_lines(path)
    header: dict[str, str] = {}
    body_at = None
    for index, (number, line) in enumerate(lines):
        if line == "map":
            body_at = index + 1
            break
        key, _, value = line.partition(" ")
        header[key] = value.strip()
    if body_at is None:
        raise LorrError(f"{path}: no 'map' line (not a MovingAI map)")
    try:
        rows, cols = int(header["height"]), int(header["width"])
    except (KeyError, ValueError):
        raise LorrError(f"{path}: the header needs integer 'height' and 'width'") from None
    if rows < 1 or cols < 1:
        raise LorrError(f"{path}: height and width must be positive")
    body = lines[body_at:]
    if len(body) < rows:
        raise LorrError(f"{path}: {rows} map rows announced, {len(body)} found")
    free = np.zeros(rows * cols, dtype=bool)
    for row, (number, line) in enumerate(body[:rows]):
        if len(line) < cols:
            raise LorrError(f"{path}: line {number} has {len(line)} cells, the width is {cols}")
        for col, char in enumerate(line[:cols]):
            if char in FREE:
                free[row * cols + col] = True
            elif char not in OBSTACLES:
                raise LorrError(f"{path}: line {number} column {col + 1}: unknown map symbol {char!r}")
    free.setflags(write=False)
    return LorrMap(path.stem, rows, cols, free)


def _count_and_entries(path: Path, what: str) -> tuple[int, list[tuple[int, str]]]:
    lines = _data_lines(path)
    if not lines:
        raise LorrError(f"{path}: empty {what} file")
    number, first = lines[0]
    try:
        count = int(first.split(",")[0])
    except ValueError:
        raise LorrError(f"{path}: line {number}: the first line must be the number of {what}, got {first!r}") from None
    if count < 0:
        raise LorrError(f"{path}: line {number}: negative number of {what}")
    entries = lines[1:]
    if len(entries) < count:
        raise LorrError(f"{path}: {count} {what} announced, {len(entries)} found")
    return count, entries[:count]


def _cells(path: Path, number: int, text: str, grid: LorrMap) -> tuple[int, ...]:
    try:
        cells = tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise LorrError(f"{path}: line {number}: expected comma-separated cell numbers, got {text!r}") from None
    if not cells:
        raise LorrError(f"{path}: line {number}: no cell")
    for cell in cells:
        if not 0 <= cell < grid.size:
            raise LorrError(f"{path}: line {number}: cell {cell} is outside the {grid.rows}x{grid.cols} map")
        if not grid.free[cell]:
            row, col = grid.row_col(cell)
            raise LorrError(f"{path}: line {number}: cell {cell} (row {row}, col {col}) is an obstacle")
    return cells


def read_agents(path: str | Path, grid: LorrMap, team_size: int) -> tuple[int, ...]:
    """The first ``team_size`` start cells of an agents file; two robots may not start on one cell."""
    path = Path(path)
    count, entries = _count_and_entries(path, "agents")
    if count < team_size:
        raise LorrError(f"{path}: {count} agents in the file, teamSize asks for {team_size}")
    starts = []
    seen: dict[int, int] = {}
    for index, (number, text) in enumerate(entries[:team_size]):
        cells = _cells(path, number, text, grid)
        if cells[0] in seen:
            raise LorrError(f"{path}: line {number}: agents {seen[cells[0]]} and {index} start on cell {cells[0]}")
        seen[cells[0]] = index
        starts.append(cells[0])
    return tuple(starts)


def read_tasks(path: str | Path, grid: LorrMap) -> tuple[tuple[int, ...], ...]:
    """Every task line: one errand (2023 format) or several in visiting order (2024 format)."""
    path = Path(path)
    count, entries = _count_and_entries(path, "tasks")
    if count == 0:
        raise LorrError(f"{path}: no task")
    return tuple(_cells(path, number, text, grid) for number, text in entries)


def find_horizon(problem_path: Path) -> int | None:
    """T of this problem in a ``simulation_time.json`` beside its folder (or in it), keyed by the file stem."""
    for folder in (problem_path.parent.parent, problem_path.parent):
        table = folder / "simulation_time.json"
        if table.is_file():
            try:
                data = json.loads(table.read_text(encoding="utf-8"))
            except (OSError, json.JSONDecodeError) as error:
                raise LorrError(f"{table}: not readable JSON ({error})") from None
            value = data.get(problem_path.stem) if isinstance(data, dict) else None
            if value is not None:
                if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                    raise LorrError(f"{table}: {problem_path.stem} must be a positive integer, got {value!r}")
                return value
    return None


def _field(data: dict, key: str, kind, path: Path):
    if key not in data:
        raise LorrError(f"{path}: missing property {key!r}")
    value = data[key]
    if kind is int and (not isinstance(value, int) or isinstance(value, bool)):
        raise LorrError(f"{path}: {key!r} must be an integer, got {value!r}")
    if kind is str and not isinstance(value, str):
        raise LorrError(f"{path}: {key!r} must be a string, got {value!r}")
    return value


def load_problem(path: str | Path) -> LorrProblem:
    """Read a problem JSON and every file it names."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise LorrError(f"cannot read {path}: {error.strerror}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise LorrError(f"{path} is not valid JSON: {error}") from None
    if not isinstance(data, dict):
        raise LorrError(f"{path}: a LoRR problem is a JSON object")
    team_size = _field(data, "teamSize", int, path)
    if team_size < 1:
        raise LorrError(f"{path}: 'teamSize' must be positive")
    reveal = data.get("numTasksReveal", 1)
    if isinstance(reveal, bool) or not isinstance(reveal, (int, float)) or not math.isfinite(reveal) or reveal <= 0:
        raise LorrError(f"{path}: 'numTasksReveal' must be a positive number, got {reveal!r}")
    base = path.parent
    grid = read_map(base / _field(data, "mapFile", str, path))
    starts = read_agents(base / _field(data, "agentFile", str, path), grid, team_size)
    tasks = read_tasks(base / _field(data, "taskFile", str, path), grid)
    if int(reveal * team_size) < 1:
        raise LorrError(f"{path}: numTasksReveal x teamSize reveals no task")
    return LorrProblem(path.stem, grid, starts, tasks, float(reveal), str(data.get("version", "")),
                       find_horizon(path))


def makespan_problem(problem: LorrProblem, tasks: int, reveal: bool) -> LorrProblem:
    """The first ``tasks`` task lines (taken cyclically, as LoRR numbers them): all revealed at t = 0, or
    with ``reveal`` LoRR's way (the pool kept at its size while tasks remain). TSOTAN's makespan setting."""
    if tasks < 1:
        raise LorrError(f"--tasks must be a positive number, got {tasks}")
    return replace(problem, task_limit=tasks, pool=None if reveal else tasks)
