"""Mission configuration: parameter dataclasses that validate themselves and load
from TOML tables mirroring them (README, "Mission configs").

Unknown keys are errors, so a typo never silently falls back to a default.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from .coords import MAX_ERRANDS, Coord, as_coord, errand_cells
from .generators import FAMILIES

METHODS = ("tsotan", "complete", "greedy")
PLANNERS = ("pbs", "cbs", "pibt", "lacam", "lacam+pbs", "auto")
DECISIONS = ("auto", "lockstep", "ahead")
DRIVERS = ("perfect", "delayed")
DELAY_MODELS = ("bernoulli", "poisson")


class ConfigError(ValueError):
    """A mission configuration that cannot be used, with the offending key named."""


def _check(condition: bool, message: str) -> None:
    if not condition:
        raise ConfigError(message)


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


@dataclass(frozen=True)
class MapConfig:
    file: str | None = None
    generator: str | None = "office"
    width: int = 32
    height: int = 32
    obstacle_density: float = 0.2
    seed: int = 1

    def __post_init__(self) -> None:
        if self.file is not None:
            _check(isinstance(self.file, str) and self.file != "", "map.file must be a path")
            object.__setattr__(self, "generator", None)
        else:
            _check(self.generator in FAMILIES, f"map.generator must be one of {', '.join(FAMILIES)}, got {self.generator!r}")
        _check(_integer(self.width) and self.width >= 2, f"map.width must be an integer >= 2, got {self.width!r}")
        _check(_integer(self.height) and self.height >= 2, f"map.height must be an integer >= 2, got {self.height!r}")
        _check(_number(self.obstacle_density) and 0 <= self.obstacle_density < 1,
               f"map.obstacle_density must be in [0, 1), got {self.obstacle_density!r}")
        _check(_integer(self.seed) and self.seed >= 0, f"map.seed must be an integer >= 0, got {self.seed!r}")


@dataclass(frozen=True)
class RobotEntry:
    id: str
    start: Coord | None = None
    radius: float | None = None
    speed: int | None = None
    connectivity: int | None = None
    terrain: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        _check(isinstance(self.id, str) and self.id != "", "robots.list[].id must be a non-empty string")
        if self.start is not None:
            try:
                object.__setattr__(self, "start", as_coord(self.start))
            except ValueError as error:
                raise ConfigError(f"robots.list[{self.id}].start: {error}") from None


@dataclass(frozen=True)
class RobotsConfig:
    count: int = 4
    radius: float = 0.3
    speed: int = 1
    connectivity: int = 4
    terrain: tuple[str, ...] = ()
    list: tuple[RobotEntry, ...] = ()

    def __post_init__(self) -> None:
        _check(_integer(self.count) and self.count >= 1, f"robots.count must be an integer >= 1, got {self.count!r}")
        _check(_number(self.radius) and self.radius > 0, f"robots.radius must be > 0, got {self.radius!r}")
        _check(_integer(self.speed) and self.speed >= 1, f"robots.speed must be an integer >= 1, got {self.speed!r}")
        _check(self.connectivity in (4, 8), f"robots.connectivity must be 4 or 8, got {self.connectivity!r}")
        ids = [entry.id for entry in self.list]
        _check(len(ids) == len(set(ids)), "robots.list has duplicate ids")

    @property
    def size(self) -> int:
        return len(self.list) if self.list else self.count


@dataclass(frozen=True)
class TaskEntry:
    """One listed task: ``cell = [x, y]`` (one errand) or ``errands = [[x, y], ...]`` visited in order."""

    cell: Coord | None = None
    release: int = 0
    id: str | None = None
    errands: tuple[Coord, ...] = ()

    def __post_init__(self) -> None:
        _check(self.cell is not None or not isinstance(self.errands, tuple) or len(self.errands) > 0, "tasks.list[] needs cell = [x, y] or errands = [[x, y], ...]")
        if not isinstance(self.errands, tuple) or self.errands:
            try:
                object.__setattr__(self, "errands", errand_cells(self.errands, "tasks.list[].errands"))
            except ValueError as error:
                raise ConfigError(str(error)) from None
        if self.cell is not None:
            try:
                object.__setattr__(self, "cell", as_coord(self.cell))
            except ValueError as error:
                raise ConfigError(f"tasks.list[].cell: {error}") from None
        if not self.errands:
            object.__setattr__(self, "errands", (self.cell,))
        _check(self.cell is None or self.cell == self.errands[0],
               f"tasks.list[]: cell {list(self.cell or ())} is not the first of its errands")
        object.__setattr__(self, "cell", self.errands[0])
        _check(_integer(self.release) and self.release >= 0, f"tasks.list[].release must be an integer >= 0, got {self.release!r}")


@dataclass(frozen=True)
class TasksConfig:
    initial: int = 8
    queued: int = 8
    probability: float = 0.25
    list: tuple[TaskEntry, ...] = ()
    errands: int | tuple[int, int] = 1   # errands of each generated task: K, or [low, high] drawn per task

    def __post_init__(self) -> None:
        if isinstance(self.errands, (list, tuple)):
            _check(len(self.errands) == 2 and all(_integer(k) for k in self.errands)
                   and 1 <= self.errands[0] <= self.errands[1] <= MAX_ERRANDS,
                   f"tasks.errands range must be [low, high] with 1 <= low <= high <= {MAX_ERRANDS}, got {list(self.errands)!r}")
            object.__setattr__(self, "errands", tuple(self.errands))
        else:
            _check(_integer(self.errands) and 1 <= self.errands <= MAX_ERRANDS,
                   f"tasks.errands must be an integer in 1..{MAX_ERRANDS} or a range [low, high], got {self.errands!r}")
        _check(_integer(self.initial) and self.initial >= 0, f"tasks.initial must be an integer >= 0, got {self.initial!r}")
        _check(_integer(self.queued) and self.queued >= 0, f"tasks.queued must be an integer >= 0, got {self.queued!r}")
        _check(_number(self.probability) and 0 < self.probability <= 1,
               f"tasks.probability must be in (0, 1], got {self.probability!r}")


@dataclass(frozen=True)
class MissionConfig:
    name: str = "default"
    tick_s: float = 0.0
    max_timesteps: int = 5000
    planning_costs_time: bool = False   # planning time halts the robots for ceil(runtime / step_s) timesteps
    step_s: float = 0.1                 # wall seconds per timestep charged for planning when planning_costs_time
    # "lockstep": the mission waits for each window-end decision; "ahead": it is made while the robots move
    # (tsotan_dist/realtime.py); "auto": ahead when launched with tick_s > 0, lockstep otherwise.
    decisions: str = "auto"
    # Deciding ahead: a complete reassignment its budget leaves unproven goes on in the background.
    background_solves: bool = True
    no_robot_grace_s: float = 30.0      # distributed runs: with every robot failed, end after this long unless one rejoins

    def __post_init__(self) -> None:
        _check(isinstance(self.name, str) and self.name != "", "mission.name must be a non-empty string")
        _check(_number(self.tick_s) and self.tick_s >= 0, f"mission.tick_s must be >= 0, got {self.tick_s!r}")
        _check(_integer(self.max_timesteps) and self.max_timesteps >= 1, "mission.max_timesteps must be an integer >= 1")
        _check(isinstance(self.planning_costs_time, bool), "mission.planning_costs_time must be true or false")
        _check(_number(self.step_s) and self.step_s > 0, f"mission.step_s must be > 0, got {self.step_s!r}")
        _check(self.decisions in DECISIONS,
               f"mission.decisions must be one of {', '.join(DECISIONS)}, got {self.decisions!r}")
        _check(isinstance(self.background_solves, bool), "mission.background_solves must be true or false")
        _check(not (self.decisions == "ahead" and self.planning_costs_time),
               "mission.planning_costs_time halts the robots for each decision; it cannot go with decisions = \"ahead\"")
        _check(_number(self.no_robot_grace_s) and self.no_robot_grace_s >= 0,
               f"mission.no_robot_grace_s must be >= 0, got {self.no_robot_grace_s!r}")


@dataclass(frozen=True)
class TsotanParams:
    method: str = "tsotan"
    gamma: float = 1.5
    mu: float = 1.0
    execution_horizon: int = 5
    planning_window: int = 10
    time_limit_s: float = 600.0          # the mission's computation cutoff (the paper's 600 s)
    solve_time_limit_s: float = 10.0     # budget for one assignment solve
    planner: str = "pbs"
    planner_time_limit_s: float = 1.0    # budget for one window of path finding
    deadlock_patience: int = 2           # windows without progress before a robot counts as deadlocked
    field_cache_mib: float = 512.0       # memory for cached distance fields per process (least recently used go)
    # Agents compute announced tasks' fields before the gather asks. "auto": only when launched with
    # mission.tick_s > 0: a lockstep fleet (tick_s = 0) is never idle, and there the searches ahead only
    # compete with the coordinator (launch-50 window gathers 205-236 -> 302-307 ms, measured).
    prefetch_fields: bool | str = "auto"

    def __post_init__(self) -> None:
        _check(self.method in METHODS, f"tsotan.method must be one of {', '.join(METHODS)}, got {self.method!r}")
        _check(_number(self.gamma) and self.gamma >= 1, f"tsotan.gamma must be >= 1, got {self.gamma!r}")
        _check(_number(self.mu) and self.mu >= 1, f"tsotan.mu must be >= 1, got {self.mu!r}")
        _check(_integer(self.execution_horizon) and self.execution_horizon >= 1,
               "tsotan.execution_horizon must be an integer >= 1")
        _check(_integer(self.planning_window) and self.planning_window >= self.execution_horizon,
               "tsotan.planning_window must be an integer >= execution_horizon")
        _check(_number(self.time_limit_s) and self.time_limit_s > 0, "tsotan.time_limit_s must be > 0")
        _check(_number(self.solve_time_limit_s) and self.solve_time_limit_s > 0, "tsotan.solve_time_limit_s must be > 0")
        _check(self.planner in PLANNERS, f"tsotan.planner must be one of {', '.join(PLANNERS)}, got {self.planner!r}")
        _check(_number(self.planner_time_limit_s) and self.planner_time_limit_s > 0, "tsotan.planner_time_limit_s must be > 0")
        _check(_integer(self.deadlock_patience) and self.deadlock_patience >= 1, "tsotan.deadlock_patience must be >= 1")
        _check(_number(self.field_cache_mib) and self.field_cache_mib > 0,
               f"tsotan.field_cache_mib must be > 0, got {self.field_cache_mib!r}")
        _check(isinstance(self.prefetch_fields, bool) or self.prefetch_fields == "auto",
               f"tsotan.prefetch_fields must be true, false or \"auto\", got {self.prefetch_fields!r}")

    def prefetches(self, tick_s: float) -> bool:
        """Whether launched agents compute announced tasks' fields ahead, on a clock of ``tick_s``."""
        return tick_s > 0 if self.prefetch_fields == "auto" else self.prefetch_fields


@dataclass(frozen=True)
class ExecutionConfig:
    """How robots carry out their plans (tsotan_dist/drivers.py, tsotan_dist/execution.py)."""

    driver: str = "perfect"              # "delayed": seeded random delays like the LoRR 2026 delayConfig
    delay_probability: float = 0.0       # per robot and tick, the chance that a delay starts (Poisson: team rate / N)
    delay_ticks: tuple[int, int] = (1, 5)
    delay_model: str = "bernoulli"
    seed: int | None = None              # None: the mission seed
    dependency_graph: bool = True        # false: every robot follows its own plan, ignoring the others' progress

    def __post_init__(self) -> None:
        _check(self.driver in DRIVERS, f"execution.driver must be one of {', '.join(DRIVERS)}, got {self.driver!r}")
        _check(_number(self.delay_probability) and 0 <= self.delay_probability <= 1,
               f"execution.delay_probability must be in [0, 1], got {self.delay_probability!r}")
        ticks = self.delay_ticks
        _check(isinstance(ticks, (list, tuple)) and len(ticks) == 2 and all(_integer(v) for v in ticks)
               and 1 <= ticks[0] <= ticks[1],
               f"execution.delay_ticks must be [min, max] with 1 <= min <= max, got {ticks!r}")
        object.__setattr__(self, "delay_ticks", (int(ticks[0]), int(ticks[1])))
        _check(self.delay_model in DELAY_MODELS,
               f"execution.delay_model must be one of {', '.join(DELAY_MODELS)}, got {self.delay_model!r}")
        _check(self.seed is None or _integer(self.seed), f"execution.seed must be an integer, got {self.seed!r}")
        _check(isinstance(self.dependency_graph, bool), "execution.dependency_graph must be true or false")


@dataclass(frozen=True)
class Failure:
    """A fault to inject: robot `robot` is killed (or hangs) at timestep `t`."""

    robot: str
    t: int
    kind: str = "kill"

    def __post_init__(self) -> None:
        _check(isinstance(self.robot, str) and self.robot != "", "faults[].robot must be a robot id")
        _check(_integer(self.t) and self.t >= 0, "faults[].t must be an integer >= 0")
        _check(self.kind in ("kill", "hang"), f"faults[].kind must be kill or hang, got {self.kind!r}")


@dataclass(frozen=True)
class MissionSpec:
    map: MapConfig = field(default_factory=MapConfig)
    robots: RobotsConfig = field(default_factory=RobotsConfig)
    tasks: TasksConfig = field(default_factory=TasksConfig)
    mission: MissionConfig = field(default_factory=MissionConfig)
    tsotan: TsotanParams = field(default_factory=TsotanParams)
    faults: tuple[Failure, ...] = ()
    seed: int = 0
    base_dir: str = "."
    execution: ExecutionConfig = field(default_factory=ExecutionConfig)

    def with_overrides(self, **tsotan_overrides: Any) -> MissionSpec:
        """A copy with some `[tsotan]` parameters replaced (None values are ignored)."""
        changes = {k: v for k, v in tsotan_overrides.items() if v is not None}
        if not changes:
            return self
        try:
            return dataclasses.replace(self, tsotan=dataclasses.replace(self.tsotan, **changes))
        except TypeError as error:
            raise ConfigError(str(error)) from None

    def map_path(self) -> Path | None:
        if self.map.file is None:
            return None
        path = Path(self.map.file)
        return path if path.is_absolute() else Path(self.base_dir) / path


def _table(cls: type, data: Any, where: str, nested: dict[str, type] | None = None):
    """Build dataclass `cls` from a TOML table, rejecting unknown keys."""
    _check(isinstance(data, dict), f"[{where}] must be a table")
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - known)
    _check(not unknown, f"[{where}] has unknown key(s): {', '.join(unknown)} (known: {', '.join(sorted(known))})")
    values = dict(data)
    for key, item_cls in (nested or {}).items():
        if key in values:
            items = values[key]
            _check(isinstance(items, list), f"{where}.{key} must be an array of tables")
            values[key] = tuple(_table(item_cls, item, f"{where}.{key}") for item in items)
    for key in ("terrain",):
        if isinstance(values.get(key), list):
            values[key] = tuple(values[key])
    try:
        return cls(**values)
    except ConfigError:
        raise
    except (TypeError, ValueError) as error:
        raise ConfigError(f"[{where}]: {error}") from None


def spec_from_dict(data: dict[str, Any], base_dir: str | Path = ".") -> MissionSpec:
    known = {"map", "robots", "tasks", "mission", "tsotan", "faults", "seed", "execution"}
    unknown = sorted(set(data) - known)
    _check(not unknown, f"unknown table(s): {', '.join(unknown)} (known: {', '.join(sorted(known))})")
    faults = data.get("faults", [])
    _check(isinstance(faults, list), "faults must be an array of tables [[faults]]")
    seed = data.get("seed", 0)
    _check(_integer(seed) and seed >= 0, f"seed must be an integer >= 0, got {seed!r}")
    return MissionSpec(
        map=_table(MapConfig, data.get("map", {}), "map"),
        robots=_table(RobotsConfig, data.get("robots", {}), "robots", {"list": RobotEntry}),
        tasks=_table(TasksConfig, data.get("tasks", {}), "tasks", {"list": TaskEntry}),
        mission=_table(MissionConfig, data.get("mission", {}), "mission"),
        tsotan=_table(TsotanParams, data.get("tsotan", {}), "tsotan"),
        faults=tuple(_table(Failure, item, "faults") for item in faults),
        seed=seed,
        base_dir=str(base_dir),
        execution=_table(ExecutionConfig, data.get("execution", {}), "execution"),
    )


def load_config(path: str | Path) -> MissionSpec:
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise ConfigError(f"cannot read config {path}: {error.strerror}") from None
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"{path}: invalid TOML: {error}") from None
    try:
        return spec_from_dict(data, path.parent)
    except ConfigError as error:
        raise ConfigError(f"{path}: {error}") from None
