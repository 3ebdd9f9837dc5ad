"""Mission pictures: a finished mission (a ``tsotan.result/1`` dict) as a PNG or GIF.

Obstacles are black and free cells white; robots are discs of their own
radius (in cells) in distinct colours, trailing their recent path; tasks are
stars, grey while pending, in the colour of the robot they are assigned to,
and hollow once done; rejected tasks are small grey crosses; a failed robot
gets a black X from the timestep it failed. A task of several errands is
drawn as its chain: a dashed line through its errands, the star on the next
errand to reach, dots on the later ones and rings on those already reached
(progress as the result records it: after a restart, the last robot's), the
hollow star on its last errand once done.

A band under the map is the legend: what the symbols mean (pending or
assigned task, done, rejected, failed robot), then each robot's colour and id
(at most `LEGEND_MAX_LINES` lines; the rest are counted, "+N more"). On
pictures with cells of at least `ID_MIN_CELL_PX` pixels each disc also
carries its robot's id (its number, for ids ``r<number>``), as on the page.

One figure is built per picture; the map is drawn once as a background and
only the moving artists are updated and redrawn frame by frame.
"""

from __future__ import annotations

import colorsys
import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle
from PIL import Image

from .coords import Coord, as_coord
from .maps import GridMap, MapError

SCHEMA = "tsotan.result/1"
# A power of two, so that pixels / DPI inches is exact in binary floating point
# and the canvas comes out exactly as many pixels as asked.
DPI = 64
POINTS_PER_PIXEL = 72 / DPI
TITLE_PX = 24
TARGET_PX = 600  # the longer side of the map, for the default cell size
MAX_FRAMES = 300
TRAIL_STEPS = 10

LEGEND_LINE_PX = 16      # one line of the legend band
LEGEND_MAX_LINES = 3
ID_MIN_CELL_PX = 24      # smaller discs carry no id (it would not be readable; the legend names the colours)
LEGEND_KEYS = (("pending", "task"), ("done", "done"), ("rejected", "rejected"), ("failed", "failed robot"))

PENDING_GREY = "#9a9a9a"
REJECTED_GREY = "#7a7a7a"


class RenderError(ValueError):
    """A result dict that cannot be drawn (wrong schema, missing or malformed fields)."""


# -- the mission, as the renderer reads it -------------------------------------------

@dataclass(frozen=True)
class RobotTrack:
    id: str
    radius: float
    path: tuple[Coord, ...]
    failed_at: int | None
    # (failed, rejoined) timesteps of each failure it came back from (the result's events)
    outages: tuple[tuple[int, int], ...] = ()

    def cell_at(self, t: int) -> Coord:
        """Where the robot is at timestep ``t``: a robot that stopped keeps its last cell."""
        return self.path[min(t, len(self.path) - 1)]

    def has_failed(self, t: int) -> bool:
        """Failed at t: for good from ``failed_at``, or during a failure it later came back from."""
        if self.failed_at is not None and t >= self.failed_at:
            return True
        return any(down <= t < back for down, back in self.outages)

    @property
    def last_timestep(self) -> int:
        return len(self.path) - 1


@dataclass(frozen=True)
class TaskTrack:
    id: str
    cell: Coord | None  # None: a rejected task that names no cell on the map
    released_at: int
    status: str
    completed_at: int | None
    completed_by: str | None
    # (timestep, robot id or None) in time order: who the task is assigned to from then on.
    assignments: tuple[tuple[int, str | None], ...]
    cancelled_at: int | None = None
    errands: tuple[Coord, ...] = ()               # a task of several errands: all of them (first one ``cell``)
    reached: tuple[int | None, ...] = ()          # the timestep each errand was reached, None: not (yet)

    def reached_by(self, t: int) -> int:
        """How many of its errands were reached by timestep ``t``."""
        return sum(1 for when in self.reached if when is not None and when <= t)

    def state_at(self, t: int) -> tuple[str, str | None]:
        """``("hidden"|"rejected"|"pending"|"assigned"|"done"|"cancelled", robot id or None)`` at ``t``."""
        if t < self.released_at:
            return "hidden", None
        if self.status == "rejected":
            return "rejected", None
        if self.cancelled_at is not None and t >= self.cancelled_at:
            return "cancelled", None
        if self.completed_at is not None and t >= self.completed_at:
            return "done", self.completed_by
        holder = None
        for since, robot in self.assignments:
            if since <= t:
                holder = robot
        return ("assigned", holder) if holder is not None else ("pending", None)


@dataclass(frozen=True)
class Mission:
    grid: GridMap
    robots: tuple[RobotTrack, ...]
    tasks: tuple[TaskTrack, ...]
    method: str
    makespan: int | None

    @property
    def horizon(self) -> int:
        """The last timestep worth drawing."""
        ends = [robot.last_timestep for robot in self.robots]
        ends += [task.completed_at for task in self.tasks if task.completed_at is not None]
        ends += [task.released_at for task in self.tasks]
        if self.makespan is not None:
            ends.append(self.makespan)
        return max(ends, default=0)

    @classmethod
    def from_result(cls, result: dict) -> Mission:
        """Check ``result`` against the ``tsotan.result/1`` shape and read what the renderer needs."""
        if not isinstance(result, dict):
            raise RenderError("a result must be a JSON object")
        schema = result.get("schema")
        if schema != SCHEMA:
            raise RenderError(f"schema is {schema!r}, expected {SCHEMA!r}")
        grid = _read_grid(result.get("map"))
        robots = tuple(_read_robot(grid, i, robot) for i, robot in enumerate(_list(result, "robots")))
        outages = _outages(result.get("events"))
        robots = tuple(dataclasses.replace(robot, outages=outages[robot.id]) if robot.id in outages else robot
                       for robot in robots)
        ids = [robot.id for robot in robots]
        if len(set(ids)) != len(ids):
            raise RenderError("robot ids must be unique")
        events = _assignment_events(result.get("events"))
        tasks = tuple(_read_task(grid, set(ids), i, task, events)
                      for i, task in enumerate(_list(result, "tasks")))
        makespan = result.get("makespan")
        return cls(grid, robots, tasks, str(result.get("method", "")),
                   _timestep(makespan, "makespan") if makespan is not None else None)


def _list(result: dict, key: str) -> list:
    value = result.get(key)
    if not isinstance(value, list):
        raise RenderError(f"{key!r} must be a list")
    return value


def _timestep(value, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise RenderError(f"{where} must be a timestep (an integer >= 0), got {value!r}")
    return value


def _cell(grid: GridMap, value, where: str) -> Coord:
    try:
        cell = as_coord(value)
    except ValueError as error:
        raise RenderError(f"{where}: {error}") from None
    if not grid.in_bounds(cell):
        raise RenderError(f"{where}: cell {list(cell)} is outside the {grid.width}x{grid.height} map")
    return cell


def _read_grid(value) -> GridMap:
    if not isinstance(value, dict) or not isinstance(value.get("rows"), list) \
            or not all(isinstance(row, str) for row in value["rows"]):
        raise RenderError("'map' must be an object with 'rows', a list of strings")
    try:
        grid = GridMap(tuple(value["rows"]))
    except MapError as error:
        raise RenderError(f"map: {error}") from None
    for key, actual in (("width", grid.width), ("height", grid.height)):
        if key in value and value[key] != actual:
            raise RenderError(f"map.{key} is {value[key]!r} but the rows say {actual}")
    return grid


def _read_robot(grid: GridMap, index: int, robot) -> RobotTrack:
    where = f"robots[{index}]"
    if not isinstance(robot, dict):
        raise RenderError(f"{where} must be an object")
    robot_id = robot.get("id")
    if not isinstance(robot_id, str) or not robot_id:
        raise RenderError(f"{where}.id must be a non-empty string")
    radius = robot.get("radius", 0.3)
    if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not 0 < radius < math.inf:
        raise RenderError(f"{where}.radius must be a positive number, got {radius!r}")
    path = robot.get("path")
    if not isinstance(path, list) or not path:
        raise RenderError(f"{where}.path must be a non-empty list of cells")
    cells = tuple(_cell(grid, cell, f"{where}.path[{t}]") for t, cell in enumerate(path))
    failed_at = robot.get("failed_at")
    if failed_at is not None:
        failed_at = _timestep(failed_at, f"{where}.failed_at")
        # The contract has the path end at failed_at; never draw motion after it.
        cells = cells[:failed_at + 1]
    return RobotTrack(robot_id, float(radius), cells, failed_at)


def _outages(events) -> dict[str, tuple[tuple[int, int], ...]]:
    """Per robot, each (failed, rejoined) pair of its ``robot_failed`` / ``robot_rejoined`` events."""
    down: dict[str, int] = {}
    found: dict[str, list[tuple[int, int]]] = {}
    for event in events if isinstance(events, list) else []:
        if not isinstance(event, dict) or not isinstance(event.get("t"), int):
            continue
        robot = str(event.get("robot"))
        if event.get("type") == "robot_failed":
            down[robot] = event["t"]
        elif event.get("type") == "robot_rejoined" and robot in down:
            found.setdefault(robot, []).append((down.pop(robot), event["t"]))
    return {robot: tuple(spans) for robot, spans in found.items()}


def _assignment_events(events) -> dict[str, list[tuple[int, str | None]]]:
    """Per task id, the ``assigned`` events of an optional top-level ``events`` list."""
    by_task: dict[str, list[tuple[int, str | None]]] = {}
    if events is None:
        return by_task
    if not isinstance(events, list):
        raise RenderError("'events' must be a list when present")
    for index, event in enumerate(events):
        if not isinstance(event, dict):
            raise RenderError(f"events[{index}] must be an object")
        if event.get("type", event.get("kind")) != "assigned":
            continue
        t = _timestep(event.get("t"), f"events[{index}].t")
        by_task.setdefault(str(event.get("task")), []).append((t, event.get("robot")))
    return by_task


def _read_task(grid: GridMap, robot_ids: set[str], index: int, task,
               events: dict[str, list[tuple[int, str | None]]]) -> TaskTrack:
    where = f"tasks[{index}]"
    if not isinstance(task, dict):
        raise RenderError(f"{where} must be an object")
    task_id = str(task.get("id", index))
    status = task.get("status")
    if not isinstance(status, str):
        raise RenderError(f"{where}.status must be a string")
    if status == "rejected":
        # A rejected task may be anything a submitter sent, even off the map: drawn only if it is a cell on it.
        try:
            cell = as_coord(task.get("cell"))
        except ValueError:
            cell = None
        cell = cell if cell is not None and grid.in_bounds(cell) else None
    else:
        cell = _cell(grid, task.get("cell"), f"{where}.cell")
    released_at = _timestep(task.get("released_at", 0), f"{where}.released_at")
    completed_at = task.get("completed_at")
    if completed_at is not None:
        completed_at = _timestep(completed_at, f"{where}.completed_at")
    completed_by = task.get("completed_by")
    for key, robot in (("completed_by", completed_by), ("assigned_to", task.get("assigned_to"))):
        if robot is not None and robot not in robot_ids:
            raise RenderError(f"{where}.{key} names unknown robot {robot!r}")
    cancelled_at = task.get("cancelled_at") if status == "cancelled" else None
    if cancelled_at is not None:
        cancelled_at = _timestep(cancelled_at, f"{where}.cancelled_at")
    # A rejected task is drawn at its cell alone (its errands may be anything a submitter sent).
    errands, reached = _read_errands(grid, task, where) if "errands" in task and status != "rejected" else ((), ())
    return TaskTrack(task_id, cell, released_at, status, completed_at, completed_by,
                     _assignments(task, released_at, completed_by, events.get(task_id)), cancelled_at,
                     errands, reached)


def _read_errands(grid: GridMap, task: dict, where: str) -> tuple[tuple[Coord, ...], tuple[int | None, ...]]:
    """A task's ``errands``: each ``{"cell": [x, y], "reached_at": t or null}``."""
    errands = task["errands"]
    if not isinstance(errands, list) or not errands:
        raise RenderError(f"{where}.errands must be a non-empty list")
    cells, reached = [], []
    for k, errand in enumerate(errands):
        if not isinstance(errand, dict):
            raise RenderError(f"{where}.errands[{k}] must be an object")
        cells.append(_cell(grid, errand.get("cell"), f"{where}.errands[{k}].cell"))
        when = errand.get("reached_at")
        reached.append(None if when is None else _timestep(when, f"{where}.errands[{k}].reached_at"))
    return tuple(cells), tuple(reached)


def _assignments(task: dict, released_at: int, completed_by: str | None,
                 events: list[tuple[int, str | None]] | None) -> tuple[tuple[int, str | None], ...]:
    """Who holds the task when: from events, else ``assigned_to``, else its ``completed_by`` robot."""
    if events:
        return tuple(sorted(events, key=lambda event: event[0]))
    if task.get("assigned_to") is not None:
        since = task.get("assigned_at", released_at)
        return ((_timestep(since, f"task {task.get('id')!r} assigned_at"), task["assigned_to"]),)
    if completed_by is not None:
        return ((released_at, completed_by),)
    return ()


# -- drawing ----------------------------------------------------------------------------

def default_cell_px(width: int, height: int) -> int:
    """Pixels per cell so that the longer side is about ``TARGET_PX`` (a 50x50 map: 12 px a cell)."""
    return max(1, min(40, round(TARGET_PX / max(width, height))))


def image_size(width: int, height: int, cell_px: int, legend_lines: int = 0) -> tuple[int, int]:
    """``(width, height)`` in pixels of a picture of a ``width`` x ``height`` map: the map plus a title band
    (and a legend band of ``legend_lines`` lines)."""
    return width * cell_px, height * cell_px + TITLE_PX + legend_lines * LEGEND_LINE_PX


def robot_label(robot_id: str) -> str:
    """What a disc says: ``r12`` -> ``12`` (as on the page), any other id as it is."""
    return robot_id[1:] if robot_id[:1] == "r" and robot_id[1:].isdigit() else robot_id


@dataclass(frozen=True)
class LegendEntry:
    kind: str            # a LEGEND_KEYS kind, "robot", or "more"
    label: str
    line: int
    x_px: float


def legend_layout(robot_ids: list[str], width_px: int) -> tuple[int, list[LegendEntry]]:
    """The legend's lines and entries, left to right: the symbols' keys, then every robot (its colour and
    id) while they fit in `LEGEND_MAX_LINES` lines, then "+N more" for the robots left out."""
    char_px = LEGEND_LINE_PX * 0.36          # a monospace character at the legend's font size
    width = lambda label: 12 + len(label) * char_px + 8   # marker, label, gap
    items = [(kind, label) for kind, label in LEGEND_KEYS] + [("robot", robot_id) for robot_id in robot_ids]
    entries, line, x = [], 0, 4.0
    for index, (kind, label) in enumerate(items):
        rest = len(items) - index - 1
        if x > 4.0 and x + width(label) > width_px and line < LEGEND_MAX_LINES - 1:
            line, x = line + 1, 4.0
        # The last line: this item, and room for "+N more" if any follow, or "+N more" in its place.
        if line == LEGEND_MAX_LINES - 1 and x + width(label) + (width(f"+{rest} more") if rest else 0) > width_px:
            entries.append(LegendEntry("more", f"+{rest + 1} more", line, x))
            break
        entries.append(LegendEntry(kind, label, line, x))
        x += width(label)
    return line + 1, entries


GOLDEN_ANGLE_DEG = 137.508
ROBOT_SATURATION, ROBOT_LIGHTNESS = 0.70, 0.42


def robot_colours(count: int) -> list[tuple[float, float, float, float]]:
    """Distinct colours, none of them grey or black (those mean pending tasks and failure): the robot
    at index i (robots in the result's order) gets hue i x the golden angle, as on `tsotan view`'s
    page (``hsl(h, 70%, 42%)``), so a robot has one colour in both and keeps it as robots are added."""
    return [(*colorsys.hls_to_rgb((i * GOLDEN_ANGLE_DEG % 360) / 360, ROBOT_LIGHTNESS, ROBOT_SATURATION), 1.0)
            for i in range(count)]


@dataclass(frozen=True)
class Rendering:
    """What was written: the file, its size in pixels, how many frames, and the timestep stride."""

    path: Path
    size: tuple[int, int]
    frames: int
    every: int


class _Scene:
    """One figure with one artist per thing drawn; ``show(t)`` moves them to timestep ``t``."""

    def __init__(self, mission: Mission, cell_px: int, whole_paths: bool) -> None:
        self.mission = mission
        grid = mission.grid
        width_px = grid.width * cell_px
        legend_lines, legend = legend_layout([robot.id for robot in mission.robots], width_px)
        width_px, height_px = image_size(grid.width, grid.height, cell_px, legend_lines)
        self.size = (width_px, height_px)
        self.figure = Figure(figsize=(width_px / DPI, height_px / DPI), dpi=DPI, facecolor="white")
        self.canvas = FigureCanvasAgg(self.figure)
        legend_px = legend_lines * LEGEND_LINE_PX
        axes = self.figure.add_axes((0, legend_px / height_px, 1, grid.height * cell_px / height_px))
        axes.set_axis_off()
        axes.imshow(grid.passable(), cmap="gray", vmin=0, vmax=1, interpolation="nearest",
                    extent=(-0.5, grid.width - 0.5, grid.height - 0.5, -0.5))
        axes.set_xlim(-0.5, grid.width - 0.5)
        axes.set_ylim(grid.height - 0.5, -0.5)
        # Left-aligned with the counter first, so that a narrow picture still shows the timestep.
        self.title = self.figure.text(4 / width_px, 1 - TITLE_PX / 2 / height_px, "", ha="left", va="center",
                                      fontsize=TITLE_PX * 0.55 * POINTS_PER_PIXEL, family="monospace")
        cell_pt = cell_px * POINTS_PER_PIXEL
        self.whole_paths = whole_paths
        self.colour = dict(zip((r.id for r in mission.robots), robot_colours(len(mission.robots))))
        self._draw_legend(legend, legend_px, width_px, height_px)

        self.trails, self.discs, self.crosses, self.labels = [], [], [], []
        for robot in mission.robots:
            colour = self.colour[robot.id]
            trail = Line2D([], [], color=colour, alpha=0.75 if whole_paths else 0.45,
                           linewidth=max(1.0, 0.22 * cell_pt), solid_capstyle="round",
                           solid_joinstyle="round", zorder=2)
            axes.add_line(trail)
            disc = Circle(robot.path[0], robot.radius, facecolor=colour, edgecolor="black",
                          linewidth=max(0.5, 0.06 * cell_pt), zorder=5)
            axes.add_patch(disc)
            cross = Line2D([], [], linestyle="none", marker="x", color="black",
                           markersize=2 * robot.radius * cell_pt * 1.1,
                           markeredgewidth=max(1.0, 0.12 * cell_pt), zorder=6)
            axes.add_line(cross)
            self.trails.append(trail)
            self.discs.append(disc)
            self.crosses.append(cross)
            if cell_px >= ID_MIN_CELL_PX:
                label = axes.text(*robot.path[0], robot_label(robot.id), ha="center", va="center", color="white",
                                  fontsize=min(0.9, 2.4 * robot.radius / max(1, len(robot_label(robot.id))))
                                  * cell_pt, fontweight="bold", zorder=7, clip_on=True)
                self.labels.append(label)
            if whole_paths:
                start = Line2D([robot.path[0][0]], [robot.path[0][1]], linestyle="none", marker="s",
                               markersize=0.5 * cell_pt, markerfacecolor="none", markeredgecolor=colour,
                               markeredgewidth=max(1.0, 0.1 * cell_pt), zorder=3)
                axes.add_line(start)

        star = (0.8 * cell_pt) ** 2
        empty = np.empty((0, 2))
        self.open_tasks = axes.scatter(empty[:, 0], empty[:, 1], s=star, marker="*", edgecolors="black",
                                       linewidths=max(0.5, 0.05 * cell_pt), zorder=4)
        self.done_tasks = axes.scatter(empty[:, 0], empty[:, 1], s=star, marker="*", facecolors="none",
                                       linewidths=max(1.0, 0.1 * cell_pt), zorder=4)
        self.rejected_tasks = axes.scatter(empty[:, 0], empty[:, 1], s=(0.4 * cell_pt) ** 2, marker="x",
                                           color=REJECTED_GREY, linewidths=max(1.0, 0.08 * cell_pt), zorder=4)
        # Tasks of several errands: their chains, their errands still ahead and those reached.
        self.chains = LineCollection([], linestyles="dashed", linewidths=max(0.8, 0.08 * cell_pt), alpha=0.7,
                                     zorder=3)
        axes.add_collection(self.chains)
        self.ahead = axes.scatter(empty[:, 0], empty[:, 1], s=(0.35 * cell_pt) ** 2, marker="o", edgecolors="black",
                                  linewidths=max(0.5, 0.04 * cell_pt), zorder=4)
        self.reached = axes.scatter(empty[:, 0], empty[:, 1], s=(0.45 * cell_pt) ** 2, marker="o", facecolors="none",
                                    linewidths=max(1.0, 0.08 * cell_pt), zorder=4)

        # Blitting: the map is drawn once and kept as a background; only the moving artists are redrawn.
        self.axes = axes
        self.moving = sorted([*self.trails, *self.discs, *self.crosses, *self.labels, self.open_tasks, self.done_tasks,
                              self.rejected_tasks, self.chains, self.ahead, self.reached],
                             key=lambda artist: artist.get_zorder())
        for artist in (*self.moving, self.title):
            artist.set_animated(True)
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(self.figure.bbox)

    def _draw_legend(self, entries: list[LegendEntry], legend_px: int, width_px: int, height_px: int) -> None:
        """The legend band (static: drawn once, with the map, into the background)."""
        size_pt = LEGEND_LINE_PX * 0.6 * POINTS_PER_PIXEL
        markers = {"pending": dict(marker="*", markerfacecolor=PENDING_GREY, markeredgecolor="black"),
                   "done": dict(marker="*", markerfacecolor="none", markeredgecolor="#333333"),
                   "rejected": dict(marker="x", markeredgecolor=REJECTED_GREY),
                   "failed": dict(marker="x", markeredgecolor="black", markeredgewidth=2)}
        for entry in entries:
            y = (legend_px - (entry.line + 0.5) * LEGEND_LINE_PX) / height_px
            x = entry.x_px / width_px
            if entry.kind == "robot":
                style = dict(marker="o", markerfacecolor=self.colour[entry.label], markeredgecolor="black")
            else:
                style = markers.get(entry.kind)
            if style is not None:
                self.figure.add_artist(Line2D([x + 5 / width_px], [y], transform=self.figure.transFigure,
                                              linestyle="none", markersize=size_pt, **style))
            self.figure.text(x + (12 if style is not None else 0) / width_px, y, entry.label, ha="left",
                             va="center", fontsize=size_pt, family="monospace")

    def show(self, t: int) -> Image.Image:
        mission = self.mission
        for label, robot in zip(self.labels, mission.robots):
            label.set_position(robot.cell_at(t))
        for robot, trail, disc, cross in zip(mission.robots, self.trails, self.discs, self.crosses):
            first = 0 if self.whole_paths else max(0, t - TRAIL_STEPS)
            visited = robot.path[first:min(t, robot.last_timestep) + 1]
            trail.set_data([c[0] for c in visited], [c[1] for c in visited])
            cell = robot.cell_at(t)
            disc.set_center(cell)
            if robot.has_failed(t):
                cross.set_data([cell[0]], [cell[1]])
            else:
                cross.set_data([], [])

        open_cells, open_colours, done_cells, done_colours, rejected_cells = [], [], [], [], []
        chains, chain_colours, ahead, ahead_colours, reached, reached_colours = [], [], [], [], [], []
        for task in mission.tasks:
            state, robot = task.state_at(t)
            colour = self.colour.get(robot, to_rgba(PENDING_GREY))
            if state == "rejected" and task.cell is not None:
                rejected_cells.append(task.cell)
            elif state == "done":
                done_cells.append(task.errands[-1] if task.errands else task.cell)
                done_colours.append(colour)
            elif state in ("pending", "assigned") and task.errands:
                # The chain, with the star on the next errand to reach: progress moves the star along.
                progress = min(task.reached_by(t), len(task.errands) - 1)
                chains.append(task.errands)
                chain_colours.append(colour)
                open_cells.append(task.errands[progress])
                open_colours.append(colour)
                ahead += task.errands[progress + 1:]
                ahead_colours += [colour] * (len(task.errands) - progress - 1)
                reached += task.errands[:progress]
                reached_colours += [colour] * progress
            elif state in ("pending", "assigned"):
                open_cells.append(task.cell)
                open_colours.append(colour)
        self.chains.set_segments([np.array(chain, dtype=float) for chain in chains])
        self.chains.set_colors(chain_colours)
        _place(self.ahead, ahead)
        self.ahead.set_facecolors(ahead_colours)
        _place(self.reached, reached)
        self.reached.set_edgecolors(reached_colours)
        _place(self.open_tasks, open_cells)
        self.open_tasks.set_facecolors(open_colours)
        _place(self.done_tasks, done_cells)
        self.done_tasks.set_edgecolors(done_colours)
        _place(self.rejected_tasks, rejected_cells)

        done = sum(task.state_at(t)[0] == "done" for task in mission.tasks)
        accepted = sum(task.status != "rejected" for task in mission.tasks)
        failed = sum(robot.has_failed(t) for robot in mission.robots)
        text = f"t = {t}/{mission.horizon}  done {done}/{accepted}"
        if failed:
            text += f"  failed {failed}"
        if mission.method:
            text += f"  ({mission.method})"
        self.title.set_text(text)

        self.canvas.restore_region(self.background)
        for artist in self.moving:
            self.axes.draw_artist(artist)
        self.figure.draw_artist(self.title)
        return Image.fromarray(np.asarray(self.canvas.buffer_rgba())[..., :3].copy())


def _place(collection, cells: list[Coord]) -> None:
    collection.set_offsets(np.array(cells, dtype=float).reshape(-1, 2))


def frame_timesteps(horizon: int, every: int) -> list[int]:
    """Timesteps drawn with stride ``every``: 0, every, 2*every, ... and always the last one."""
    steps = list(range(0, horizon + 1, every))
    if steps[-1] != horizon:
        steps.append(horizon)
    return steps


def stride_for(horizon: int, every: int = 1, max_frames: int = MAX_FRAMES) -> int:
    """The smallest stride >= ``every`` that keeps the frame count within ``max_frames``."""
    if every < 1 or max_frames < 2:
        raise ValueError("every must be >= 1 and max_frames >= 2")
    stride = max(every, math.ceil((horizon + 1) / max_frames))
    while len(frame_timesteps(horizon, stride)) > max_frames:
        stride += 1
    return stride


def render_png(result: dict, path: str | Path, cell_px: int | None = None) -> Rendering:
    """Draw the final state with each robot's whole path as a line."""
    mission = Mission.from_result(result)
    scene = _Scene(mission, _cell_px(mission, cell_px), whole_paths=True)
    scene.show(mission.horizon).save(path, format="PNG")
    return Rendering(Path(path), scene.size, 1, 1)


def render_gif(result: dict, path: str | Path, fps: float = 8, cell_px: int | None = None,
               every: int = 1, max_frames: int = MAX_FRAMES) -> Rendering:
    """One frame per ``every``-th timestep; ``every`` grows if the mission would need more than ``max_frames``."""
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps!r}")
    mission = Mission.from_result(result)
    stride = stride_for(mission.horizon, every, max_frames)
    scene = _Scene(mission, _cell_px(mission, cell_px), whole_paths=False)
    frames = [_to_palette(scene.show(t)) for t in frame_timesteps(mission.horizon, stride)]
    frame_ms = max(20, round(1000 / fps))
    # Hold the final state a moment before the loop starts again.
    durations = [frame_ms] * (len(frames) - 1) + [max(frame_ms, 1500)]
    frames[0].save(path, format="GIF", save_all=True, append_images=frames[1:], duration=durations,
                   loop=0, disposal=1)
    return Rendering(Path(path), scene.size, len(frames), stride)


def _cell_px(mission: Mission, cell_px: int | None) -> int:
    if cell_px is None:
        return default_cell_px(mission.grid.width, mission.grid.height)
    if isinstance(cell_px, bool) or not isinstance(cell_px, int) or cell_px < 1:
        raise ValueError(f"cell_px must be a positive integer, got {cell_px!r}")
    return cell_px


def _to_palette(frame: Image.Image) -> Image.Image:
    # Few flat colours plus anti-aliasing: a fast adaptive palette without dithering keeps edges clean.
    return frame.quantize(colors=255, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
