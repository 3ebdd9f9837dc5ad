"""The robot driver seam: how one robot carries out the moves it is told to make.

The mission runs in ticks. Before tick t the coordinator asks every driver
whether its robot can move at t (`stalled`); it then releases moves
(tsotan_dist/execution.py) and each robot's driver is told its cell for t
(`start_move`); at the tick's end the driver says where the robot is (`cell`)
and whether the move finished (`finished`). The timing the coordinator
assumes: a robot that did not say it is stalled finishes a released move
within the tick. A robot that cannot promise that must say so beforehand
(`stalled` > 0); the dependency graph then holds every robot planned to pass
after it. docs/robustness.md says how to write a driver for a real robot.

Two simulated drivers: `PerfectDriver`, today's robot, always where it was
told; `DelayedDriver`, which stays put while the seeded `DelaySchedule` says
it is delayed. The simulator and every agent process build theirs with
`make_driver`, from the same configuration, so they see the same delays.
"""

from __future__ import annotations

from typing import Protocol

from .config import ExecutionConfig
from .coords import Coord
from .delays import DelaySchedule


class RobotDriver(Protocol):
    def stalled(self, t: int) -> int:
        """How many ticks from t on (t included) the robot cannot move: 0 when it can move at t."""
        ...

    def start_move(self, t: int, target: Coord) -> None:
        """Start moving so as to stand at `target` at the end of tick t (`target` may be the current cell)."""
        ...

    def cell(self) -> Coord:
        """Where the robot stands now."""
        ...

    def finished(self) -> bool:
        """Whether the last move started is done (the robot stands at its target)."""
        ...


class PerfectDriver:
    """A simulated robot that is always exactly where it is told, at once."""

    def __init__(self, start: Coord) -> None:
        self._cell = start
        self._target = start

    def stalled(self, t: int) -> int:
        return 0

    def start_move(self, t: int, target: Coord) -> None:
        self._cell = self._target = target

    def cell(self) -> Coord:
        return self._cell

    def finished(self) -> bool:
        return self._cell == self._target


class DelayedDriver(PerfectDriver):
    """A simulated robot that stays put during the ticks its schedule delays it (robot `index` of the team)."""

    def __init__(self, start: Coord, schedule: DelaySchedule, index: int) -> None:
        super().__init__(start)
        self.schedule = schedule
        self.index = index
        self.delayed_ticks = 0

    def stalled(self, t: int) -> int:
        return self.schedule.remaining(self.index, t)

    def start_move(self, t: int, target: Coord) -> None:
        self._target = target
        if self.stalled(t):
            self.delayed_ticks += 1
            return
        self._cell = target


def make_driver(config: ExecutionConfig, team_size: int, index: int, start: Coord,
                schedule: DelaySchedule | None = None) -> RobotDriver:
    """The driver of robot `index` (its place in the mission's configured robot order, which picks its row
    of the delay schedule) of a team of `team_size`. Drivers of one process may share `schedule`."""
    if not 0 <= index < team_size:
        raise ValueError(f"robot index {index} is outside a team of {team_size}")
    if config.driver == "perfect":
        return PerfectDriver(start)
    return DelayedDriver(start, schedule or DelaySchedule(config, team_size), index)
