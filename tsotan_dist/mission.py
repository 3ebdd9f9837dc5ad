"""From a mission config to the concrete mission: the map, the robots and the task schedule.

Everything random here is drawn from one `numpy.random.Generator` seeded with
the mission seed, so the same config and seed always give the same mission.
"""

from __future__ import annotations

import bisect
import dataclasses
from dataclasses import dataclass

import numpy as np

from .config import ConfigError, ExecutionConfig, Failure, MissionConfig, MissionSpec, TsotanParams
from .coords import Coord
from .generators import generate
from .graphs import RobotSpec
from .maps import TERRAIN, GridMap, MapError, read_map


@dataclass(frozen=True)
class TaskRelease:
    """A task that becomes known at timestep `release`; ``errands`` (first one ``cell``) when it has more
    than one."""

    id: str
    cell: Coord
    release: int
    errands: tuple[Coord, ...] = ()


@dataclass(frozen=True)
class MissionSetup:
    name: str
    grid: GridMap
    robots: tuple[RobotSpec, ...]
    releases: tuple[TaskRelease, ...]
    params: TsotanParams
    mission: MissionConfig
    faults: tuple[Failure, ...]
    seed: int
    execution: ExecutionConfig = ExecutionConfig()


def load_grid(spec: MissionSpec) -> GridMap:
    path = spec.map_path()
    if path is not None:
        try:
            return read_map(path)
        except MapError as error:
            raise ConfigError(str(error)) from None
    return generate(spec.map.generator, spec.map.width, spec.map.height, spec.map.seed, spec.map.obstacle_density)


def release_times(rng: np.random.Generator, queued: int, probability: float) -> list[int]:
    """The paper's online generation: each timestep from 1 on, the next queued task
    is released with probability `probability`."""
    times, t = [], 0
    while len(times) < queued:
        t += 1
        if rng.random() < probability:
            times.append(t)
    return times


def _draw_cells(rng: np.random.Generator, free: list[Coord], count: int, taken: set[Coord]) -> list[Coord]:
    """`count` random free cells, distinct from each other and from `taken` while enough remain."""
    available = [c for c in free if c not in taken]
    if count <= len(available):
        picks = rng.choice(len(available), size=count, replace=False)
        return [available[int(i)] for i in picks]
    picks = rng.choice(len(free), size=count, replace=True)
    return [free[int(i)] for i in picks]


def _row_major(cell: Coord) -> tuple[int, int]:
    return cell[1], cell[0]


class _StartPool:
    """The free cells no robot has taken yet, per terrain, in row-major order (`GridMap.free_cells`).

    `build_mission` draws each robot's start from it: the same list, hence the same draws, as listing
    the free cells afresh for every robot, but each robot costs one bisection and one deletion per
    terrain instead of a pass over the map (500 robots: 28.7 s of set-up before)."""

    def __init__(self, grid: GridMap) -> None:
        self.grid = grid
        self.pools: dict[frozenset[str], list[Coord]] = {}

    def cells(self, terrain: frozenset[str], taken: set[Coord]) -> list[Coord]:
        pool = self.pools.get(terrain)
        if pool is None:
            pool = self.pools[terrain] = [c for c in self.grid.free_cells(terrain) if c not in taken]
        return pool

    def take(self, cell: Coord) -> None:
        for pool in self.pools.values():
            i = bisect.bisect_left(pool, _row_major(cell), key=_row_major)
            if i < len(pool) and pool[i] == cell:
                del pool[i]


def _draw_chains(rng: np.random.Generator, free: list[Coord], firsts: list[Coord],
                 errands: int | tuple[int, int]) -> list[tuple[Coord, ...]]:
    """Each generated task's errands (``()`` for a one-errand task): its first cell, then random free
    cells, ``errands`` of them in all (or a count drawn in the range ``[low, high]`` per task)."""
    if errands == 1:
        return [()] * len(firsts)
    if isinstance(errands, tuple):
        counts = [int(k) for k in rng.integers(errands[0], errands[1] + 1, size=len(firsts))]
    else:
        counts = [errands] * len(firsts)
    chains = []
    for first, count in zip(firsts, counts):
        later = [free[int(i)] for i in rng.choice(len(free), size=count - 1, replace=True)] if count > 1 else []
        chains.append((first, *later) if later else ())
    return chains


def build_mission(spec: MissionSpec, seed: int | None = None) -> MissionSetup:
    seed = spec.seed if seed is None else seed
    if seed < 0:     # numpy's generators take no negative seed: say so in the user's words
        raise ConfigError(f"--seed must be an integer >= 0, got {seed}")
    rng = np.random.default_rng(seed)
    grid = load_grid(spec)
    cfg = spec.robots
    entries = cfg.list or tuple(None for _ in range(cfg.count))
    robots: list[RobotSpec] = []
    taken: set[Coord] = set()
    pool = _StartPool(grid)
    for index, entry in enumerate(entries):
        terrain = frozenset(entry.terrain if entry is not None and entry.terrain is not None else cfg.terrain)
        start = entry.start if entry is not None else None
        if start is None:
            free = pool.cells(terrain, taken)
            if not free:
                raise ConfigError("not enough free cells for every robot's start")
            start = free[int(rng.integers(len(free)))]
        elif not grid.is_free(start, terrain):
            raise ConfigError(f"robot {entry.id} starts at {list(start)}, which is not a free cell of the map")
        if start in taken:
            raise ConfigError(f"two robots start at {list(start)}")
        taken.add(start)
        pool.take(start)
        try:
            robots.append(RobotSpec(
                id=entry.id if entry is not None else f"r{index}",
                start=start,
                radius=entry.radius if entry is not None and entry.radius is not None else cfg.radius,
                speed=entry.speed if entry is not None and entry.speed is not None else cfg.speed,
                connectivity=entry.connectivity if entry is not None and entry.connectivity is not None else cfg.connectivity,
                terrain=terrain,
            ))
        except ValueError as error:
            raise ConfigError(f"robots: {error}") from None

    tasks = spec.tasks
    if tasks.list:
        releases = []
        for index, item in enumerate(tasks.list):
            for k, cell in enumerate(item.errands):
                which = f" (errand {k + 1} of {len(item.errands)})" if len(item.errands) > 1 else ""
                if not grid.in_bounds(cell):
                    raise ConfigError(f"task {list(cell)}{which} is outside the {grid.width}x{grid.height} map")
                if not grid.is_free(cell, TERRAIN):
                    # Bad input, as the contract says (a submission on an obstacle is rejected on the bus instead).
                    raise ConfigError(f"task {list(cell)}{which} is on an obstacle")
            releases.append(TaskRelease(item.id or f"t{index}", item.cell, item.release,
                                        item.errands if len(item.errands) > 1 else ()))
    else:
        free = grid.free_cells()
        cells = _draw_cells(rng, free, tasks.initial + tasks.queued, taken)
        times = [0] * tasks.initial + release_times(rng, tasks.queued, tasks.probability)
        # Later errands are drawn after everything a one-errand mission draws: its tasks and times stay the same.
        chains = _draw_chains(rng, free, cells, tasks.errands)
        releases = [TaskRelease(f"t{i}", cell, time, chain)
                    for i, (cell, time, chain) in enumerate(zip(cells, times, chains))]
    ids = [r.id for r in releases]
    if len(ids) != len(set(ids)):
        raise ConfigError("tasks.list has duplicate ids")
    known = {r.id for r in robots}
    for fault in spec.faults:
        if fault.robot not in known:
            raise ConfigError(f"faults: unknown robot {fault.robot!r}")
    return MissionSetup(spec.mission.name, grid, tuple(robots), tuple(sorted(releases, key=lambda r: (r.release, ids.index(r.id)))),
                        spec.tsotan, spec.mission, spec.faults, seed,
                        # Delays are drawn from the execution seed, by default the mission's.
                        dataclasses.replace(spec.execution, seed=seed if spec.execution.seed is None else spec.execution.seed))
