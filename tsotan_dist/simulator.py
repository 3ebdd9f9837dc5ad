"""The one-process mission simulator: discrete time, robots move through their drivers
(tsotan_dist/drivers.py): exactly as told with the perfect one, late with the delayed one."""

from __future__ import annotations

from collections import defaultdict

from . import fields
from .config import MissionSpec
from .coords import Coord
from .cost_source import LocalCostSource
from .delays import DelaySchedule
from .drivers import RobotDriver, make_driver
from .graphs import RobotGraph
from .mission import MissionSetup, TaskRelease, build_mission
from .policy import TsotanPolicy
from .realtime import ChargedDecisions
from .runner import MissionOutcome, ProgressHook, run_mission


class SimulatedWorld:
    """Releases the scheduled tasks on time, injects the configured faults, and moves the robots
    through their drivers."""

    def __init__(self, setup: MissionSetup, cancellations: dict[int, list[str]] | None = None) -> None:
        team = [robot.id for robot in setup.robots]
        schedule = DelaySchedule(setup.execution, len(team)) if setup.execution.driver == "delayed" else None
        self.drivers: dict[str, RobotDriver] = {
            robot.id: make_driver(setup.execution, len(team), index, robot.start, schedule)
            for index, robot in enumerate(setup.robots)}
        self._releases: dict[int, list[TaskRelease]] = defaultdict(list)
        for release in setup.releases:
            self._releases[release.release].append(release)
        self._last_release = max((r.release for r in setup.releases), default=0)
        self._faults: dict[int, list[str]] = defaultdict(list)
        for fault in setup.faults:
            self._faults[fault.t].append(fault.robot)
        self._cancels = {t: list(ids) for t, ids in (cancellations or {}).items()}   # timestep -> task ids
        self._released_until = -1
        self._failed_until = -1
        self._cancelled_until = -1

    def _take(self, table: dict, t: int, mark: str) -> list:
        since = getattr(self, mark)
        setattr(self, mark, t)
        return [item for step in range(since + 1, t + 1) for item in table.get(step, [])]

    def releases(self, t: int) -> list[TaskRelease]:
        return self._take(self._releases, t, "_released_until")

    def failures(self, t: int) -> list[str]:
        return self._take(self._faults, t, "_failed_until")

    def rejoins(self, t: int) -> dict[str, Coord]:
        return {}

    def cancellations(self, t: int) -> list[str]:
        return self._take(self._cancels, t, "_cancelled_until")

    def stalled(self, t: int) -> dict[str, int]:
        found = {}
        for robot_id, driver in self.drivers.items():
            ticks = driver.stalled(t)
            if ticks:
                found[robot_id] = ticks
        return found

    def step(self, t: int, planned: dict[str, Coord], policy: TsotanPolicy) -> dict[str, Coord]:
        cells = {}
        for robot_id, target in planned.items():
            driver = self.drivers[robot_id]
            driver.start_move(t, target)
            cells[robot_id] = driver.cell()
        return cells

    def more_tasks_expected(self, t: int) -> bool:
        return t < self._last_release

    def interrupted(self) -> str | None:
        return None

    def tick_lateness_s(self) -> float:
        return 0.0

    def late_ticks(self) -> int:
        return 0


def simulate(spec: MissionSpec, seed: int | None = None, on_progress: ProgressHook | None = None) -> MissionOutcome:
    setup = build_mission(spec, seed)
    fields.set_budget(setup.params.field_cache_mib)
    # The cost source's graphs and the policy's share topologies, hence fields: one search per task cell.
    graphs = {robot.id: RobotGraph.for_robot(setup.grid, robot) for robot in setup.robots}
    policy = TsotanPolicy(setup.params, setup.grid, setup.robots, LocalCostSource(graphs))
    # Deciding ahead, a decision's wall time costs ticks of step_s while the robots follow the plan in force.
    ahead = ChargedDecisions(setup.mission.step_s) if setup.mission.decisions == "ahead" else None
    return run_mission(setup, policy, SimulatedWorld(setup), on_progress, ahead=ahead)
